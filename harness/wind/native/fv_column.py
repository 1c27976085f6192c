"""The finite-volume residual of the steady k-epsilon column (used by native.py).

One column of N cells (faces from harness.wind.grid), unknowns per cell U (m/s),
q = ln k and p = ln epsilon (so k, epsilon > 0 by construction). The discretisation
mirrors what simpleFoam (kEpsilon, Gauss linear) does on the same mesh:

* face diffusivities nu + nu_t/sigma linearly interpolated between the two cell
  centres, face gradients (phi_N - phi_P)/|d|;
* production G = nu_t (dU/dy)^2 with the Gauss-linear cell gradient (face values
  linearly interpolated, U = 0 at the wall, U_N at the symmetry top);
* wall: nutkRoughWallFunction nu_t,w (U's wall-face diffusivity nu + nu_t,w,
  shear (nu + nu_t,w) U_P / y_P), kqRWallFunction (no k flux) and epsilonWallFunction
  (epsilon and G imposed in the wall cell); see wallfunctions.py;
* top: stress free / zero gradient (no flux of U, k or epsilon).

Sources per unit mass of air, per cell: drive g_x/(1-C); drag beta (u_p - U); k sink
-c_kd beta k; epsilon drag term -C4 (eps/k) c_kd beta k; buoyancy G_b = ((sigma-rho)/rho)
g (nu_t,b/Sc) dC/dy in k and C1 (1-C3) (eps/k) G_b in epsilon (eq. 5); nu_t,b is the live
nu_t or a frozen field, and a negative frozen G_b is applied as the sink (G_b/k_b) k with
k_b the k of the same frozen state (a constant sink could drive k through zero).

Residuals are cell integrals (per unit area, i.e. multiplied by the cell height) and come
with a per-row scale: the sum of the magnitudes of that row's terms, so R/S is the
relative imbalance of each cell's equation. The wall cell's epsilon row is the constraint
eps_0 - eps_wall(k_0), scaled by eps_wall.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...physics.constants import GRAVITY_M_PER_S2
from ...scene.model import Scene
from ..base import GrainSources
from ..grid import Column
from ..profile_tools import buoyancy_gradient
from ..wallfunctions import epsilon_wall, nut_rough_wall, y_plus_lam

TINY = 1e-300
# Ambient floor (as OpenFOAM's kMin = epsilonMin = SMALL = 1e-15 bound k and epsilon):
# sources that exactly balance every sink at k = K_AMBIENT, eps = EPS_AMBIENT, so the
# steady solution never falls below them (Spalart-Rumsey style ambient terms). Their
# nu_t = Cmu k^2/eps ~ 1e-16 m^2/s is negligible beside nu.
K_AMBIENT = 1e-15      # m^2/s^2
EPS_AMBIENT = 1e-15    # m^2/s^3


@dataclass
class ColumnModel:
    dy: np.ndarray          # (N,) cell heights, m
    dist: np.ndarray        # (N-1,) centre-to-centre distances, m
    w_low: np.ndarray       # (N-1,) linear-interpolation weight of the lower cell
    y_p: float              # wall distance of the first cell centre, m
    drive: np.ndarray       # (N,) g_x / (1 - C), m/s^2
    beta: np.ndarray        # (N,) 1/s
    u_p: np.ndarray         # (N,) m/s
    buoy: np.ndarray        # (N,) ((sigma-rho)/rho) g dC/dy / Sc, 1/s^2 (times nu_t -> G_b)
    nut_b: np.ndarray | None  # (N,) frozen nu_t for G_b, or None (live)
    k_b: np.ndarray | None    # (N,) frozen k: negative frozen G_b -> (G_b/k_b) k
    nu: float
    c_mu: float
    c1: float
    c2: float
    c3: float
    c4: float
    sigma_k: float
    sigma_e: float
    kappa: float
    ks: float
    cs: float
    c_kd: float
    ypl_lam: float
    k_amb: float = K_AMBIENT
    eps_amb: float = EPS_AMBIENT

    @property
    def n(self) -> int:
        return len(self.dy)

    @staticmethod
    def build(scene: Scene, col: Column, src: GrainSources, nut_frozen,
              k_frozen=None) -> "ColumnModel":
        f, faces = scene.fluid, col.faces_m
        yc, dy = col.centers_m, col.heights_m
        conc = np.asarray(src.concentration, dtype=float)
        dcdy = buoyancy_gradient(conc, col, f.buoyancy_gradient)
        rho, sig = scene.air.density, scene.sand.density
        g_x = scene.wind.u_star ** 2 / scene.domain.height
        return ColumnModel(
            dy=dy, dist=np.diff(yc), w_low=(yc[1:] - faces[1:-1]) / np.diff(yc),
            y_p=float(yc[0] - faces[0]), drive=g_x / (1.0 - conc),
            beta=np.asarray(src.beta_per_s, dtype=float),
            u_p=np.asarray(src.u_p_m_per_s, dtype=float),
            buoy=(sig - rho) / rho * GRAVITY_M_PER_S2 * dcdy / f.schmidt,
            nut_b=None if nut_frozen is None else np.asarray(nut_frozen, dtype=float),
            k_b=None if (nut_frozen is None or k_frozen is None)
            else np.asarray(k_frozen, dtype=float),
            nu=scene.air.kinematic_viscosity, c_mu=f.c_mu, c1=f.c1, c2=f.c2, c3=f.c3,
            c4=f.c4, sigma_k=f.sigma_k, sigma_e=f.sigma_epsilon, kappa=scene.wind.von_karman,
            ks=f.roughness_height, cs=f.roughness_constant, c_kd=f.k_drag_closure,
            ypl_lam=y_plus_lam(scene.wind.von_karman))

    def interp(self, a):
        return self.w_low * a[..., :-1] + (1.0 - self.w_low) * a[..., 1:]

    def evaluate(self, U, q, p, U_drag=None) -> dict:
        """All terms for states of shape (..., N). U_drag: U used in the drag term
        (the lagged iterate for explicit drag; default U itself)."""
        U_drag = U if U_drag is None else U_drag
        k, eps = np.exp(q), np.exp(p)
        nut = self.c_mu * np.exp(2.0 * q - p)
        e_over_k = np.exp(p - q)
        nutw = nut_rough_wall(k[..., 0], self.y_p, self.nu, self.ks, self.cs, self.kappa,
                              self.c_mu)
        eps_w, g_w = epsilon_wall(k[..., 0], U[..., 0], self.y_p, self.nu, nutw,
                                  self.kappa, self.c_mu, self.ypl_lam)
        nut_f = self.interp(nut)
        z = np.zeros(U.shape[:-1] + (1,))
        # momentum: face stresses, wall shear, sources
        tau_f = (self.nu + nut_f) * np.diff(U, axis=-1) / self.dist
        tau_w = (self.nu + nutw) * U[..., 0] / self.y_p
        top_u = np.concatenate([tau_f, z], axis=-1)
        bot_u = np.concatenate([tau_w[..., None], tau_f], axis=-1)
        drag = self.beta * (self.u_p - U_drag)
        r_u = top_u - bot_u + self.dy * (self.drive + drag)
        s_u = np.abs(top_u) + np.abs(bot_u) + self.dy * (self.drive + self.beta *
                                                        (np.abs(self.u_p) + np.abs(U_drag)))
        # production (Gauss linear gradient), wall-cell value from the wall function
        uf = np.concatenate([z, self.interp(U), U[..., -1:]], axis=-1)
        grad_u = np.diff(uf, axis=-1) / self.dy
        prod = nut * grad_u ** 2
        prod[..., 0] = g_w
        if self.nut_b is None:
            g_b = self.buoy * nut
            rate_amb = self.buoy * self.c_mu * self.k_amb / self.eps_amb   # G_b/k at ambient
        else:
            g_b = self.buoy * self.nut_b
            rate_amb = g_b / self.k_b if self.k_b is not None else 0.0 * g_b
            if self.k_b is not None:
                g_b = np.where(g_b < 0, g_b * k / self.k_b, g_b)
        sink_k = self.c_kd * self.beta * k
        # ambient terms: balance every sink (drag, dissipation, buoyancy) at the floor
        gb_amb = np.maximum(-rate_amb, 0.0) * self.k_amb
        amb_k = self.c_kd * self.beta * self.k_amb + self.eps_amb + gb_amb
        amb_e = (self.c2 * self.eps_amb + self.c4 * self.c_kd * self.beta * self.k_amb
                 + self.c1 * (1.0 - self.c3) * gb_amb) * self.eps_amb / self.k_amb
        # k
        fk = (self.nu + nut_f / self.sigma_k) * np.diff(k, axis=-1) / self.dist
        top_k = np.concatenate([fk, z], axis=-1)
        bot_k = np.concatenate([z, fk], axis=-1)
        r_k = top_k - bot_k + self.dy * (prod + g_b - eps - sink_k + amb_k)
        s_k = np.abs(top_k) + np.abs(bot_k) + self.dy * (prod + np.abs(g_b) + eps + sink_k
                                                        + amb_k)
        # epsilon
        fe = (self.nu + nut_f / self.sigma_e) * np.diff(eps, axis=-1) / self.dist
        top_e = np.concatenate([fe, z], axis=-1)
        bot_e = np.concatenate([z, fe], axis=-1)
        src_e = e_over_k * (self.c1 * prod + self.c1 * (1.0 - self.c3) * g_b
                            - self.c2 * eps - self.c4 * sink_k)
        mag_e = e_over_k * (self.c1 * prod + self.c1 * (1.0 - self.c3) * np.abs(g_b)
                            + self.c2 * eps + self.c4 * sink_k)
        r_e = top_e - bot_e + self.dy * (src_e + amb_e)
        s_e = np.abs(top_e) + np.abs(bot_e) + self.dy * (mag_e + amb_e)
        r_e[..., 0] = eps_w - eps[..., 0]
        s_e[..., 0] = eps_w
        return dict(k=k, eps=eps, nut=nut, nutw=nutw, eps_w=eps_w, tau_f=tau_f, tau_w=tau_w,
                    drag=drag, prod=prod, g_b=g_b, sink_k=sink_k, grad_u=grad_u,
                    amb_k=amb_k, amb_e=amb_e,
                    r=np.stack([r_u, r_k, r_e], axis=-1), s=np.stack([s_u, s_k, s_e], axis=-1))

    def residual(self, x, U_drag=None):
        """x of shape (..., 3N) interleaved (U, ln k, ln eps) per cell ->
        (R, S) of the same shape."""
        xs = x.reshape(x.shape[:-1] + (self.n, 3))
        out = self.evaluate(xs[..., 0], xs[..., 1], xs[..., 2], U_drag)
        shape = x.shape
        return out["r"].reshape(shape), out["s"].reshape(shape) + TINY



def thomas(lower, diag, upper, rhs) -> np.ndarray:
    """Tridiagonal solve without pivoting: row i is
    lower[i] x[i-1] + diag[i] x[i] + upper[i] x[i+1] = rhs[i]. For a diagonally dominant
    M-matrix (non-positive off-diagonals) and rhs >= 0 every operation adds non-negative
    terms, so x >= 0 exactly, also in floating point."""
    a, b, c, d = (list(map(float, v)) for v in (lower, diag, upper, rhs))
    n = len(b)
    cp, dp = [0.0] * n, [0.0] * n
    cp[0], dp[0] = c[0] / b[0], d[0] / b[0]
    for i in range(1, n):
        den = b[i] - a[i] * cp[i - 1]
        cp[i] = c[i] / den
        dp[i] = (d[i] - a[i] * dp[i - 1]) / den
    x = [0.0] * n
    x[-1] = dp[-1]
    for i in range(n - 2, -1, -1):
        x[i] = dp[i] - cp[i] * x[i + 1]
    return np.array(x)


def _diffusion_rows(coef_f, wall_coef=0.0):
    """(lower, diag, upper) of -d/dy(coef d/dy) integrated over the cells, no top flux."""
    lo = np.concatenate([[0.0], -coef_f])
    up = np.concatenate([-coef_f, [0.0]])
    dg = np.concatenate([[wall_coef], coef_f]) + np.concatenate([coef_f, [0.0]])
    return lo, dg, up


def segregated_sweep(m: ColumnModel, U, k, eps, dt, explicit_drag: bool = False):
    """One implicit pseudo-time step U -> epsilon -> k of linear, positivity-preserving
    solves (Patankar): every sink on the diagonal (beta in U unless explicit_drag;
    C2 eps/k, C4 c_kd beta and the negative part of C1 (1-C3) G_b/k in epsilon; eps/k,
    c_kd beta and -G_b/k where G_b < 0 in k), sources at the old iterate. Each matrix is
    a diagonally dominant M-matrix with a non-negative right-hand side, so k, eps > 0
    for any source strength. dt: pseudo time step, s (scalar or per cell)."""
    ev = m.evaluate(U, np.log(k), np.log(eps))
    nut_f = m.interp(ev["nut"])
    mass = m.dy / dt
    lo, dg, up = _diffusion_rows((m.nu + nut_f) / m.dist, (m.nu + ev["nutw"]) / m.y_p)
    dg = dg + mass
    rhs = mass * U + m.dy * m.drive
    if explicit_drag:
        rhs = rhs + m.dy * m.beta * (m.u_p - U)
    else:
        dg = dg + m.dy * m.beta
        rhs = rhs + m.dy * m.beta * m.u_p
    U_new = thomas(lo, dg, up, rhs)
    ev = m.evaluate(U_new, np.log(k), np.log(eps))
    prod, g_b = ev["prod"], ev["g_b"]
    gp, gn = np.maximum(g_b, 0.0), np.maximum(-g_b, 0.0)
    ek = eps / k
    amb_k, amb_e = ev["amb_k"], ev["amb_e"]
    # epsilon, the wall cell imposed
    lo, dg, up = _diffusion_rows((m.nu + nut_f / m.sigma_e) / m.dist)
    dg = dg + mass + m.dy * (m.c2 * ek + m.c4 * m.c_kd * m.beta
                             + m.c1 * (1.0 - m.c3) * gn / k)
    rhs = mass * eps + m.dy * (ek * m.c1 * (prod + (1.0 - m.c3) * gp) + amb_e)
    rhs[1] -= lo[1] * ev["eps_w"]
    lo[1] = 0.0
    dg[0], up[0], rhs[0] = 1.0, 0.0, ev["eps_w"]
    eps_new = np.maximum(thomas(lo, dg, up, rhs), 1e-300)
    # k, no wall flux
    lo, dg, up = _diffusion_rows((m.nu + nut_f / m.sigma_k) / m.dist)
    dg = dg + mass + m.dy * (eps_new / k + m.c_kd * m.beta + gn / k)
    k_new = np.maximum(thomas(lo, dg, up, mass * k + m.dy * (prod + gp + amb_k)), 1e-300)
    return U_new, k_new, eps_new
