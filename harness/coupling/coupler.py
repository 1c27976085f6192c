"""The paper's alternating iteration to the coupled steady state.

1. wind with no sand: the paper's initial log law over the initial bed surface, U = 0
below it (a log law from the bed floor would fluidise the whole bed at once); 2. DEM with that wind frozen until the grain velocity profile stops
changing; 3. the time-averaged drag per fluid cell becomes the fluid's sources (under-
relaxed); 4. wind with the sources frozen; 5. stop when the wind and the flux no longer
change, else back to 2. The DEM continues from its last state.

Only the WindSolver and GrainSolver interfaces are used here.

Convergence (documented in the README): after iteration i (i >= 2) the run is converged when
  max_y |U_i(y) - U_{i-1}(y)| / U_i(top) < coupling.wind_tolerance   and
  |q_i - q_{i-1}| / max(q_i, q_{i-1}) < coupling.grain_tolerance      and
  the DEM stage itself converged (its grain velocity profile stopped changing).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import SolverError
from ..grains.base import GrainSolver, GrainStageResult
from ..scene.model import Scene
from ..wind.base import GrainSources, WindProfile, WindSolver
from ..wind.loglaw import log_law_wind


def _save_sources(folder, applied: GrainSources, raw: GrainSources) -> None:
    """Keep the sources a wind stage was given (and the DEM's unrelaxed ones) on disk, so
    the stage can be rerun by hand."""
    if folder is None:
        return
    arrays = {f"applied_{k}": v for k, v in vars(applied).items() if v is not None}
    arrays.update({f"dem_{k}": v for k, v in vars(raw).items() if v is not None})
    tmp = Path(folder) / ".sources.tmp.npz"
    np.savez(tmp, **arrays)
    tmp.replace(Path(folder) / "sources.npz")


def relax_sources(old: GrainSources, new: GrainSources, w: float,
                  nu_t: np.ndarray | None, k: np.ndarray | None = None) -> GrainSources:
    """applied = old + w (new - old) for beta, the drag momentum beta*u_p and C."""
    beta = (1.0 - w) * old.beta_per_s + w * new.beta_per_s
    mom = (1.0 - w) * old.beta_per_s * old.u_p_m_per_s + w * new.beta_per_s * new.u_p_m_per_s
    u_p = np.divide(mom, beta, out=np.zeros_like(beta), where=beta > 0)
    conc = np.clip((1.0 - w) * old.concentration + w * new.concentration, 0.0, 0.95)
    beta = np.maximum(beta, 0.0)
    return GrainSources(beta, u_p, conc, nu_t_frozen_m2_per_s=nu_t, k_frozen_m2_per_s2=k)


@dataclass
class CouplingResult:
    converged: bool
    reason: str
    iterations: int
    wind_clear: WindProfile
    wind: WindProfile
    stage: GrainStageResult | None
    sources: GrainSources | None
    history: list = field(default_factory=list)
    stage_wind: WindProfile | None = None   # the frozen wind the final DEM stage ran under


class Coupler:
    def __init__(self, scene: Scene, wind: WindSolver, grains: GrainSolver | None, *,
                 stage_dir: Callable[[int, str], Path] | None = None,
                 progress=None, on_iteration: Callable[[list], None] | None = None,
                 on_wind: Callable[[int, WindProfile, GrainSources | None], None] | None = None):
        self.scene, self.wind, self.grains = scene, wind, grains
        self.stage_dir = stage_dir or (lambda i, kind: None)
        self.progress = progress
        self.on_iteration = on_iteration or (lambda history: None)
        self.on_wind = on_wind or (lambda it, wind, sources: None)
        self.history: list[dict] = []

    def _say(self, text: str) -> None:
        if self.progress is not None:
            self.progress.stage(text)

    def run(self) -> CouplingResult:
        sc = self.scene
        t0 = time.monotonic()
        if self.grains is None or not sc.has_grains:
            self._say("wind with no sand")
            wind = self.wind.solve(None, workdir=self.stage_dir(0, "wind"))
            self.history.append(self._row(0, wind, None, None, time.monotonic() - t0))
            self.on_iteration(self.history)
            self.on_wind(0, wind, None)
            return CouplingResult(wind.converged, "wind-only run: no grains"
                                  if wind.converged else "wind solve did not converge",
                                  0, wind, wind, None, None, self.history)
        self._say("pouring and settling the bed")
        self.grains.prepare(workdir=self.stage_dir(0, "dem"), progress=self.progress)
        # Step 1: the wind with no sand over the initial bed surface, the paper's initial
        # log law (u*, kappa, y0); grains below the surface are sheltered (U = 0 there).
        wind = log_law_wind(sc, self._column())
        clear = wind
        self.history.append(self._row(0, wind, None, None, time.monotonic() - t0))
        self.on_iteration(self.history)
        self.on_wind(0, wind, None)
        applied = GrainSources.none(wind.column.n)
        stage = stage_wind = None
        prev_flux = None
        converged, reason = False, f"not converged in {sc.coupling.max_iterations} iterations"
        for it in range(1, sc.coupling.max_iterations + 1):
            t0 = time.monotonic()
            self._say(f"coupling iteration {it}/{sc.coupling.max_iterations}: DEM with "
                      "the wind frozen")
            stage_wind = wind
            stage = self.grains.run_stage(wind, workdir=self.stage_dir(it, "dem"),
                                          progress=self.progress)
            applied = relax_sources(applied, stage.sources, sc.coupling.relaxation,
                                    wind.nu_t_m2_per_s, wind.k_m2_per_s2)
            _save_sources(self.stage_dir(it, "wind"), applied, stage.sources)
            self._say(f"coupling iteration {it}: wind with the grains' sources")
            new_wind = self.wind.solve(applied, initial=wind, workdir=self.stage_dir(it, "wind"))
            du = _wind_change(wind, new_wind)
            q = stage.stats.flux_kg_per_m_s
            dq = abs(q - prev_flux) / max(abs(q), abs(prev_flux), 1e-30) if prev_flux is not None \
                else math.nan
            row = self._row(it, new_wind, stage, applied, time.monotonic() - t0, du, dq)
            self.history.append(row)
            self.on_iteration(self.history)
            self.on_wind(it, new_wind, applied)
            if self.progress is not None:
                self.progress.say(f"    iteration {it}: flux {q:.4g} kg/(m s), u* "
                                  f"{new_wind.u_star_recovered_m_per_s:.4g} m/s, "
                                  f"max dU/U_top {du:.3g}, dq/q {dq:.3g}")
            wind, prev_flux = new_wind, q
            if not np.isfinite(new_wind.U_m_per_s).all():
                raise SolverError("wind became non-finite", solver="coupler",
                                  where=f"iteration {it}")
            if it >= 2 and du < sc.coupling.wind_tolerance and dq < sc.coupling.grain_tolerance:
                if stage.converged:
                    converged = True
                    reason = (f"wind change {du:.3g} < {sc.coupling.wind_tolerance} and flux "
                              f"change {dq:.3g} < {sc.coupling.grain_tolerance} at iteration {it}")
                    break
            if it >= 3 and _oscillating(self.history):
                reason = ("the alternating iteration oscillates (flux changes sign of "
                          "direction three times with no decay); lower coupling.relaxation")
        return CouplingResult(converged, reason, len(self.history) - 1, clear, wind, stage,
                              applied, self.history, stage_wind)

    def _column(self):
        from ..wind.grid import column
        return column(self.scene)

    @staticmethod
    def _row(it, wind: WindProfile, stage, applied, wall_s, du=math.nan, dq=math.nan) -> dict:
        st = stage.stats if stage is not None else None
        return {
            "iteration": it,
            "u_star_recovered_m_per_s": wind.u_star_recovered_m_per_s,
            "U_top_m_per_s": float(wind.U_m_per_s[-1]),
            "wall_shear_m2_per_s2": wind.wall_shear_m2_per_s2,
            "momentum_residual": wind.momentum_residual,
            "wind_iterations": wind.iterations,
            "flux_kg_per_m_s": st.flux_kg_per_m_s if st else math.nan,
            "dem_converged": int(stage.converged) if stage else 0,
            "dem_time_s": stage.simulated_time_s if stage else 0.0,
            "total_drag_m2_per_s2": float(np.sum(applied.beta_per_s * (
                wind.U_m_per_s - applied.u_p_m_per_s) * wind.column.heights_m))
            if applied is not None else 0.0,
            "max_wind_change": du,
            "flux_change": dq,
            "wall_time_s": wall_s,
        }


def _wind_change(a: WindProfile, b: WindProfile) -> float:
    top = max(abs(float(b.U_m_per_s[-1])), 1e-12)
    return float(np.max(np.abs(b.U_m_per_s - a.U_m_per_s)) / top)


def _oscillating(history: list) -> bool:
    q = [r["flux_kg_per_m_s"] for r in history[1:]]
    if len(q) < 4:
        return False
    d = np.diff(q[-4:])
    flips = np.sum(np.sign(d[1:]) != np.sign(d[:-1]))
    return flips >= 2 and abs(d[-1]) >= 0.8 * abs(d[0])
