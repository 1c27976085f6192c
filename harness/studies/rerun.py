"""``sandflow rerun RUN_DIR N``: one coupling iteration of a finished or interrupted run,
again, by hand, from what the run directory kept.

Iteration N starts from the state after iteration N-1: its checkpoint
(stages/iter_{N-1}/checkpoint.npz + .json: the DEM state, the wind, the applied sources) or, for
N = 1, the settled bed (stages/iter_00/dem) under the initial log law. The rerun does what
the coupler did (the DEM stage with that wind frozen, the relaxation of the sources, the
wind solve), in its own directory (default RUN_DIR/reruns/iter_NN), and compares its flux
and wind with iteration N's checkpoint. With the native backends the two are bit-identical
(the DEM is deterministic and continues from the saved state exactly).
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from ..backends import grain_solver, parallel_options, wind_solver
from ..coupling.coupler import coupling_step, load_checkpoint
from ..errors import SceneError
from ..machine import load_machine
from ..output.rundir import RunDir
from ..scene import load
from ..scene.modes import mode_of
from ..wind.base import GrainSources
from ..wind.grid import column
from ..wind.loglaw import log_law_wind

RESULT_FILE = "rerun.json"


def _first_start(run: Path, scene, col, grains):
    """Put the grains where the run's iteration 1 started; (frozen wind, applied sources).
    A --from run: its copy of the start state (stages/start/); else the settled bed, with
    the seeded start if the run recorded one (stages/start.json; older runs had none)."""
    from ..coupling.start import (START_COPY_DIR, START_RECORD, load_start, seed_saltation,
                                 wind_from_start)
    rec_path = run / START_RECORD
    rec = json.loads(rec_path.read_text()) if rec_path.is_file() else None
    if rec is not None and rec.get("from") is not None:
        if not grains.loads_state:
            raise SceneError(f"the {grains.name} grain backend cannot start from a saved "
                             "state", "--dem", grains.name)
        start = load_start(run, scene, col, subdir=START_COPY_DIR)
        grains.load(start.grains)
        return (wind_from_start(start, col, scene),
                start.sources if start.sources is not None else GrainSources.none(col.n))
    grains.prepare(workdir=run / "stages" / "iter_00" / "dem")   # reuses the settled bed
    if rec is not None and int(rec.get("launch_grains", 0) or 0) > 0 \
            and grains.loads_state:
        grains.load(seed_saltation(grains.state, scene))
    return log_law_wind(scene, col), GrainSources.none(col.n)


def rerun_iteration(run_dir, iteration: int, out=None, *, force: bool = False,
                    ranks: int | None = None, machine=None, quiet: bool = False) -> dict:
    from ..runner import BACKENDS_FILE
    run = Path(run_dir).expanduser().resolve()
    if not (run / "scene.toml").is_file():
        raise SceneError(f"{run_dir}: not a sandflow run directory (no scene.toml)",
                         "RUN_DIR", str(run_dir))
    scene = load(run / "scene.toml")
    if not scene.has_grains:
        raise SceneError(f"{run_dir}: a wind-only run has no coupling iterations to rerun "
                         "(rerun its wind case by hand: stages/iter_00/wind)", "RUN_DIR",
                         str(run_dir))
    if mode_of(scene).in_time:
        raise SceneError(f"{run_dir}: rerun repeats a coupling iteration of the alternating "
                         f"mode; this run used coupling.mode = '{scene.coupling.mode}', which "
                         "has blocks and one rolling checkpoint, no iterations "
                         "(sandflow run ... --resume continues it bit for bit)",
                         "coupling.mode", scene.coupling.mode)
    it = int(iteration)
    if it < 1 or it > scene.coupling.max_iterations:
        raise SceneError(f"iteration {it}: must be between 1 and coupling.max_iterations "
                         f"({scene.coupling.max_iterations})", "ITERATION", it)
    backends = json.loads((run / BACKENDS_FILE).read_text())
    col = column(scene)
    from ..runner import run_identity
    identity = run_identity((run / "scene.toml").read_text(), backends["fluid"],
                            backends["dem"])
    if it == 1:
        bed = run / "stages" / "iter_00" / "dem"
        if not bed.is_dir() and not (run / "stages" / "start").is_dir():   # --from: its copy
            raise SceneError(f"{bed}: the settled bed of this run is missing", "RUN_DIR",
                             str(run_dir))
        previous = None
    else:
        previous = load_checkpoint(run / "stages" / f"iter_{it - 1:02d}", it - 1, identity)
        if previous is None:
            raise SceneError(f"iteration {it}: iteration {it - 1} of {run_dir} did not finish "
                             "(no stages/iter_%02d/done.json), so there is no state to start "
                             "from" % (it - 1), "ITERATION", it)
    recorded = load_checkpoint(run / "stages" / f"iter_{it:02d}", it, identity)
    machine = load_machine(machine)
    ranks = machine.np if ranks is None else int(ranks)
    wind_kw, dem_kw, _ = parallel_options(backends["fluid"], backends["dem"], ranks, machine)
    wind = wind_solver(backends["fluid"], scene, **wind_kw)
    grains = grain_solver(backends["dem"], scene, col, **dem_kw)
    if previous is not None and not grains.loads_state:
        raise SceneError(f"the {grains.name} grain backend cannot continue from a saved "
                         "state", "--dem", grains.name)
    rd = RunDir(out if out is not None else run / "reruns" / f"iter_{it:02d}", force=force)
    t0 = time.monotonic()
    if previous is None:
        frozen, applied = _first_start(run, scene, col, grains)
    else:
        grains.load(previous["grain_state"])
        frozen, applied = previous["wind"], previous["applied"]
    dem_dir, wind_dir = rd.file("dem"), rd.file("wind")
    dem_dir.mkdir(parents=True, exist_ok=True)
    wind_dir.mkdir(parents=True, exist_ok=True)
    if not quiet:
        print(f"sandflow rerun: iteration {it} of {run} -> {rd.path}", flush=True)
    stage, applied, new_wind = coupling_step(scene, grains, wind, frozen, applied, dem_dir,
                                             wind_dir, it)
    flux = float(stage.stats.flux_kg_per_m_s)
    result = {"run_dir": str(run), "iteration": it, "backends": backends,
              "wall_time_s": time.monotonic() - t0, "flux_kg_per_m_s": flux,
              "u_star_recovered_m_per_s": float(new_wind.u_star_recovered_m_per_s),
              "recorded": recorded is not None}
    if recorded is not None:
        q0 = float(recorded["stage"].stats.flux_kg_per_m_s)
        U0 = np.asarray(recorded["wind"].U_m_per_s)
        dU = float(np.max(np.abs(new_wind.U_m_per_s - U0)) / max(abs(U0[-1]), 1e-300))
        result.update(recorded_flux_kg_per_m_s=q0,
                      flux_relative_difference=abs(flux - q0) / q0 if q0 else math.nan,
                      max_dU_over_U_top=dU,
                      identical=bool(flux == q0 and np.array_equal(new_wind.U_m_per_s, U0)))
    rd.write_json(RESULT_FILE, result)
    if not quiet:
        if recorded is None:
            print(f"flux {flux:.6g} kg/(m s); iteration {it} has no record to compare with")
        else:
            verdict = "identical to the record" if result["identical"] else (
                f"differs from the record: flux {result['flux_relative_difference']:.3g} "
                f"relative, wind {result['max_dU_over_U_top']:.3g} of U_top")
            print(f"flux {flux:.6g} kg/(m s) (recorded {result['recorded_flux_kg_per_m_s']:.6g}); "
                  f"{verdict}; see {rd.path / RESULT_FILE}")
    return result
