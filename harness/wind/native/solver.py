"""The built-in NumPy wind solver: the steady k-epsilon column with grain sources.

Discretisation and wall treatment: fv_column.py and wallfunctions.py (OpenFOAM v1912
simpleFoam/kEpsilon reproduced cell by cell); docs/wind.md. The steady state is found by
a damped Newton iteration with pseudo-transient continuation on the coupled system in
x = (U, ln k, ln eps) per cell (interleaved, so the Jacobian is banded with 5 bands on
either side; it is built by coloured finite differences, 11 residual evaluations in one
vectorised batch, and solved by LAPACK's banded solver):

    (|diag J| / cfl - J) dx = R(x),

cfl growing while the residual falls; a rejected step is replaced by one segregated,
positivity-preserving (Patankar) sweep. The drag beta (u_p - U) is in R and its -beta on
the Jacobian's diagonal: semi-implicit, stable for any beta. k, eps > 0 by construction.

With ``pseudo_time_step_s`` (or ``explicit_drag=True``, for the stability demonstration
only) the solver instead marches segregated sweeps with that fixed pseudo time step;
explicit drag lags beta (u_p - U) at the previous sweep and diverges once beta dt > ~2.
"""
from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.linalg import solve_banded

from ...errors import SolverError
from ...scene.model import Scene
from ..base import GrainSources, WindProfile, WindSolver
from .fv_column import ColumnModel, segregated_sweep
from ..grid import column
from ..profile_tools import recover_u_star, stresses

BANDS = 5          # interleaved 3 unknowns per cell, neighbours only: |row - col| <= 5
COLOURS = 2 * BANDS + 1
FD_STEP = 1e-7


class NativeWind(WindSolver):
    name = "native"

    def __init__(self, scene: Scene, explicit_drag: bool = False, *,
                 pseudo_time_step_s: float | None = None):
        if explicit_drag and pseudo_time_step_s is None:
            pseudo_time_step_s = 0.01   # the paper's fluid step
        self.scene = scene
        self.column = column(scene)
        self.explicit_drag = explicit_drag
        self.dt = pseudo_time_step_s
        self._last_nu_t: np.ndarray | None = None
        self._last_k: np.ndarray | None = None

    def versions(self) -> dict:
        import scipy
        return {"numpy": np.__version__, "scipy": scipy.__version__}

    # ------------------------------------------------------------------ setup
    def _frozen(self, src: GrainSources):
        """(nu_t, k) of the frozen buoyancy state, or (None, None) for live."""
        if self.scene.fluid.buoyancy != "frozen":
            return None, None
        n = self.column.n
        last_k = self._last_k if self._last_k is not None and len(self._last_k) == n else None
        if src.nu_t_frozen_m2_per_s is not None:
            k = src.k_frozen_m2_per_s2 if src.k_frozen_m2_per_s2 is not None else last_k
            return src.nu_t_frozen_m2_per_s, k
        if self._last_nu_t is not None and len(self._last_nu_t) == n:
            return self._last_nu_t, last_k
        return None, None   # nothing to freeze yet: live

    def _initial(self, initial: WindProfile | None, model: ColumnModel) -> np.ndarray:
        """The given profile, or the log law with k = u*^2/sqrt(Cmu) (1 - y/h) and
        eps = Cmu^3/4 k^1.5/(kappa (y + y0)), both damped inside drag layers by the
        cell-to-cell decay of a diffusion-sink balance, D/(D + c_kd beta dy d)."""
        n, w, f = self.column.n, self.scene.wind, self.scene.fluid
        x = np.empty((n, 3))
        if initial is not None and initial.column.n == n:
            x[:, 0] = initial.U_m_per_s
            x[:, 1] = np.log(np.maximum(initial.k_m2_per_s2, 1e-300))
            x[:, 2] = np.log(np.maximum(initial.epsilon_m2_per_s3, 1e-300))
            return x.ravel()
        y = self.column.centers_m
        h = self.scene.domain.height
        y0 = w.roughness_length
        ya = np.maximum(y, 0.0)
        U = w.u_star / w.von_karman * np.log((ya + y0) / y0)
        k = w.u_star ** 2 / math.sqrt(f.c_mu) * np.maximum(1.0 - y / h, 0.05)
        k *= np.exp(np.minimum(y, 0.0) / (2.0 * f.first_cell_height))
        eps = f.c_mu ** 0.75 * k ** 1.5 / (w.von_karman * (ya + max(y0, 0.5 * f.first_cell_height)))
        nut = f.c_mu * k ** 2 / eps
        diff = model.nu + nut
        d = np.concatenate([model.dist, [model.dy[-1]]])
        ratio = diff / (diff + (f.k_drag_closure * model.beta + eps / k) * model.dy * d)
        ratio = np.where(model.beta > 0, ratio, 1.0)
        damp = np.cumprod(ratio[::-1])[::-1]
        x[:, 0] = np.where(model.beta > 0, model.u_p + (U - model.u_p) * damp, U)
        x[:, 1] = np.log(np.maximum(k * damp, model.k_amb))
        x[:, 2] = np.log(np.maximum(eps * damp, model.eps_amb))
        return x.ravel()

    # ------------------------------------------------------------------ Newton
    def _jacobian(self, model: ColumnModel, x, r0, s0):
        """Banded (ab form, 5+5 bands) Jacobian of R/S0 by coloured differences."""
        m = x.size
        h = np.full(m, FD_STEP)
        h[0::3] = FD_STEP * np.maximum(np.abs(x[0::3]), 1e-3 * self.scene.wind.u_star)
        cols = np.arange(m)
        xb = np.repeat(x[None, :], COLOURS, axis=0)
        xb[cols % COLOURS, cols] += h
        rb, _ = model.residual(xb)
        d = (rb - r0) / s0
        ab = np.zeros((2 * BANDS + 1, m))
        for o in range(-BANDS, BANDS + 1):
            j = cols[max(0, -o):m - max(0, o)]
            ab[BANDS + o, j] = d[j % COLOURS, j + o] / h[j]
        return ab

    def solve(self, sources: GrainSources | None, *, initial: WindProfile | None = None,
              workdir: Path | None = None, progress=None) -> WindProfile:
        t0 = time.perf_counter()
        n = self.column.n
        src = sources or GrainSources.none(n)
        src.check(n, self.name, "input")
        model = ColumnModel.build(self.scene, self.column, src, *self._frozen(src))
        x, iters, res, converged = self._iterate(model, self._initial(initial, model))
        prof = self._profile(model, x, src, iters, res, converged, time.perf_counter() - t0)
        self._last_nu_t = prof.nu_t_m2_per_s.copy()
        self._last_k = prof.k_m2_per_s2.copy()
        return prof

    def _sweep(self, model: ColumnModel, x, cfl: float = 10.0):
        xs = x.reshape(-1, 3)
        k, eps = np.exp(xs[:, 1]), np.exp(xs[:, 2])
        U, k, eps = segregated_sweep(model, xs[:, 0], k, eps, cfl * k / eps)
        return np.stack([U, np.log(k), np.log(eps)], axis=-1).ravel()

    def _march(self, model: ColumnModel, x):
        """Fixed pseudo time step: segregated implicit sweeps (drag semi-implicit or,
        with explicit_drag, lagged). Diverges for explicit drag once beta dt > ~2."""
        f, w = self.scene.fluid, self.scene.wind
        u_cap = 100.0 * w.u_star / w.von_karman * math.log(self.scene.domain.height /
                                                           w.roughness_length)
        xs = x.reshape(-1, 3)
        U, k, eps = xs[:, 0], np.exp(xs[:, 1]), np.exp(xs[:, 2])
        res = math.inf
        for it in range(1, f.max_iterations + 1):
            with np.errstate(all="ignore"):
                U, k, eps = segregated_sweep(model, U, k, eps, self.dt, self.explicit_drag)
                x = np.stack([U, np.log(k), np.log(eps)], axis=-1).ravel()
                r, s = model.residual(x)
                res = float(np.max(np.abs(r / s)))
            if not (math.isfinite(res) and np.all(np.isfinite(x))) or np.max(np.abs(U)) > u_cap:
                raise SolverError(f"diverged (|U| up to {np.nanmax(np.abs(U)):.3e} m/s, "
                                  f"pseudo time step {self.dt:g} s)", solver=self.name,
                                  where=f"iteration {it}, residual {res:.3e}")
            if res < f.tolerance:
                return x, it, res, True
        raise SolverError(f"not converged within fluid.max_iterations = {f.max_iterations}",
                          solver=self.name, where=f"iteration {f.max_iterations}, "
                                                  f"residual {res:.3e}")

    def _iterate(self, model: ColumnModel, x):
        if self.dt is not None:
            return self._march(model, x)
        f = self.scene.fluid
        tol, max_it = f.tolerance, f.max_iterations
        r, s = model.residual(x)
        res = float(np.max(np.abs(r / s)))
        cfl, it = 1.0, 0
        while it < max_it:
            if not math.isfinite(res):
                raise SolverError("diverged (non-finite residual)", solver=self.name,
                                  where=f"iteration {it}, residual {res:.3e}")
            if res < tol:
                return x, it, res, True
            it += 1
            ab = -self._jacobian(model, x, r, s)
            ab[BANDS] += np.abs(ab[BANDS]) / cfl   # implicit relaxation (pseudo time)
            try:
                dx = solve_banded((BANDS, BANDS), ab, r / s, check_finite=False)
            except (np.linalg.LinAlgError, ValueError):
                dx = np.full_like(x, np.nan)   # singular: falls through to a sweep
            xs_dx = dx.reshape(-1, 3)   # at most a factor e^3 on k or eps per step
            np.clip(xs_dx[:, 1:], -3.0, 3.0, out=xs_dx[:, 1:])
            xn = x + dx
            with np.errstate(all="ignore"):
                rn, sn = model.residual(xn)
                resn = float(np.max(np.abs(rn / sn)))
            if math.isfinite(resn) and (resn < res or _l2(rn / sn) < _l2(r / s)):
                cfl = min(cfl * max(2.0, min(10.0, res / max(resn, 1e-300))), 1e12)
                x, r, s, res = xn, rn, sn, resn
            else:
                # rejected: one positivity-preserving segregated sweep instead, and a
                # smaller relaxation step for the next Newton try
                x = self._sweep(model, x)
                r, s = model.residual(x)
                res = float(np.max(np.abs(r / s)))
                cfl = max(cfl / 10.0, 1e-2)
        raise SolverError(f"not converged within fluid.max_iterations = {max_it}",
                          solver=self.name, where=f"iteration {it}, residual {res:.3e}")

    # ------------------------------------------------------------------ transient
    concurrent = True   # advance() integrates the column in time (coupling.mode concurrent)

    def state_vector(self, wind: WindProfile) -> np.ndarray:
        """(U, ln k, ln eps) per cell, interleaved: the column's state for advance()."""
        return np.stack([wind.U_m_per_s, np.log(np.maximum(wind.k_m2_per_s2, 1e-300)),
                         np.log(np.maximum(wind.epsilon_m2_per_s3, 1e-300))], axis=-1).ravel()

    def inertia_scale(self, inertial_height_m: float | None) -> np.ndarray:
        """Per-cell factor on the time step: 1 at and below ``inertial_height_m`` (the air
        keeps its inertia where the grains are), y/inertial_height_m above it (the outer
        flow relaxes as fast as the air at that height would; the steady state is the
        same). None: 1 everywhere (the column's physical inertia)."""
        y = self.column.centers_m
        if inertial_height_m is None:
            return np.ones_like(y)
        return np.maximum(1.0, y / float(inertial_height_m))

    def advance(self, sources: GrainSources | None, state: WindProfile, dt_s: float, *,
                inertia_scale: np.ndarray | None = None) -> WindProfile:
        """One backward-Euler time step of dt_s seconds of the same k-epsilon column under
        frozen ``sources`` (drag semi-implicit), from ``state``: solved by damped Newton
        on R(x) - dy (phi(x) - phi_old) / (dt_s s) = 0 with phi = (U, k, eps) and s the
        per-cell ``inertia_scale``. Its fixed point for a long run under constant sources
        is the steady solution of solve(). Buoyancy uses the state's nu_t and k (lagged
        by one step, as 'frozen' uses the previous solve's). On a step Newton cannot
        finish, the step is split in two halves (at most 6 times)."""
        t0 = time.perf_counter()
        n = self.column.n
        src = sources or GrainSources.none(n)
        src = GrainSources(src.beta_per_s, src.u_p_m_per_s, src.concentration,
                           nu_t_frozen_m2_per_s=state.nu_t_m2_per_s,
                           k_frozen_m2_per_s2=state.k_m2_per_s2)
        model = ColumnModel.build(self.scene, self.column, src, src.nu_t_frozen_m2_per_s,
                                  src.k_frozen_m2_per_s2)
        scale = np.ones(n) if inertia_scale is None else np.asarray(inertia_scale, float)
        x, iters = self.state_vector(state), 0
        pieces = [float(dt_s)]
        while pieces:
            h = pieces.pop()
            xn, it, ok = self._implicit_step(model, x, h * scale)
            iters += it
            if ok:
                x = xn
            elif h > dt_s / 64.0:
                pieces += [0.5 * h, 0.5 * h]
            else:
                raise SolverError(f"implicit time step of {h:.3g} s did not converge",
                                  solver=self.name, where=f"time step, {it} Newton iterations")
        r, s = model.residual(x)
        res = float(np.max(np.abs(r / s)))
        prof = self._profile(model, x, src, iters, res, True, time.perf_counter() - t0)
        return prof

    def relax(self, sources: GrainSources | None, state: WindProfile, dt_s: float, *,
              inertia_scale: np.ndarray | None = None, max_steps: int = 400) -> WindProfile:
        """The steady solution under frozen ``sources`` reached from ``state`` by implicit
        time steps of doubling length (dt_s, 2 dt_s, ... up to 1e4 s): the same fixed
        point as solve(), and robust where solve()'s pseudo-transient Newton stalls from
        a far-off start (a time-integrated wind under a short window's mean drag)."""
        dt, tol = float(dt_s), self.scene.fluid.tolerance
        for k in range(1, max_steps + 1):
            state = self.advance(sources, state, dt, inertia_scale=inertia_scale)
            if state.extra["relative_residual"] < tol:
                return replace(state, iterations=k, converged=True)
            dt = min(2.0 * dt, 1.0e4)
        raise SolverError(f"no steady state in {max_steps} implicit time steps",
                          solver=self.name, where=f"residual "
                          f"{state.extra['relative_residual']:.3e}")

    def _implicit_step(self, model: ColumnModel, x_old: np.ndarray, dt_cell: np.ndarray,
                       max_newton: int = 25):
        """(x, Newton iterations, converged) of one backward-Euler step."""
        step = _TimeStep(model, x_old, dt_cell)
        tol = self.scene.fluid.tolerance
        x = x_old.copy()
        r, s = step.residual(x)
        res = float(np.max(np.abs(r / s)))
        for it in range(1, max_newton + 1):
            if res < tol:
                return x, it - 1, True
            ab = -self._jacobian(step, x, r, s)
            try:
                dx = solve_banded((BANDS, BANDS), ab, r / s, check_finite=False)
            except (np.linalg.LinAlgError, ValueError):
                return x, it, False
            xs_dx = dx.reshape(-1, 3)
            np.clip(xs_dx[:, 1:], -3.0, 3.0, out=xs_dx[:, 1:])
            xn = x + dx   # full Newton steps (the wall cell's eps constraint makes the
            with np.errstate(all="ignore"):   # first ones raise the residual; they converge)
                rn, sn = step.residual(xn)
                resn = float(np.max(np.abs(rn / sn)))
            if not (math.isfinite(resn) and np.all(np.isfinite(xn))):
                return x, it, False
            x, r, s, res = xn, rn, sn, resn
        return x, max_newton, res < tol

    # ------------------------------------------------------------------ outputs
    def _profile(self, model: ColumnModel, x, src, iters, res, converged, seconds):
        xs = x.reshape(-1, 3)
        U = xs[:, 0]
        ev = model.evaluate(U, xs[:, 1], xs[:, 2])
        nu, nutw = model.nu, float(ev["nutw"])
        rey, vis, rey_f, vis_f = stresses(self.column, U, ev["nut"], nu, nutw, faces=True)
        wall = float(ev["tau_w"])
        drive = float(np.sum(model.drive * model.dy))
        drag_total = float(np.sum(-ev["drag"] * model.dy))   # integral beta (U - u_p) dy
        mom = abs(drive - wall - drag_total) / drive
        u_rec, window = recover_u_star(self.column.centers_m, rey, model.beta * np.abs(
            src.u_p_m_per_s - U), self.column.heights_m, self.scene.domain.height)
        for name, a in (("U", U), ("k", ev["k"]), ("epsilon", ev["eps"])):
            if not np.all(np.isfinite(a)):
                raise SolverError(f"non-finite {name} after the solve", solver=self.name,
                                  where=f"iteration {iters}, residual {res:.3e}")
        k0 = float(ev["k"][0])
        u_tau = model.c_mu ** 0.25 * math.sqrt(k0)
        return WindProfile(
            column=self.column, U_m_per_s=U, k_m2_per_s2=ev["k"], epsilon_m2_per_s3=ev["eps"],
            nu_t_m2_per_s=ev["nut"], reynolds_stress_m2_per_s2=rey,
            viscous_stress_m2_per_s2=vis, total_stress_m2_per_s2=rey + vis,
            wall_shear_m2_per_s2=wall, u_star_recovered_m_per_s=u_rec,
            momentum_residual=mom, iterations=iters, converged=converged, solver=self.name,
            extra={
                "drag_source_m_per_s2": ev["drag"], "drive_m_per_s2": model.drive,
                "production_m2_per_s3": ev["prod"], "buoyancy_production_m2_per_s3": ev["g_b"],
                "k_sink_m2_per_s3": -ev["sink_k"], "face_total_stress_m2_per_s2": rey_f + vis_f,
                "nut_wall_m2_per_s": nutw, "y_plus_wall": u_tau * model.y_p / nu,
                "ks_plus": u_tau * model.ks / nu, "y_plus_lam": model.ypl_lam,
                "drive_integral_m2_per_s2": drive, "drag_integral_m2_per_s2": drag_total,
                "u_star_fit_window_m": window, "relative_residual": res,
                "solve_seconds": seconds, "explicit_drag": self.explicit_drag,
                "pseudo_time_step_s": self.dt,
            })


class _TimeStep:
    """The backward-Euler residual of one time step on top of a ColumnModel: each cell's
    U, k and eps rows gain -dy (phi - phi_old) / dt (the wall cell's eps row is a
    constraint and gains nothing); the row scale gains dy (|phi| + |phi_old|) / dt."""

    def __init__(self, model: ColumnModel, x_old: np.ndarray, dt_cell: np.ndarray):
        self.model = model
        n = model.n
        old = np.asarray(x_old, float).reshape(n, 3)
        self.phi_old = np.stack([old[:, 0], np.exp(old[:, 1]), np.exp(old[:, 2])], axis=-1)
        self.mass = (model.dy / np.asarray(dt_cell, float))[:, None] * np.ones((1, 3))
        self.mass[0, 2] = 0.0

    def residual(self, x):
        r, s = self.model.residual(x)
        n = self.model.n
        xs = x.reshape(x.shape[:-1] + (n, 3))
        phi = np.stack([xs[..., 0], np.exp(xs[..., 1]), np.exp(xs[..., 2])], axis=-1)
        r = r.reshape(xs.shape) - self.mass * (phi - self.phi_old)
        s = s.reshape(xs.shape) + self.mass * (np.abs(phi) + np.abs(self.phi_old))
        return r.reshape(x.shape), s.reshape(x.shape)


def _l2(a) -> float:
    return float(np.sqrt(np.mean(a * a)))
