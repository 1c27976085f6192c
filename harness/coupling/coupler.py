"""The paper's alternating iteration to the coupled steady state.

1. wind with no sand: the paper's initial log law over the initial bed surface, U = 0
below it (a log law from the bed floor would fluidise the whole bed at once); 2. DEM with that wind frozen until the grain velocity profile stops
changing; 3. the time-averaged drag per fluid cell becomes the fluid's sources (under-
relaxed); 4. wind with the sources frozen; 5. stop when the wind and the flux no longer
change, else back to 2. The DEM continues from its last state.

Only the WindSolver and GrainSolver interfaces are used here.

Convergence (documented in docs/model.md and docs/coupling.md): stages are short (dem.max_time), so one stage's
flux is noisy; after iteration i >= 2K (K = coupling.window) the run is converged when the
mean of the last K iterations differs from the mean of the K before by
  max_y |dU(y)| / U(top) < coupling.wind_tolerance   and
  |dq| / q < coupling.grain_tolerance,
and the flux has no trend over the last window: a least-squares slope whose drift across
the window is >= coupling.grain_tolerance of the mean with a two-sided p < 0.05 vetoes
convergence (two window means can match while the flux falls through the last window: on
quick the old rule stopped at such a point, drift -123 %, p < 0.001).
The result is the average over the last K stages, with the wind re-solved once from the
mean applied sources of that window.

Restart: with a ``checkpoint_dir``, every finished iteration leaves stages/iter_ii/
checkpoint.npz + checkpoint.json (data, no pickle: checkpoint_io.py; the stage result,
the applied sources, the new wind, the history row, the run's identity and
the DEM state) and then the marker done.json, both written atomically. ``resume=True``
reloads the iterations that have a marker, puts the DEM back into the state of the last
one and continues from the next: same arithmetic as an uninterrupted run.
"""
from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..atomic import atomic_file, atomic_write_bytes as _atomic_bytes
from ..errors import SceneError, SolverError
from ..grains.base import GrainSolver, GrainStageResult
from .averaging import average_sources, average_statistics
from .bands import stage_batches, std_errors
from ..scene.model import Scene
from ..wind.base import GrainSources, WindProfile, WindSolver
from ..wind.loglaw import log_law_wind
from .start import (LAUNCH_ANGLE_DEG, StartState, launch_choice, seed_saltation, tiled_text,
                    wind_from_start)


def _save_sources(folder, applied: GrainSources, raw: GrainSources) -> None:
    """Keep the sources a wind stage was given (and the DEM's unrelaxed ones) on disk, so
    the stage can be rerun by hand."""
    if folder is None:
        return
    arrays = {f"applied_{k}": v for k, v in vars(applied).items() if v is not None}
    arrays.update({f"dem_{k}": v for k, v in vars(raw).items() if v is not None})
    atomic_file(Path(folder) / "sources.npz", lambda fh: np.savez(fh, **arrays))


def coupling_step(scene: Scene, grains: GrainSolver, wind_solver: WindSolver,
                  wind: WindProfile, applied: GrainSources, dem_dir, wind_dir, it: int,
                  progress=None) -> tuple[GrainStageResult, GrainSources, WindProfile]:
    """One coupling iteration (steps 2-4): the DEM stage with ``wind`` frozen, the sources
    relaxed against the previously ``applied`` ones (and kept in wind_dir), the wind
    re-solved with them. The coupler and ``sandflow rerun`` both run exactly this."""
    stage = grains.run_stage(wind, workdir=dem_dir, progress=progress)
    applied = relax_sources(applied, stage.sources, scene.coupling.relaxation,
                            wind.nu_t_m2_per_s, wind.k_m2_per_s2)
    _save_sources(wind_dir, applied, stage.sources)
    if progress is not None:
        progress.stage(f"coupling iteration {it}: wind ({wind_solver.name}) with the "
                       "sources frozen")
    new_wind = wind_solver.solve(applied, initial=wind, workdir=wind_dir, progress=progress)
    if not np.isfinite(new_wind.U_m_per_s).all():
        raise SolverError("wind became non-finite", solver="coupler", where=f"iteration {it}")
    return stage, applied, new_wind


CHECKPOINT_STEM = "checkpoint"      # checkpoint.npz (arrays) + checkpoint.json (the rest)
DONE_FILE = "done.json"




def save_checkpoint(folder: Path, it: int, record: dict) -> None:
    """The data first (harness.coupling.checkpoint_io: arrays and JSON, no pickle), then
    the marker: a marker always has its data."""
    from . import checkpoint_io
    folder = Path(folder)
    checkpoint_io.write(folder, CHECKPOINT_STEM, record)
    marker = {"iteration": it, "checkpoint": f"{CHECKPOINT_STEM}.npz",
              "identity": record.get("identity"),
              "flux_kg_per_m_s": float(record["stage"].stats.flux_kg_per_m_s),
              "u_star_recovered_m_per_s": float(record["wind"].u_star_recovered_m_per_s)}
    _atomic_bytes(folder / DONE_FILE, (json.dumps(marker, indent=1) + "\n").encode())


def load_checkpoint(folder: Path, it: int, identity: str | None = None) -> dict | None:
    """The record of iteration ``it`` if its marker exists, else None. ``identity``: the
    hash of the resolved scene and backends the record must carry (exit 2 otherwise)."""
    from . import checkpoint_io
    folder = Path(folder)
    if not (folder / DONE_FILE).exists():
        return None
    record = checkpoint_io.read(folder, CHECKPOINT_STEM)
    if not isinstance(record, dict) or record.get("iteration") != it:
        got = record.get("iteration") if isinstance(record, dict) else None
        raise SceneError(f"{folder / CHECKPOINT_STEM}.npz: holds iteration {got}, "
                         f"expected {it}", "--resume", str(folder))
    if identity is not None and record.get("identity") != identity:
        raise SceneError(f"{folder / CHECKPOINT_STEM}.npz: written by another run (scene or "
                         "backends differ from this directory's scene.toml); not trusted. "
                         "Rerun with --force", "--resume", str(folder))
    return record


def relax_sources(old: GrainSources, new: GrainSources, w: float,
                  nu_t: np.ndarray | None, k: np.ndarray | None = None) -> GrainSources:
    """applied = old + w (new - old) for beta, the drag momentum beta*u_p and C."""
    beta = (1.0 - w) * old.beta_per_s + w * new.beta_per_s
    mom = (1.0 - w) * old.beta_per_s * old.u_p_m_per_s + w * new.beta_per_s * new.u_p_m_per_s
    u_p = np.divide(mom, beta, out=np.zeros_like(beta), where=beta > 0)
    conc = np.clip((1.0 - w) * old.concentration + w * new.concentration, 0.0, 0.95)
    beta = np.maximum(beta, 0.0)
    return GrainSources(beta, u_p, conc, nu_t_frozen_m2_per_s=nu_t, k_frozen_m2_per_s2=k)


#: how the alternating mode's profile bands are made (figures say it in their legends)
STAGE_BANDS = "the window's stages as batches: correlated, a lower bound"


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
    warnings: list = field(default_factory=list)   # grains at the top/below the floor, ...
    uncertainty: dict = field(default_factory=dict)  # the flux's standard error, its method
    #: per-bin standard errors of the window's profiles (coupling/bands.py), by profile name
    profile_errors: dict = field(default_factory=dict)


class Coupler:
    """The alternating coupling (coupling.protocol.CouplerProtocol)."""

    final_grains = None     # the run's own grain solver holds the final state
    dem_work = None         # ... and counted the DEM's work

    def __init__(self, scene: Scene, wind: WindSolver, grains: GrainSolver | None, *,
                 stage_dir: Callable[[int, str], Path] | None = None,
                 progress=None, on_iteration: Callable[[list], None] | None = None,
                 on_wind: Callable[[int, WindProfile, GrainSources | None, float], None]
                 | None = None,
                 checkpoint_dir: Callable[[int], Path] | None = None, resume: bool = False,
                 start: "StartState | None" = None, identity: str | None = None):
        """start: the saved state of another run to continue from (``--from``): no pour,
        its grains, its wind as the frozen wind of step 1 and its sources as the applied
        ones; None: pour and settle, then the seeded start (bed.launch_grains)."""
        self.scene, self.wind, self.grains = scene, wind, grains
        self.identity = identity   # hash of the resolved scene and backends, in checkpoints
        self.checkpoint_dir = checkpoint_dir
        self.resume = resume
        self.start = start
        self.launched: list[int] = []   # grains the seeded start launched (indices)
        self.resumed_iterations = 0   # iterations reloaded from checkpoints, not recomputed
        self.stage_dir = stage_dir or (lambda i, kind: None)
        self.progress = progress
        self.on_iteration = on_iteration or (lambda history: None)
        # on_wind(iteration, wind, sources, time_s): time_s the grains' simulated clock
        # (GrainState.time_s) from which they feel this wind
        self.on_wind = on_wind or (lambda it, wind, sources, time_s: None)
        self.history: list[dict] = []
        self.warnings: list[str] = []

    def _say(self, text: str) -> None:
        if self.progress is not None:
            self.progress.stage(text)

    def _warn(self, it: int, stage: GrainStageResult) -> None:
        """Say (even when quiet) what the stage's profiles cannot show."""
        text = _stage_warning(self.scene, stage)
        if text:
            self.warnings.append(f"iteration {it}: {text}")
            stream = getattr(self.progress, "stream", None) or sys.stderr
            print(f"sandflow: warning: iteration {it}: {text}", file=stream, flush=True)

    def run(self) -> CouplingResult:
        sc = self.scene
        t0 = time.monotonic()
        if self.grains is None or not sc.has_grains:
            self._say("wind with no sand")
            wind = self.wind.solve(None, workdir=self.stage_dir(0, "wind"),
                                   progress=self.progress)
            self.history.append(self._row(0, wind, None, None, time.monotonic() - t0))
            self.on_iteration(self.history)
            self.on_wind(0, wind, None, 0.0)
            return CouplingResult(wind.converged, "wind-only run: no grains"
                                  if wind.converged else "wind solve did not converge",
                                  0, wind, wind, None, None, self.history)
        done = self._load_done()
        self._start_grains(done)
        # Step 1: the wind with no sand over the initial bed surface, the paper's initial
        # log law (u*, kappa, y0); grains below the surface are sheltered (U = 0 there).
        # A run --from a saved state starts under that state's wind instead.
        clear = log_law_wind(sc, self._column())
        wind = clear
        if self.start is not None:
            wind = wind_from_start(self.start, clear.column, sc)
        self.history.append(self._row(0, wind, None, None, time.monotonic() - t0))
        self.on_iteration(self.history)
        # the grains' clock where the coupling starts (on a resume: before the first stage)
        clock = (float(done[0]["grain_state"].time_s) - float(done[0]["stage"].simulated_time_s)
                 if done else float(self.grains.state.time_s))
        self.on_wind(0, wind, None, clock)
        applied = GrainSources.none(wind.column.n)
        if self.start is not None and self.start.sources is not None:
            applied = self.start.sources   # relaxation continues from the source run's
        stage = stage_wind = None
        K = sc.coupling.window
        stages, applied_hist, winds = [], [], []
        stage_winds = []    # the frozen wind each stage ran under (its snapshots' wind)
        converged = False
        reason = f"not converged in {sc.coupling.max_iterations} iterations"
        for it in range(1, sc.coupling.max_iterations + 1):
            t0 = time.monotonic()
            stage_wind = wind
            restored = done[it - 1] if it <= len(done) else None
            if restored is not None:   # finished before the restart: reloaded, not rerun
                stage, applied, new_wind = (restored["stage"], restored["applied"],
                                            restored["wind"])
            else:
                self._say(f"coupling iteration {it}/{sc.coupling.max_iterations}: DEM with "
                          "the wind frozen")
                stage, applied, new_wind = coupling_step(
                    sc, self.grains, self.wind, wind, applied, self.stage_dir(it, "dem"),
                    self.stage_dir(it, "wind"), it, self.progress)
            stages.append(stage)
            stage_winds.append(stage_wind)
            clock += float(stage.simulated_time_s)
            self._warn(it, stage)
            applied_hist.append(applied)
            winds.append(new_wind.U_m_per_s)
            du, dq = _window_change(winds, [s.stats.flux_kg_per_m_s for s in stages], K)
            if restored is not None:
                row = restored["row"]
                self.history.append(row)
                if it == len(done):
                    self.on_iteration(self.history)
                self.on_wind(it, new_wind, applied, clock)   # the output's series stays whole
            else:
                row = self._row(it, new_wind, stage, applied, time.monotonic() - t0, du, dq)
                self.history.append(row)
                # the record of the work first: a run killed between the two counts the
                # iteration it then does again (CPU spent twice), never one it did not
                self.on_iteration(self.history)
                if self.checkpoint_dir is not None:
                    save_checkpoint(self.checkpoint_dir(it), it, {
                        "iteration": it, "identity": self.identity, "stage": stage,
                        "applied": applied,
                        "wind": new_wind, "row": row, "grain_state": self.grains.state})
                self.on_wind(it, new_wind, applied, clock)
            if self.progress is not None and restored is None:
                self.progress.say(f"    iteration {it}: flux {stage.stats.flux_kg_per_m_s:.4g} "
                                  f"kg/(m s), u* {new_wind.u_star_recovered_m_per_s:.4g} m/s; "
                                  f"window means: dU/U_top {du:.3g}, dq/q {dq:.3g}")
            wind = new_wind
            verdict = self._verdict(it, stages, applied_hist, wind, du, dq)
            if verdict is not None:
                converged, reason = verdict
                break
        return self._result(converged, reason, clear, wind, stage, stage_wind, stages,
                            stage_winds, applied_hist)

    def _start_grains(self, done: list) -> None:
        """The grains where the coupling starts: the last finished stage's state on a
        resume, the --from state, or a bed poured, settled and seeded."""
        if done:
            if not self.grains.loads_state:
                raise SceneError(f"--resume: the {self.grains.name} grain backend cannot "
                                 "continue from a saved state", "--resume", self.grains.name)
            self._say(f"resuming after iteration {len(done)}: DEM state of that stage")
            self.grains.load(done[-1]["grain_state"])
        elif self.start is not None:
            if not self.grains.loads_state:
                raise SceneError(f"--from: the {self.grains.name} grain backend cannot "
                                 "start from a saved state", "--from", self.grains.name)
            self._say(f"starting from the final state of {self.start.source_dir}"
                      + tiled_text(self.start))
            self.grains.load(self.start.grains)
        else:
            self._say("pouring and settling the bed")
            self.grains.prepare(workdir=self.stage_dir(0, "dem"), progress=self.progress)
            self._seed()

    def _verdict(self, it, stages, applied_hist, wind, du, dq):
        """After iteration ``it``: (True, reason) when converged, (False, reason) when the
        transport died out, None to go on; an oscillation of the sources is a SolverError."""
        sc = self.scene
        K = sc.coupling.window
        drift, p_drift = _flux_trend([s.stats.flux_kg_per_m_s for s in stages], K)
        trending = p_drift < TREND_SIGNIFICANCE and abs(drift) >= sc.coupling.grain_tolerance
        if du < sc.coupling.wind_tolerance and dq < sc.coupling.grain_tolerance:
            if trending:   # two window means can match while the flux runs away or dies
                self._say(f"window means agree at iteration {it}, but the flux drifts by "
                          f"{drift:+.0%} over the last {K} iterations (p = {p_drift:.2g}):"
                          " not a steady state yet")
            elif (cycle := _cycle([x.stats.flux_kg_per_m_s for x in stages], K)) is not None:
                self._say(f"window means agree at iteration {it}, but the flux swings "
                          f"with a period of {cycle:g} iterations, longer than the "
                          f"{K}-iteration window: not a steady state yet")
            else:
                return True, (f"window means of the last {K} iterations against the {K} "
                              f"before: wind change {du:.3g} < {sc.coupling.wind_tolerance}, "
                              f"flux change {dq:.3g} < {sc.coupling.grain_tolerance}; flux "
                              f"drift over the last window {drift:+.3g} (p = {p_drift:.2g}) "
                              f"(iteration {it})")
        failure = _oscillation(applied_hist, stages, wind.column.heights_m, K,
                               sc.coupling.wind_tolerance)
        if failure is not None:
            w = sc.coupling.relaxation
            hint = ("over-relaxes the sources (<= 1 keeps each applied source between "
                    "the old and the new; 0.5 is the default)" if w > 1 else
                    f"is too large for this scene: try {w / 2:g}")
            raise SolverError(f"{failure}; coupling.relaxation = {w} {hint}",
                              solver="coupler", where=f"iteration {it}")
        if it >= 2 * K and _collapsed(stages, K):
            return False, (f"transport died out: the mean flux of the last {K} iterations "
                           "is below 1% of its peak; the wind over the resting bed cannot "
                           "re-entrain grains, so the iteration stays in the no-transport "
                           "state (a wider bed, more grains in flight, helps)")
        return None

    def _result(self, converged, reason, clear, wind, stage, stage_wind, stages, stage_winds,
                applied_hist) -> CouplingResult:
        """The run's result: statistics averaged over the last window, the wind re-solved
        with the window's mean applied sources."""
        sc = self.scene
        K = sc.coupling.window
        n = min(K, len(stages))
        stats = average_statistics([s.stats for s in stages[-n:]], sc.bed.depth,
                                   sc.sand.diameter)
        for key in ("samples_near_top", "samples_below_floor"):   # counts: summed
            if key in stats.extra:
                stats.extra[key] = int(sum(s.stats.extra.get(key, 0) for s in stages[-n:]))
        if "empty_bins" in stats.extra:
            occupied = np.nonzero(stats.samples > 0)[0]
            stats.extra["empty_bins"] = int(np.count_nonzero(stats.samples == 0))
            stats.extra["empty_bins_below_top_grain"] = int(np.count_nonzero(
                stats.samples[:occupied[-1]] == 0)) if occupied.size else 0
        mean_sources = average_sources(applied_hist[-n:])
        final_wind = self.wind.solve(mean_sources, initial=wind,
                                     workdir=self.stage_dir(len(stages), "wind_mean"),
                                     progress=self.progress)
        snapshots = [snap for s in stages[-n:] for snap in s.snapshots]
        snap_winds = [w for s, w in zip(stages[-n:], stage_winds[-n:]) for _ in s.snapshots]
        final_stage = GrainStageResult(
            stats=stats, sources=stage.sources, converged=all(s.converged for s in stages[-n:]),
            reason=f"averaged over the last {n} stages; last: {stage.reason}",
            simulated_time_s=float(sum(s.simulated_time_s for s in stages[-n:])),
            intervals=[r for s in stages[-n:] for r in s.intervals], snapshots=snapshots,
            wall_time_s=float(sum(s.wall_time_s for s in stages[-n:])),
            snapshot_winds=snap_winds)
        q_all = [s.stats.flux_kg_per_m_s for s in stages]
        cycle = _cycle(q_all, K)
        if not converged and cycle is not None:
            reason += (f"; the flux swings with a period of {cycle:g} iterations, longer "
                       f"than the {K}-iteration window")
        return CouplingResult(converged, reason, len(self.history) - 1, clear, final_wind,
                              final_stage, mean_sources, self.history, stage_wind,
                              list(self.warnings),
                              uncertainty=window_uncertainty(q_all, [
                                  r["u_star_recovered_m_per_s"] for r in self.history[1:]], K),
                              # the window's stages as batches (correlated: a lower bound)
                              profile_errors={**std_errors(stage_batches(
                                  [s.stats for s in stages[-n:]], stage_winds[-n:])),
                                  "method": STAGE_BANDS})

    def _seed(self) -> None:
        """The seeded start from rest: launch bed.launch_grains surface grains once."""
        n = int(self.scene.bed.launch_grains)
        if n <= 0:
            return
        load = getattr(self.grains, "load", None)
        if load is None:
            self.warnings.append(f"bed.launch_grains = {n}: the {self.grains.name} grain "
                                 "backend cannot load a state; started from rest")
            return
        state = self.grains.state
        self.launched = [int(i) for i in launch_choice(state, self.scene)]
        self._say(f"seeded start: {len(self.launched)} surface grains launched at "
                  f"{self.scene.bed.launch_speed:g} m/s, {LAUNCH_ANGLE_DEG:g} degrees downwind")
        load(seed_saltation(state, self.scene))

    def _load_done(self) -> list[dict]:
        """Records of the leading run of finished iterations (empty unless resuming)."""
        if not self.resume or self.checkpoint_dir is None:
            return []
        done = []
        for it in range(1, self.scene.coupling.max_iterations + 1):
            rec = load_checkpoint(self.checkpoint_dir(it), it, self.identity)
            if rec is None:
                break
            done.append(rec)
        self.resumed_iterations = len(done)
        return done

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


#: a linear flux trend over the last window with a two-sided p-value below this (and a
#: drift of at least coupling.grain_tolerance) vetoes convergence
TREND_SIGNIFICANCE = 0.05


def _flux_trend(fluxes: list, K: int) -> tuple[float, float]:
    """(drift, p): the least-squares slope of the last K stage fluxes times K over their
    mean (the relative change across the window), and the two-sided p-value of that slope
    (t-test, K-2 degrees of freedom). (0, 1) when there is no trend to test."""
    y = np.asarray(fluxes[-K:], dtype=float)
    if len(y) < max(K, 3) or not np.all(np.isfinite(y)) or np.mean(y) <= 0:
        return 0.0, 1.0
    from scipy import stats
    fit = stats.linregress(np.arange(len(y), dtype=float), y)
    if not np.isfinite(fit.pvalue):   # a perfectly flat (or perfectly linear) window
        return float(fit.slope * len(y) / np.mean(y)), 0.0 if fit.slope != 0 else 1.0
    return float(fit.slope * len(y) / np.mean(y)), float(fit.pvalue)


def _cycle(fluxes: list, K: int) -> float | None:
    """The period (iterations) of a significant swing of the stage flux after the first
    K iterations, if it is longer than the K-iteration window, else None."""
    from ..analysis.timeseries import dominant_period
    period = dominant_period(np.asarray(fluxes[K:], dtype=float))
    return period if period is not None and period > K else None


def window_uncertainty(fluxes: list, u_stars: list, K: int) -> dict:
    """The standard error of the result's mean over the last K stages: the integrated
    autocorrelation time of the stage flux from every stage after the first K (the
    transient) and sd sqrt(2 tau / K) (or batch means where the window holds enough);
    the same for the recovered u*. The period of a swing, if any (iterations)."""
    from ..analysis.timeseries import dominant_period, mean_error
    q = np.asarray(fluxes, dtype=float)
    u = np.asarray(u_stars, dtype=float)
    n = min(K, len(q))
    est = mean_error(q[-n:], 1.0, tau_from=q[K:] if len(q) > K + n else None)
    uu = u[-n:][np.isfinite(u[-n:])]
    ue = mean_error(uu, 1.0, tau_from=u[K:] if len(u) > K + n else None)
    period = dominant_period(q[K:]) if len(q) > K else None
    return {"method": est["method"] + f" over the last {n} stages",
            "flux_mean_kg_per_m_s": est["mean"], "flux_std_error_kg_per_m_s": est["std_error"],
            "flux_tau_int_iterations": est["tau_int"], "window_iterations": n,
            "u_star_mean_m_per_s": ue["mean"], "u_star_std_error_m_per_s": ue["std_error"],
            "cycle_iterations": period}


def _window_change(winds: list, fluxes: list, K: int) -> tuple[float, float]:
    """Change between the mean of the last K iterations and of the K before them: max
    |dU| / U_top of the wind and the relative change of the flux (NaN before 2K)."""
    if len(winds) < 2 * K:
        return math.nan, math.nan
    a = np.mean(winds[-K:], axis=0)
    b = np.mean(winds[-2 * K:-K], axis=0)
    du = float(np.max(np.abs(a - b)) / max(abs(float(a[-1])), 1e-12))
    qa, qb = float(np.mean(fluxes[-K:])), float(np.mean(fluxes[-2 * K:-K]))
    dq = abs(qa - qb) / max(abs(qa), abs(qb), 1e-30)
    return du, dq


def _collapsed(stages: list, K: int) -> bool:
    """Transport has died: the last window's mean flux is below 1% of the largest
    stage flux seen (what is left is the creep of a bed at rest, jiggling about zero)."""
    q = np.array([s.stats.flux_kg_per_m_s for s in stages])
    return bool(abs(np.mean(q[-K:])) < 0.01 * np.max(np.abs(q)))


def _oscillation(applied: list, stages: list, heights_m: np.ndarray, K: int,
                 tolerance: float) -> str | None:
    """'oscillating: ...' or 'diverging: ...' when the applied sources alternate, else None.

    v_n = beta_n dy per cell (m/s), d_n = v_n - v_(n-1). Flagged when every one of the last
    2K-1 pairs of successive changes points the opposite way (d_n . d_(n-1) < 0) and the
    mean |d| over the last K changes exceeds ``tolerance`` of the mean |v|: the relaxed
    iteration swings from one side of the fixed point to the other instead of settling
    (a noise-driven iteration at relaxation 0.5 alternates in about 30% of the pairs) and
    the swing has not halved against the K changes before. Diverging: it grew by more
    than 2x. Clipped: cells where the over-relaxed beta went below zero (set to 0) while
    the DEM's was positive."""
    if len(applied) < 2 * K + 1:
        return None
    v = np.array([s.beta_per_s * heights_m for s in applied[-(2 * K + 1):]])
    d = np.diff(v, axis=0)
    if not np.all(np.sum(d[1:] * d[:-1], axis=1) < 0):
        return None
    size = np.linalg.norm(d, axis=1)
    last, before = float(np.mean(size[-K:])), float(np.mean(size[:K]))
    scale = float(np.mean(np.linalg.norm(v[-K:], axis=1)))
    rel = last / max(scale, 1e-300)
    if rel <= tolerance:
        return None
    growth = last / max(before, 1e-300)
    if growth < 0.5:            # a swing that is dying out: the iteration may yet settle
        return None
    kind = "diverging" if growth > 2.0 else "oscillating"
    clipped = sum(int(np.count_nonzero((a.beta_per_s == 0.0) & (s.sources.beta_per_s > 0.0)))
                  for a, s in zip(applied[-K:], stages[-K:]))
    return (f"{kind}: the applied drag sources swung back and forth in each of the last "
            f"{2 * K} iterations, by {rel:.3g} of their size per iteration (coupling."
            f"wind_tolerance {tolerance}), {growth:.3g}x the swing of the {K} before"
            + (f"; {clipped} cell values overshot below zero and were clipped" if clipped
               else ""))


def _stage_warning(scene: Scene, stage: GrainStageResult) -> str:
    """Grains that reached the domain top or fell below the floor in a stage: counted in
    its statistics (extra), named here; '' if none."""
    ex = stage.stats.extra
    parts = []
    hits = int(ex.get("top_wall_hits", 0) or 0)
    top = int(ex.get("samples_near_top", 0) or 0)
    if hits or top:
        parts.append(f"grains reached the domain top ({hits} reflections at the top wall, "
                     f"{top} grain samples in the top bin): raise domain.height = "
                     f"{scene.domain.height} m, the flux and profiles there are truncated")
    low = int(ex.get("samples_below_floor", 0) or 0)
    if low:
        parts.append(f"{low} grain samples below the floor (counted in the lowest bin)")
    return "; ".join(parts)
