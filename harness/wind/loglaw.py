"""A clear-air log-law WindProfile on the column (for runs and tests without a wind
solver): U = u*/kappa ln((y - s + y0)/y0) above the surface s (default the initial bed
surface y = 0; pass the settled surface to have the wind start at the real grains), 0
below it."""
from __future__ import annotations

import numpy as np

from ..scene.model import Scene
from .base import WindProfile
from .grid import Column


SOLVER_NAME = "log law"   # WindProfile.solver of a log-law guess (not a k-epsilon solution)


def log_law_U(y_m, u_star, kappa, y0_m):
    """U = u*/kappa ln((y + y0)/y0) above y = 0 and 0 at and below it, m/s."""
    y = np.asarray(y_m, dtype=float)
    return np.where(y > 0.0, u_star / kappa * np.log((np.maximum(y, 0.0) + y0_m) / y0_m), 0.0)


def log_law_wind(scene: Scene, column: Column, surface_m: float = 0.0) -> WindProfile:
    w, f = scene.wind, scene.fluid
    us, kappa, y0 = w.u_star, w.von_karman, w.roughness_length
    y = column.centers_m - surface_m
    above = np.maximum(y, 0.0)
    U = log_law_U(y, us, kappa, y0)
    k = np.full(column.n, us * us / np.sqrt(f.c_mu))
    eps = us ** 3 / (kappa * (above + y0))
    nu_t = kappa * us * (above + y0)
    tau = us * us * np.clip(1.0 - column.centers_m / scene.domain.height, 0.0, None)
    return WindProfile(column=column, U_m_per_s=U, k_m2_per_s2=k, epsilon_m2_per_s3=eps,
                       nu_t_m2_per_s=nu_t, reynolds_stress_m2_per_s2=tau,
                       viscous_stress_m2_per_s2=np.zeros(column.n),
                       total_stress_m2_per_s2=tau, wall_shear_m2_per_s2=us * us,
                       u_star_recovered_m_per_s=us, momentum_residual=0.0, iterations=0,
                       converged=True, solver=SOLVER_NAME)
