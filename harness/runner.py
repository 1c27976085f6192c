"""One coupled run, from a scene reference to a self-explaining run directory."""
from __future__ import annotations

import json
import math
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from . import __version__
from .analysis.cost import ANSWER_ERROR, cost_at_target
from .backends import backend, check_names, grain_solver, parallel_options, wind_solver
from .coupling.modes import RunContext, coupler_for
from .coupling.protocol import CouplerProtocol
from .coupling import saturated
from .coupling.start import (LAUNCH_ANGLE_DEG, START_COPY_DIR, START_RECORD, load_start,
                             save_final_state, save_start_copy)
from .errors import Interrupted, SandflowError, SceneError, SolverError
from .machine import Machine, load_machine
from .output import tables
from .output.progress import Progress
from .output.rundir import RunDir, RunLock
from .physics import flux as pf
from .scene import dumps, load, report
from .scene.modes import mode_of
from .wind.grid import column


def versions(*solvers) -> dict:
    out = {"sandflow": __version__, "python": platform.python_version(),
           "numpy": np.__version__}
    for s in solvers:
        if s is not None:
            out.update(s.versions())
    return out


def summarise(scene, result, wall_s: float, fluid: str, dem: str, vers: dict) -> dict:
    sand, air = scene.sand, scene.air
    ut = pf.bagnold_threshold_u_star(sand.diameter, sand.density, air.density)
    u_star = result.wind.u_star_recovered_m_per_s
    u_mean = (result.uncertainty or {}).get("u_star_mean_m_per_s")
    # the final wind's linear fit can fail (NaN: seed 2 of the wide paper run, whose
    # blocks' u* averaged 0.594 +- 0.005 m/s); the window's mean u* then stands for it
    u_star_source = "final wind's linear Reynolds stress"
    if not math.isfinite(u_star) and u_mean is not None and math.isfinite(u_mean):
        u_star, u_star_source = float(u_mean), "the window's mean (the final wind's fit failed)"
    st = result.stage.stats if result.stage is not None else None
    q = st.flux_kg_per_m_s if st else 0.0
    qk = pf.kawamura_flux(u_star, ut, air.density)
    out = {
        "scene": scene.name,
        "converged": bool(result.converged),
        "reason": result.reason,
        "coupling_mode": scene.coupling.mode,
        "coupling_iterations": result.iterations,
        "flux_kg_per_m_s": q,
        "flux_std_error_kg_per_m_s": (result.uncertainty or {}).get(
            "flux_std_error_kg_per_m_s", math.nan),
        "u_star_std_error_m_per_s": (result.uncertainty or {}).get(
            "u_star_std_error_m_per_s", math.nan),
        "uncertainty": dict(result.uncertainty or {}),
        "u_star_m_per_s": u_star,
        "u_star_source": u_star_source,
        "u_star_driving_m_per_s": scene.wind.u_star,
        "kawamura_flux_kg_per_m_s": qk,
        "flux_over_kawamura": q / qk if qk > 0 else math.nan,
        "threshold_u_star_m_per_s": ut,
        "classic_fluxes_kg_per_m_s": pf.classic_fluxes(u_star, sand.diameter, sand.density,
                                                       air.density, air.kinematic_viscosity)
        if math.isfinite(u_star) else None,
        "wall_time_s": wall_s,
        "backends": {"fluid": fluid, "dem": dem},
        "versions": vers,
        "wind": {
            "converged": bool(result.wind.converged),
            "iterations": result.wind.iterations,
            "momentum_residual": result.wind.momentum_residual,
            "wall_shear_m2_per_s2": result.wind.wall_shear_m2_per_s2,
            "U_top_m_per_s": float(result.wind.U_m_per_s[-1]),
        },
    }
    if st is not None:
        c10 = tables.eq10_concentration(st, sand.density)
        mask = st.C > 1e-6
        out["grains"] = {
            "dem_converged": bool(result.stage.converged),
            "dem_reason": result.stage.reason,
            "bed_surface_m": st.bed_surface_m,
            "averaging_time_s": st.averaging_time_s,
            "floor_collisions_per_m2_s": st.floor_collisions_per_m2_s,
            "eq10_max_relative_difference": float(np.max(np.abs(c10[mask] - st.C[mask])
                                                         / st.C[mask])) if mask.any() else None,
            **{k: v for k, v in st.extra.items() if np.isscalar(v)},
        }
        if result.sources is not None:
            w = result.wind
            drag = result.sources.beta_per_s * (result.sources.u_p_m_per_s - w.U_m_per_s)
            tau_g = pf.grain_borne_stress(w.column.faces_m, drag, st.bed_surface_m)
            out["kawamura_budget"] = {"at_height_m": st.bed_surface_m,
                                      **pf.kawamura_budget(q, u_star, ut, air.density, tau_g)}
    return out


BACKENDS_FILE = "stages/backends.json"
CLASSIC_NAMES = {"kawamura_1951": "Kawamura", "owen_1964": "Owen", "bagnold_1941": "Bagnold",
                 "lettau_1978": "Lettau"}


def _resume_check(out, scene, fluid: str, dem: str, force: bool) -> dict | None:
    """Refuse a --resume that does not continue the run in ``out`` (exit 2); the
    finished run's summary if there is nothing left to do, else None."""
    p = Path(out).expanduser().resolve()
    if force:
        raise SceneError("--resume and --force contradict each other", "--resume", str(out))
    if not (p / "scene.toml").is_file():
        raise SceneError(f"--resume {out}: not a sandflow run directory (no scene.toml)",
                         "--out", str(out))
    if (p / "scene.toml").read_text() != dumps(scene):
        raise SceneError(f"--resume {out}: the scene and --set overrides differ from the run's "
                         f"{p / 'scene.toml'}; give the same ones it was started with",
                         "--resume", str(out))
    b = p / BACKENDS_FILE
    if b.is_file():
        was = json.loads(b.read_text())
        if was != {"fluid": fluid, "dem": dem}:
            raise SceneError(f"--resume {out}: the run used --fluid {was.get('fluid')} --dem "
                             f"{was.get('dem')}, not --fluid {fluid} --dem {dem}",
                             "--resume", str(out))
    s = p / "summary.json"
    if s.is_file():
        summary = json.loads(s.read_text())
        if not failed(summary):
            return summary
    return None


MACHINE_FILE = "stages/machine.json"


def run_identity(scene_toml: str, fluid: str, dem: str) -> str:
    """sha256 of the resolved scene and the backends: every checkpoint carries it, and
    --resume and rerun trust only checkpoints that carry their run's."""
    import hashlib
    text = scene_toml + "\n" + json.dumps({"fluid": fluid, "dem": dem}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _start(out, scene, col, grains, from_run, resume: bool, tile: bool = False,
           kick: bool = False) -> tuple:
    """(StartState or None, the record of stages/start.json) for a run into ``out``. A
    resumed run starts as it was started (its stages/start.json and stages/start/ copy),
    whatever --from says now. ``kick``: the --from state gets the saturated start's
    velocity kick of bed.seed (two seeds from one state part instead of repeating it). Refused (exit 2): a state that does not fit the scene, a
    grain backend that cannot load one, --from the run directory itself."""
    rd_path = Path(out).expanduser().resolve()
    seeded = {"from": None, "launch_grains": int(scene.bed.launch_grains),
              "launch_speed_m_per_s": float(scene.bed.launch_speed),
              "launch_angle_deg": LAUNCH_ANGLE_DEG}
    if resume and (rd_path / START_RECORD).is_file():
        rec = json.loads((rd_path / START_RECORD).read_text())
        if rec.get("from") is None and rec.get("saturated") is None:
            return None, rec
        return load_start(rd_path, scene, col, subdir=START_COPY_DIR), rec
    for flag, on in (("--tile", tile), ("--kick", kick)):
        if on and from_run is None:
            raise SceneError(f"{flag}: acts on the state of --from RUN_DIR; give --from",
                             flag, True)
    if from_run is None or grains is None:
        if from_run is not None:
            raise SceneError(f"--from {from_run}: the scene has no grains (bed.grains = 0)",
                             "--from", str(from_run))
        entry = saturated.lookup(scene) if grains is not None and grains.loads_state else None
        if entry is None:
            return None, seeded
        start = saturated.load(entry, scene, col)
        return start, {**seeded, "launch_grains": 0, **saturated.record(entry),
                       "copy": START_COPY_DIR,
                       "spin_up_s": float(scene.coupling.saturated_spin_up)}
    if Path(from_run).expanduser().resolve() == rd_path:
        raise SceneError(f"--from {from_run}: the same directory as --out; write the "
                         "continuation into another", "--from", str(from_run))
    if not grains.loads_state:
        raise SceneError(f"--from {from_run}: the {grains.name} grain backend cannot start "
                         "from a saved state (it has no load)", "--from", str(from_run))
    start = load_start(from_run, scene, col, tile=tile)
    m = start.meta
    if kick:
        start = replace(start, grains=saturated.kicked(start, scene).grains)
    return start, {"from": start.source_dir, "copy": START_COPY_DIR,
                   "kick_m_per_s": saturated.KICK_M_PER_S if kick else None,
                   "source_time_s": m.get("time_s"), "source_step": m.get("step"),
                   "source_u_star_driving_m_per_s": m.get("u_star_driving_m_per_s"),
                   "source_scene": m.get("scene"), "source_backends": m.get("backends"),
                   "grains": start.grains.n, "tiled": m.get("tiled")}


RERUN_FILE = "rerun.sh"
RUN_LOG = "logs/run.log"   # the run's own progress lines (appended to on --resume)


def _write_rerun_script(folder: Path, it: int) -> None:
    """stages/iter_NN/rerun.sh: this iteration again, by hand, from the one before."""
    import shlex
    path = folder / RERUN_FILE
    if path.exists() or it < 1:
        return
    # the run directory is found from the script's own place (stages/iter_NN/), so a moved
    # or copied run directory reruns itself; `sandflow` on PATH is used, else the Python
    # that wrote the run (or $SANDFLOW_PYTHON)
    path.write_text(
        "#!/bin/sh\n"
        f"# Rerun coupling iteration {it} of this run by hand: the DEM stage with the wind\n"
        f"# frozen (from the state after iteration {it - 1}), the source relaxation and the\n"
        "# wind solve, into ../../reruns/ (or --out DIR), compared with what this directory\n"
        "# recorded. Extra arguments go to `sandflow rerun` (see --help).\n"
        'RUN_DIR="$(cd "$(dirname "$0")/../.." && pwd)"\n'
        'if [ -n "$SANDFLOW_PYTHON" ]; then\n'
        '  exec "$SANDFLOW_PYTHON" -m harness rerun "$RUN_DIR" ' f'{it} "$@"\n'
        "elif command -v sandflow >/dev/null 2>&1; then\n"
        f'  exec sandflow rerun "$RUN_DIR" {it} "$@"\n'
        "else\n"
        f'  exec {shlex.quote(sys.executable)} -m harness rerun "$RUN_DIR" {it} "$@"\n'
        "fi\n")
    from .atomic import _UMASK
    path.chmod(0o777 & ~_UMASK)   # executable, as far as the user's umask lets files be read


def _write_header(rd, scene, identity, fluid, dem, resume, start, start_record) -> None:
    """A new run directory's first files (its README.txt, scene, check, backends; a --force
    rerun starts empty), and the copy and record of its start unless a resume has them."""
    if not resume:
        from .output import readme
        rd.write_text(readme.README_NAME, readme.text(scene.name, identity, __version__))
        rd.write_text("scene.toml", dumps(scene))
        rep = report(scene)
        rd.write_json("check.json", rep)
        for text in rep.get("warnings", []):     # what check warns of, the run says too
            print(f"sandflow: warning: {text}", file=sys.stderr)
        rd.write_json(BACKENDS_FILE, {"fluid": fluid, "dem": dem})
    if start is not None and not (resume and rd.file(START_COPY_DIR).is_dir()):
        save_start_copy(rd.path, scene, start, {"fluid": fluid, "dem": dem})
    if not (resume and rd.file(START_RECORD).is_file()):
        rd.write_json(START_RECORD, start_record)


def _say_notices(progress, scene, grains, fluid, ranks, parallel_codes) -> None:
    """What a user should know before the run starts: --np with nothing to run on it, a
    compile of the native DEM ahead (or a damaged cache of it), too few cells per rank."""
    if ranks > 1 and not parallel_codes:
        progress.say(f"note: --np {ranks} has no effect: the native backends run serially")
    if grains is not None and grains.name == "native":
        from .backends import native_dem
        jit = native_dem("jitcache")
        damaged = jit.repair()
        if damaged:
            progress.say(f"warning: numba's cache of {', '.join(damaged)} could not be "
                         "read (damaged); removed, to be compiled afresh")
        if jit.cached() is False:
            progress.say(jit.NOTICE)
    from .scene.derived import fluid_cells
    cells = fluid_cells(scene)
    least = backend("fluid", fluid).min_cells_per_rank
    if ranks > 1 and least and cells / ranks < least:
        progress.say(f"warning: --np {ranks} splits a column of {cells} cells into "
                     f"{cells // ranks} per rank: below about {least} cells per rank "
                     f"the {fluid} wind's parallel solve costs more than it saves (OpenFOAM: "
                     "an 80-cell column on 2 ranks took 56 s against 8.6 s serial, "
                     "docs/openfoam.md)")


def run_scene(scene_ref, out, *, overrides=(), force=False, fluid="native", dem="native",
              quiet=False, resume=False, ranks: int | None = None,
              machine: Machine | str | None = None, from_run=None, tile: bool = False,
              threads: int | None = None, max_cost_s: float | None = None,
              copies: int | str = 1, scheduler: str | None = None,
              kick: bool = False) -> dict:
    """Run a scene into the run directory ``out``. ``from_run``: a finished run directory
    whose final state (RUN_DIR/state/) the run starts from instead of pouring (same grains
    and geometry; u* and other keys may differ); refused (exit 2) if it does not match.
    ``tile``: a scene K times as wide with K times the grains starts from K copies of it;
    ``kick``: the state gets the saturated start's velocity kick of bed.seed.
    ``resume``: continue the interrupted
    run in ``out`` from its last finished coupling iteration (same scene, overrides and
    backends); a finished run is left as it is. ``ranks``: MPI ranks for OpenFOAM and
    LAMMPS (default: the machine profile's); ``machine``: a Machine or a profile path
    (default $SANDFLOW_MACHINE, else local mpirun). ``threads``: threads of the native
    DEM's force loop (default: every core this process may use; the results do not
    depend on it). ``copies``: N (or "auto": one per core) copies of a concurrent run
    pooled into one answer, as local processes or, with ``scheduler`` (a Dask scheduler's
    address), as actors on that cluster (harness/coupling/copies.py)."""
    t_start, cpu_start = time.monotonic(), time.process_time()
    check_names(fluid, dem)
    scene = load(scene_ref, list(overrides))
    _resource_guard(scene, max_cost_s, out, scene_ref, overrides)
    n_copies = copies_for(scene, copies, scheduler)
    n_threads = _threads(threads)
    if not isinstance(machine, Machine):
        machine = load_machine(machine)
    ranks = machine.np if ranks is None else int(ranks)
    if ranks < 1:
        raise SceneError(f"--np {ranks}: must be at least 1", "--np", ranks)
    wind_kw, dem_kw, parallel_codes = parallel_options(fluid, dem, ranks, machine,
                                                       grains=scene.has_grains)
    if resume:
        finished = _resume_check(out, scene, fluid, dem, force)
        if finished is not None:
            Progress(quiet=quiet).say(f"sandflow run: {out} already finished "
                                      f"({finished.get('reason')}); nothing to do")
            return finished
    else:
        RunDir.check(out, force)
    # paths the backends cannot take are refused before anything is written
    for role, name in [("fluid", fluid)] + ([("dem", dem)] if scene.has_grains else []):
        why = backend(role, name).path_refusal(Path(out).expanduser().resolve())
        if why:
            raise SceneError(why, "--out", str(out))
    # build the solvers before touching the run directory: a missing backend is bad input
    col = column(scene)
    wind = wind_solver(fluid, scene, **wind_kw)
    grains = grain_solver(dem, scene, col, **dem_kw) if scene.has_grains else None
    identity = run_identity(dumps(scene), fluid, dem)
    # the mode's coupler (a wind-only run couples nothing: one steady solve, whatever the
    # mode); a pair of backends it cannot couple is refused before anything is written
    coupling = coupler_for(scene)
    why = coupling.refusal(wind, grains)
    if why:
        raise SceneError(why, "coupling.mode", scene.coupling.mode)
    start, start_record = _start(out, scene, col, grains, from_run, resume, tile, kick)
    # one writer per run directory: a second --force or --resume while this one writes
    # is refused (exit 2); the lock goes when this run does, however it ends
    lock = RunLock(out).acquire()
    try:
        rd = RunDir(out, force=force or resume, empty=force and not resume, identity=identity,
                    version=__version__)
        _write_header(rd, scene, identity, fluid, dem, resume, start, start_record)
        parallel = machine.record(ranks, parallel_codes)
        parallel["native_dem_threads"] = n_threads
        rd.write_json(MACHINE_FILE, parallel)   # a resumed run records where it went on
        progress = Progress(quiet=quiet, log=rd.file(RUN_LOG))
        progress.say(f"sandflow run '{scene.name}' -> {rd.path} (fluid {fluid}, dem {dem})"
                     + (f", {ranks} MPI ranks for {' and '.join(parallel_codes)}"
                        if ranks > 1 and parallel_codes else "")
                     + (" resuming" if resume else ""))
        _say_notices(progress, scene, grains, fluid, ranks, parallel_codes)
        vers = versions(wind, grains)

        segments = _Segments(rd, resume, t_start, cpu_start)
        if grains is not None:
            segments.work = grains.work

        def on_iteration(history) -> None:
            tables.write_history(rd, history)
            segments.update()

        def stage_dir(it: int, kind: str) -> Path:
            p = rd.file(f"stages/iter_{it:02d}/{kind}")
            p.mkdir(parents=True, exist_ok=True)
            _write_rerun_script(p.parent, it)
            return p

        from .output.vtk import VtkWriter
        vtk = VtkWriter(rd, scene)
        coupler = coupling.build(RunContext(
            scene, wind, grains, run_dir=rd.path, progress=progress,
            on_iteration=on_iteration, on_wind=vtk.wind, stage_dir=stage_dir, resume=resume,
            start=start, identity=identity, start_record=start_record, copies=n_copies,
            fluid=fluid, dem=dem, scheduler=scheduler, threads=n_threads))
        if n_copies > 1:
            segments.extra_cpu = lambda: coupler.extra_cpu_s
            parallel["copies"] = {"n": n_copies, "where": coupler.where}
            rd.write_json(MACHINE_FILE, parallel)
        try:
            return _finish(rd, scene, coupler, progress, start_record, segments, fluid,
                           dem, vers, parallel, grains, vtk)
        except BaseException as exc:
            # one boundary: whatever went wrong, the run directory says so (a failed summary
            # with the history so far, the traceback in logs/) and the run stays resumable
            written = _write_failure(rd, scene, coupler, exc, t_start, fluid, dem, vers,
                                     parallel, start_record)
            if isinstance(exc, (SandflowError, KeyboardInterrupt, SystemExit)):
                raise
            where = (f"the traceback is in {rd.file(TRACEBACK_FILE)}"
                     if written.get(TRACEBACK_FILE) else "no traceback could be written")
            import errno
            if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT,
                                                          errno.EROFS, errno.EACCES):
                raise SolverError(f"the run directory could not be written: "
                                  f"{exc.strerror} ({exc.filename or rd.path}); {where}; "
                                  "free space and --resume", solver="sandflow") from exc
            raise SolverError(f"internal error: {type(exc).__name__}: {exc} ({where})",
                              solver="sandflow") from exc
        finally:
            if grains is not None:
                try:
                    grains.close()       # a LAMMPS instance and its ranks go with the run
                except Exception as exc:  # noqa: BLE001 - must not hide the run's own outcome
                    print(f"sandflow: warning: closing the {grains.name} grain backend failed: "
                          f"{exc}", file=sys.stderr)
    finally:
        lock.release()


TRACEBACK_FILE = "logs/traceback.txt"


def available_memory_bytes() -> float | None:
    """MemAvailable of /proc/meminfo (None where it cannot be read)."""
    try:
        for line in open("/proc/meminfo"):
            if line.startswith("MemAvailable:"):
                return float(line.split()[1]) * 1024.0
    except (OSError, ValueError, IndexError):
        return None
    return None


def _cost_driver(scene, scene_ref, overrides) -> tuple[str, str]:
    """(the key that drives the worst-case cost, a sentence saying how): the ``--set``
    that alone raises the scene's own worst case the most, or, if none does, the largest
    factor of the DEM's estimate (grains x steps per simulated second x simulated time)."""
    from .scene.derived import DEM_COST_RATE, resources
    best = None
    if scene_ref is not None and overrides:
        try:
            base = resources(load(scene_ref, []))["worst_case_cpu_s"]
        except SceneError:
            base = None
        for text in overrides:
            try:
                cost = resources(load(scene_ref, [text]))["worst_case_cpu_s"]
            except SceneError:          # valid only with the others: not alone
                continue
            if base and cost > base * (1 + 1e-9) and (best is None or cost > best[1]):
                best = (text, cost)
        if best is not None:
            return (best[0].split("=", 1)[0].strip(),
                    f"the key that drives it: --set {best[0]} (alone it raises the scene's "
                    f"worst case from {base:.3g} to {best[1]:.3g} s)")
    from .scene.derived import contact_parameters
    if not scene.has_grains:
        return "fluid.cells", f"the fluid's solves on {scene.fluid.cells} cells (fluid.cells)"
    cp = contact_parameters(scene)
    mode = mode_of(scene)
    key, sim = mode.cap_key, mode.cap_text(scene)
    return (key, f"the DEM's estimate: bed.grains = {scene.bed.grains} x "
                 f"{1 / cp.time_step_s:.3g} steps per simulated second (dem.time_step "
                 f"{cp.time_step_s:.3g} s, from contact.stiffness and dem.steps_per_contact) "
                 f"x {sim} at {DEM_COST_RATE:.3g} grain-steps per CPU second")


def _resource_guard(scene, max_cost_s: float | None, out=None, scene_ref=None,
                    overrides=()) -> None:
    """Refuse (exit 2), before anything is written, a scene whose worst-case CPU estimate
    exceeds max_cost_s (default DEFAULT_MAX_COST_S; --max-cost inf lifts it), naming the
    key that drives the cost (``_cost_driver``), whose memory estimate (grains, cells,
    statistics bins, the DEM's grid) exceeds the memory available now, or whose output
    estimate exceeds the free disk under ``out``."""
    from .scene.derived import BYTES_PER_BIN, DEFAULT_MAX_COST_S, resources
    r = resources(scene)
    limit = DEFAULT_MAX_COST_S if max_cost_s is None else float(max_cost_s)
    if not limit > 0:
        raise SceneError(f"--max-cost {max_cost_s}: must be > 0 (seconds)", "--max-cost",
                         max_cost_s)
    if r["worst_case_cpu_s"] > limit:
        key, how = _cost_driver(scene, scene_ref, overrides)
        raise SceneError(
            f"this scene may cost up to {r['worst_case_cpu_s']:.3g} CPU seconds in the worst "
            f"case (sandflow check prints the estimate), over --max-cost {limit:.3g} s; "
            f"{how}; raise --max-cost (or give --max-cost inf) to run it anyway", key,
            r["worst_case_cpu_s"])
    free = available_memory_bytes()
    if free is not None and r["memory_estimate_bytes"] > free:
        bins = r["statistics_bins"]
        by_bins = bins > 1e6          # the bins, not the grains, fill the memory
        raise SceneError(
            f"this scene needs about {r['memory_estimate_bytes'] / 1e9:.3g} GB "
            f"({scene.bed.grains} grains, {r['fluid_cells']} fluid cells), more than the "
            f"{free / 1e9:.3g} GB available on this machine"
            + (f"; {bins} statistics bins of dem.bin_height = {scene.dem.bin_height:g} d "
               f"take {bins * BYTES_PER_BIN / 1e9:.3g} GB of it" if by_bins else ""),
            "dem.bin_height" if by_bins else "bed.grains",
            scene.dem.bin_height if by_bins else scene.bed.grains)
    if out is not None:
        import shutil
        p = Path(out).expanduser().resolve()
        try:
            while not p.exists() and p != p.parent:
                p = p.parent
            disk = shutil.disk_usage(p).free
        except OSError:       # a name too long, no such place: RunDir.check says which
            disk = None
        if disk is not None and r["output_estimate_bytes"] > disk:
            raise SceneError(
                f"this run would write about {r['output_estimate_bytes'] / 1e9:.3g} GB "
                f"({r['statistics_bins']} statistics bins), more than the "
                f"{disk / 1e9:.3g} GB free under {p}", "--out", str(out))
SEGMENTS_FILE = "stages/segments.json"


class _Segments:
    """The wall and CPU time of each segment of a run (the first, and each --resume),
    kept in stages/segments.json and updated after every coupling iteration or block, so
    a killed segment counts up to its last finished iteration (the work after it was
    lost and is done again). A run's wall_time_s and cpu_time_s are the sums."""

    def __init__(self, rd, resume: bool, t_start: float, cpu_start: float):
        self.rd, self.t0, self.c0 = rd, t_start, cpu_start
        #: CPU seconds spent outside this process in this segment (a run's copies)
        self.extra_cpu = lambda: 0.0
        #: the grain backend's work in this segment (its work() dict), or None
        self.work = lambda: None
        self.before: list[dict] = []
        path = rd.file(SEGMENTS_FILE)
        if resume and path.is_file():
            try:
                self.before = [{k: float(s[k]) for k in ("wall_s", "cpu_s", *WORK_KEYS)
                                if k in s}
                               for s in json.loads(path.read_text())["segments"]]
            except (ValueError, KeyError, TypeError):
                self.before = []   # a damaged record: count this segment alone
        self.update()

    def update(self) -> tuple[float, float, list[dict]]:
        now = dict(wall_s=time.monotonic() - self.t0,
                   cpu_s=time.process_time() - self.c0 + float(self.extra_cpu()))
        w = self.work()
        if w:
            now.update({k: int(w[k]) for k in WORK_KEYS if k in w})
        segs = self.before + [now]
        self.rd.write_json(SEGMENTS_FILE, {"segments": segs})
        return (sum(s["wall_s"] for s in segs), sum(s["cpu_s"] for s in segs), segs)

    def total_work(self, work: dict) -> dict:
        """``work`` (this segment's, from the grain backend) with the grain-steps of the
        segments before it added (a resumed run did them too)."""
        out = dict(work)
        for k in WORK_KEYS:
            if k in out:
                out[k] = int(out[k] + sum(s.get(k, 0) for s in self.before))
        if out.get("grain_steps"):
            out["asleep_share"] = 1.0 - out.get("integrated_grain_steps", 0) / out["grain_steps"]
        return out


WORK_KEYS = ("grain_steps", "integrated_grain_steps")   # summed over a run's segments


COPIES_ENV = "SANDFLOW_COPIES"   # the default of --copies (else auto)


def copies_for(scene, copies, scheduler: str | None = None) -> int:
    """How many copies a run of ``scene`` runs on: ``copies`` (a whole number >= 1;
    "auto": one per core this process may use; None: $SANDFLOW_COPIES, else auto) where the
    scene can be pooled (the concurrent mode, with grains), else 1; bad input is exit 2."""
    from .coupling.copies import default_copies
    if copies is None:             # the command line's default
        copies = os.environ.get(COPIES_ENV, "").strip() or "auto"
    auto = str(copies).strip().lower() == "auto"
    if auto:
        n = default_copies()
    else:
        try:
            n = int(str(copies).strip())
        except ValueError:
            n = 0
        if n < 1 or str(n) != str(copies).strip():
            raise SceneError(f"--copies {copies}: a whole number >= 1, or auto (one per "
                             "core)", "--copies", copies)
    poolable = mode_of(scene).poolable and scene.has_grains
    if n > 1 and not poolable:
        if auto:
            return 1
        raise SceneError(f"--copies {n}: a run is pooled over copies in the concurrent "
                         f"mode only (this scene: coupling.mode = {scene.coupling.mode!r}"
                         + ("" if scene.has_grains else ", no grains") + ")",
                         "--copies", copies)
    if scheduler and n == 1 and not auto:
        raise SceneError("--scheduler: runs copies on a Dask cluster; give --copies N >= 2",
                         "--scheduler", scheduler)
    return n


def _threads(n: int | None) -> int:
    """Set the native DEM's threads (--threads); a bad count is bad input (exit 2)."""
    from .backends import native_dem
    try:
        return native_dem("threads").use(n)
    except ValueError as exc:
        raise SceneError(f"--threads {n}: {exc}", "--threads", n) from None


FAILED = "failed: "   # how the reason of a failed (maybe resumable) run's summary begins


def failed(summary: dict) -> bool:
    """Whether a summary.json is a failed run's (stopped by a signal or an error), not a
    finished run's verdict: --resume, a rerun batch and the walk's archive redo such runs."""
    return str(summary.get("reason", "")).startswith(FAILED.strip())


def _write_failure(rd, scene, coupler, exc, t_start, fluid, dem, vers, parallel,
                   start_record) -> dict:
    """The failed summary.json, logs/traceback.txt and the history so far, each on its own;
    never raises (a full disk or a read-only directory must not hide the original error).
    Returns {file: whether it was written}."""
    import traceback
    if isinstance(exc, KeyboardInterrupt):
        reason = FAILED + "interrupted (SIGINT); resumable with --resume"
    elif isinstance(exc, Interrupted):
        reason = f"{FAILED}{exc}; resumable with --resume"
    elif isinstance(exc, SandflowError):
        reason = f"{FAILED}{exc}"
    elif isinstance(exc, OSError) and exc.strerror:
        reason = f"{FAILED}the run directory could not be written: {exc.strerror} ({exc})"
    else:
        reason = f"{FAILED}internal error: {type(exc).__name__}: {exc}"
    written = {}
    # the summary first: it is what --resume, a batch and a user read (on a full disk the
    # small files may still fit where the traceback does not)
    for name, write in (
            ("summary.json", lambda: rd.write_json("summary.json", {
                "scene": scene.name, "converged": False, "reason": reason,
                "coupling_mode": scene.coupling.mode,
                "coupling_iterations": max(len(coupler.history) - 1, 0),
                "wall_time_s": time.monotonic() - t_start,
                "backends": {"fluid": fluid, "dem": dem}, "versions": vers,
                "parallel": parallel, "start": start_record})),
            (TRACEBACK_FILE, lambda: rd.write_text(
                TRACEBACK_FILE, "".join(traceback.format_exception(exc)))),
            ("history.csv", lambda: tables.write_history(rd, coupler.history))):
        try:
            write()
            written[name] = True
        except Exception as second:  # noqa: BLE001 - report, keep the first error
            written[name] = False
            print(f"sandflow: warning: could not write {name} into {rd.path} "
                  f"({type(second).__name__}: {second})", file=sys.stderr)
    return written


def _finish(rd, scene, coupler: CouplerProtocol, progress, start_record, segments, fluid,
            dem, vers, parallel, grains, vtk) -> dict:
    result = coupler.run()
    final_grains = coupler.final_grains   # a run on copies: copy 0's
    if final_grains is None and grains is not None:
        final_grains = grains.state
    tables.write_wind_profile(rd, scene, result.wind, result.wind_clear, result.sources)
    vtk.wind(result.iterations + 1, result.wind, result.sources, name="wind_result.vtu",
             time_s=final_grains.time_s if final_grains is not None else 0.0)
    if result.stage is not None:
        tables.write_grain_profile(rd, scene, result.stage.stats)
        vtk.grains(result.stage.snapshots, result.stage.snapshot_winds or result.stage_wind)
    if grains is not None and result.stage is not None:   # the state a --from run starts from
        save_final_state(rd.path, scene, final_grains, result.wind,
                         {"fluid": fluid, "dem": dem}, sources=result.sources)
    if scene.output.figures:
        from .output import figures
        figures.write_all(rd, scene, result)
    wall_s, cpu_s, record = segments.update()
    summary = summarise(scene, result, wall_s, fluid, dem, vers)
    summary["parallel"] = parallel
    summary["cpu_time_s"] = cpu_s
    # how many batches the profiles' bands (figures/*.csv *_std_error) come from
    summary["profile_batches"] = (getattr(result, "profile_errors", None) or {}).get("batches")
    summary["segments"] = record
    # the CPU one flux at 10 % costs at this run's rate (docs/tradeoff.md, "Cost per answer")
    summary["cost_per_answer_cpu_s"] = cost_at_target(
        cpu_s, summary["flux_kg_per_m_s"], summary["flux_std_error_kg_per_m_s"], ANSWER_ERROR)
    work = coupler.dem_work or (segments.total_work(grains.work())
                                                  if grains is not None else None)
    if work:                                           # grain-steps integrated / asleep
        summary["dem_work"] = work
    if coupler.launched:   # the grains the seeded start launched (a resume keeps the record)
        start_record = dict(start_record, launched=coupler.launched)
        rd.write_json(START_RECORD, start_record)
    summary["start"] = start_record
    summary["warnings"] = list(getattr(result, "warnings", []) or [])   # also on stderr
    rd.write_json("summary.json", summary)
    if not start_record.get("tiled"):   # the next run of this scene may start from here
        kept = saturated.store(scene, rd.path, summary)
        if kept is not None:
            progress.say(f"kept the final state as the saturated start of this scene: {kept}")
    verdict = "converged" if summary["converged"] else "NOT converged"
    progress.say(f"{verdict}: {summary['reason']}")
    se = summary.get("flux_std_error_kg_per_m_s")
    se_text = f" +- {se:.2g}" if se is not None and math.isfinite(se) else ""
    progress.say(f"flux {summary['flux_kg_per_m_s']:.4g}{se_text} kg/(m s), Kawamura at u* = "
                 f"{summary['u_star_m_per_s']:.4g} m/s: {summary['kawamura_flux_kg_per_m_s']:.4g}"
                 f" kg/(m s); wall time {summary['wall_time_s']:.1f} s; see {rd.path}")
    cf = summary.get("classic_fluxes_kg_per_m_s")
    if cf:
        progress.say("classic formulas at that u*: " + ", ".join(
            f"{name} {cf[key]:.3g}" for key, name in CLASSIC_NAMES.items()) + " kg/(m s)")
    b = summary.get("kawamura_budget")
    if b is not None:
        progress.say(f"against Kawamura: the grains carry {b['stress_share']:.2f} of its stress "
                     f"(surface u* {b['surface_fluid_u_star_m_per_s']:.3g} m/s), and move "
                     f"{b['transport_efficiency']:.2f} of its flux per unit of that stress")
    return summary
