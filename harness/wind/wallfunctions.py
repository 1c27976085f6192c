"""Rough-wall functions as OpenFOAM v1912 (ESI) evaluates them, in steady form.

Re-derived from the v1912 formulas (read, not copied):

* ``nutkRoughWallFunction::calcNut``: with u_tau = Cmu^1/4 sqrt(k_P), y+ = u_tau y_P / nu,
  Ks+ = u_tau Ks / nu, E' = E / fnRough(Ks+, Cs) when Ks+ > 2.25 (else E), the wall
  viscosity is nu (y+ kappa / ln(max(E' y+, 1 + 1e-4)) - 1), limited each iteration to
  [0.5, 2] x max(nut_w(old), nu). The fixed point of that limiter is max(formula, 0.5 nu),
  which is what is returned here (the limiter only slows the approach to it).
* ``fnRough``: Ks+ < 90: ((Ks+ - 2.25)/87.75 + Cs Ks+)^sin(0.4258 (ln Ks+ - 0.811));
  otherwise 1 + Cs Ks+.
* ``epsilonWallFunction::calculate`` (v1912 has no lowReCorrection / blending switch; it
  uses the nut wall function's Cmu, kappa and yPlusLam): in the wall-adjacent cell, if
  y+ > yPlusLam: epsilon = Cmu^3/4 k^1.5 / (kappa y_P) and
  G = (nu + nut_w) |dU/dy|_w Cmu^1/4 sqrt(k) / (kappa y_P) with |dU/dy|_w = U_P / y_P;
  else epsilon = 2 k nu / y_P^2 and G = 0. Both values are imposed in that cell.
* ``nutWallFunction::yPlusLam(kappa, E)``: ten fixed-point sweeps of
  y+ = ln(max(E y+, 1)) / kappa from 11.
* ``kqRWallFunction``: zero gradient of k (no k flux through the wall).

All functions broadcast over NumPy arrays; SI units (m, m/s, m^2/s, m^2/s^2, m^2/s^3).
"""
from __future__ import annotations

import math

import numpy as np

E_LOG_LAW = 9.8   # OpenFOAM's default E of the wall functions


def y_plus_lam(kappa: float, e: float = E_LOG_LAW) -> float:
    """Laminar/log-layer switch y+ of OpenFOAM's nutWallFunction (about 11.53)."""
    ypl = 11.0
    for _ in range(10):
        ypl = math.log(max(e * ypl, 1.0)) / kappa
    return ypl


def fn_rough(ks_plus, cs):
    """OpenFOAM's roughness function fnRough(Ks+, Cs) (dimensionless, >= 1 for Ks+ > 2.25)."""
    ks_plus = np.asarray(ks_plus, dtype=float)
    safe = np.maximum(ks_plus, 2.25 + 1e-300)
    trans = ((safe - 2.25) / 87.75 + cs * safe) ** np.sin(0.4258 * (np.log(safe) - 0.811))
    return np.where(ks_plus < 90.0, trans, 1.0 + cs * ks_plus)


def nut_rough_wall(k_p, y_p_m, nu, ks_m, cs, kappa, c_mu, e: float = E_LOG_LAW):
    """Steady wall turbulent viscosity nut_w (m^2/s) of nutkRoughWallFunction."""
    u_tau = c_mu ** 0.25 * np.sqrt(k_p)
    y_plus = u_tau * y_p_m / nu
    ks_plus = u_tau * ks_m / nu
    e_dash = np.where(ks_plus > 2.25, e / fn_rough(ks_plus, cs), e)
    nut = nu * (y_plus * kappa / np.log(np.maximum(e_dash * y_plus, 1.0 + 1e-4)) - 1.0)
    return np.maximum(nut, 0.5 * nu)


def epsilon_wall(k_p, u_p_m_per_s, y_p_m, nu, nut_w, kappa, c_mu, ypl_lam):
    """(epsilon, G) that epsilonWallFunction imposes in the wall-adjacent cell."""
    sk = np.sqrt(k_p)
    y_plus = c_mu ** 0.25 * y_p_m * sk / nu
    log_layer = y_plus > ypl_lam
    eps_log = c_mu ** 0.75 * k_p * sk / (kappa * y_p_m)
    eps_vis = 2.0 * k_p * nu / y_p_m ** 2
    g_log = (nu + nut_w) * np.abs(u_p_m_per_s) / y_p_m * c_mu ** 0.25 * sk / (kappa * y_p_m)
    return np.where(log_layer, eps_log, eps_vis), np.where(log_layer, g_log, 0.0)
