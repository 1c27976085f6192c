"""The ``sandflow`` command: check a scene, run a coupled simulation.

Exit codes: 0 done; 2 bad input (including a refused DEM step); 3 a solver failed or
diverged; 1 anything else.
"""
from __future__ import annotations

import argparse
import json
import sys

from . import __version__
from .errors import SandflowError, SceneError
from .scene.loader import BUILTIN


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own errors are bad input too: exit 2
        self.print_usage(sys.stderr)
        raise SceneError(f"{self.prog}: {message}")


def _parser() -> argparse.ArgumentParser:
    from .backends import DEM, FLUID     # the registry's names, not a list kept here
    p = _Parser(prog="sandflow", description="Wind-blown sand: k-epsilon wind fused with "
                "granular DEM (Gotoh, Sakai & Harada).")
    p.add_argument("--version", action="version", version=f"sandflow {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def mpi_args(sp):
        sp.add_argument("--np", type=int, default=None, metavar="N",
                        help="MPI ranks for OpenFOAM (decomposePar + parallel simpleFoam) and "
                        "LAMMPS (standalone lmp); default: the machine profile's, else 1")
        sp.add_argument("--machine", default=None, metavar="TOML",
                        help="machine profile: launchers (mpirun, srun, ...) and ranks; "
                        "default $SANDFLOW_MACHINE, else local mpirun (harness/machine.py)")

    def scene_args(sp):
        sp.add_argument("scene", help=f"built-in scene name ({', '.join(BUILTIN)}) or a TOML file")
        sp.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="SECTION.KEY=VALUE", help="override a scene key (repeatable)")

    c = sub.add_parser("check", help="validate a scene and print what a run will cost")
    scene_args(c)
    c.add_argument("--json", action="store_true", help="print the report as JSON")
    c.add_argument("--copies", default=None, metavar="N|auto",
                   help="the copies a run would pool (as run --copies; default "
                   "$SANDFLOW_COPIES, else auto)")
    c.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="as run --scheduler: where the copies would run")

    r = sub.add_parser("run", help="run the coupled simulation")
    scene_args(r)
    r.add_argument("--out", required=True, help="run directory (refused if not empty)")
    r.add_argument("--force", action="store_true", help="overwrite a non-empty run directory")
    r.add_argument("--fluid", default="native", help=f"wind backend: {' | '.join(FLUID)}")
    r.add_argument("--dem", default="native", help=f"grain backend: {' | '.join(DEM)}")
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.add_argument("--resume", action="store_true",
                   help="continue the interrupted run in --out from its last finished "
                   "coupling iteration (same scene, --set and backends as it was started with)")
    r.add_argument("--from", dest="from_run", default=None, metavar="RUN_DIR",
                   help="start from the final state of a finished run (RUN_DIR/state/: its "
                   "grains and wind) instead of pouring; the grains and geometry must match "
                   "the scene, u* and other keys may differ")
    r.add_argument("--tile", action="store_true",
                   help="with --from: a scene exactly K times as wide, with K times the "
                   "grains, starts from K copies of the state side by side (a wider slab "
                   "for a lower wind; docs/fluxlaw_runs.md)")
    r.add_argument("--kick", action="store_true",
                   help="with --from: give the state the saturated start's velocity kick "
                   "(1e-6 m/s, drawn from bed.seed), so runs of two seeds from one state "
                   "part (as sandflow threshold's first trials do)")
    r.add_argument("--max-cost", type=float, default=None, metavar="SECONDS", dest="max_cost",
                   help="refuse a scene whose worst-case CPU estimate (sandflow check) "
                        "exceeds this; default 1e5 s, 'inf' lifts it")
    r.add_argument("--threads", type=int, default=None, metavar="N",
                   help="threads of the native DEM's force loop (default: every core this "
                   "process may use, shared among the copies; results do not depend on it)")
    r.add_argument("--copies", default=None, metavar="N|auto",
                   help="concurrent mode: N copies of the run, parted by their own kicks "
                   "after one spin-up, pooled into one flux with one standard error "
                   "(default $SANDFLOW_COPIES, else auto: one per core; 1: one process; "
                   "docs/coupling.md)")
    r.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the copies as actors on this Dask scheduler (e.g. "
                   "tcp://HOST:8786) instead of local processes")
    mpi_args(r)

    rr = sub.add_parser("rerun", help="one coupling iteration of a run again, by hand, from "
                        "the state the run kept; compared with the record")
    rr.add_argument("run_dir", help="a sandflow run directory")
    rr.add_argument("iteration", type=int, help="the coupling iteration (1, 2, ...)")
    rr.add_argument("--out", default=None, help="directory for the rerun (default "
                    "RUN_DIR/reruns/iter_NN; refused if not empty)")
    rr.add_argument("--force", action="store_true", help="overwrite a non-empty --out")
    rr.add_argument("--quiet", action="store_true", help="no progress lines")
    mpi_args(rr)

    w = sub.add_parser("sweep", help="run a parameter grid: one run directory per point")
    w.add_argument("scene", help=f"built-in scene name ({', '.join(BUILTIN)}) or a TOML file")
    w.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="SECTION.KEY=V1[,V2,...]",
                   help="a scene key; comma-separated values make a sweep axis (repeatable; "
                   "several axes give their Cartesian product)")
    w.add_argument("--out", required=True, help="sweep directory (rerun into it to resume)")
    from .studies.sweep import add_batch_arguments
    add_batch_arguments(w)
    mpi_args(w)

    fl = sub.add_parser("fluxlaw", help="flux against u* by continuation (each point --from "
                        "the previous), per seed; the cessation threshold")
    scene_args(fl)
    from .studies.fluxlaw import add_arguments as fluxlaw_arguments
    fluxlaw_arguments(fl)
    mpi_args(fl)

    th = sub.add_parser("threshold", help="the cessation threshold: bisection in u* from "
                        "transporting states, a survival rule, seeds (docs/threshold.md)")
    scene_args(th)
    from .studies.threshold import add_arguments as threshold_arguments
    threshold_arguments(th)
    mpi_args(th)

    x = sub.add_parser("crosscheck", help="native solvers against OpenFOAM and LAMMPS on "
                       "identical inputs; writes DIR/crosscheck.{json,md}")
    scene_args(x)
    x.add_argument("--out", required=True, help="output directory (refused if not empty)")
    x.add_argument("--sources", default=None, metavar="NPZ_OR_RUN_DIR",
                   help="grain sources for the wind comparison: a sources npz, a run "
                   "directory (its last stages/iter_NN/wind/sources.npz) or 'dense-bed' "
                   "(a stiff drag in the bed under a thin saltation layer)")
    x.add_argument("--quiet", action="store_true", help="no per-metric lines")
    x.add_argument("--dem-stats", type=float, default=0.0, metavar="SECONDS", help="also "
                   "native vs LAMMPS statistics on a frozen wind, SECONDS simulated each")
    x.add_argument("--dem-pair", default="native:lammps-library", metavar="A:B",
                   help="with --dem-stats: the two DEM set-ups (native, lammps-library, "
                   "lammps-standalone-N for lmp on N MPI ranks)")
    x.add_argument("--dem-wind-factor", type=float, default=1.0, metavar="F",
                   help="with --dem-stats: scale the frozen wind by F (> 1 keeps a narrow "
                   "bed's transport alive under a converged run's wind)")
    x.add_argument("--dem-prerun", type=float, default=0.0, metavar="SECONDS",
                   help="with --dem-stats: every set-up starts from the native state after "
                   "SECONDS under the (scaled) wind")
    x.add_argument("--dem-warmup", type=float, default=0.05, metavar="SECONDS",
                   help="with --dem-stats: simulated seconds discarded first by each set-up")
    from .studies.crosscheck_coupled import add_arguments as coupled_arguments
    coupled_arguments(x)

    t = sub.add_parser("tradeoff", help="speed against accuracy: knob ladders, Pareto chart, "
                       "recommendation (docs/tradeoff.md)")
    scene_args(t)
    from .studies.tradeoff import add_arguments as tradeoff_arguments
    tradeoff_arguments(t)

    v = sub.add_parser("view", help="render a run's grains and wind to a PNG (off-screen)")
    v.add_argument("run_dir", help="a sandflow run directory")
    v.add_argument("--png", help="output PNG (default RUN_DIR/figures/view.png)")
    v.add_argument("--time", type=float, default=None,
                   help="snapshot time in s (default: the last one)")
    v.add_argument("--size", default="1000x1000", help="image size WxH in pixels")
    return p


def _view(args) -> int:
    from .output.view import render
    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
        if w <= 0 or h <= 0:
            raise ValueError
    except ValueError:
        raise SceneError(f"--size {args.size!r}: expected WxH in pixels, e.g. 1000x1000",
                         "--size", args.size) from None
    if w > 20000 or h > 20000 or w * h > 100e6:   # 1e5 x 1e5 was a MemoryError
        raise SceneError(f"--size {args.size}: at most 20000 pixels a side and 1e8 in all "
                         f"({w * h:.3g} asked)", "--size", args.size)
    out = render(args.run_dir, args.png, args.time, (w, h))
    print(out)
    return 0


def _print_check(scene, rep: dict) -> None:
    lines = [f"scene '{scene.name}': valid"]
    labels = {
        "grain_mass_kg": ("grain mass", "kg"),
        "inertial_mass_kg": ("inertial mass (with added mass)", "kg"),
        "kn_n_per_m": ("normal stiffness k_n", "N/m"),
        "kt_n_per_m": ("tangential stiffness k_t", "N/m"),
        "gamma_n_per_s": ("normal damping gamma_n", "1/s"),
        "gamma_t_per_s": ("tangential damping gamma_t", "1/s"),
        "grains_per_column": ("grains per column of the bed", ""),
        "wall_restitution": ("restitution against the floor", ""),
        "contact_time_s": ("contact time", "s"),
        "stable_time_step_s": ("stable DEM step (packed bed)", "s"),
        "time_step_s": ("chosen DEM step", "s"),
        "steps_per_contact": ("steps per contact (mean pair; smallest pair: "
                              "dem.steps_per_contact)", ""),
        "steps_per_simulated_second": ("steps per simulated second", ""),
        "bed_width_m": ("bed width", "m"),
        "bed_width_over_d": ("bed width / d", ""),
        "overlap_under_bed_weight_over_d": ("overlap under the bed's weight / d", ""),
        "overlap_at_impact_over_d": ("overlap at impact / d", ""),
        "impact_speed_m_per_s": ("  impact speed", "m/s"),
        "threshold_u_star_m_per_s": ("Bagnold threshold u*t", "m/s"),
        "kawamura_flux_kg_per_m_s": (f"Kawamura flux at u* = {scene.wind.u_star} m/s",
                                     "kg/(m s)"),
        "worst_case_simulated_time_s": ("DEM time, worst case (all stages at cap)", "s"),
        "worst_case_grain_steps": ("grain-steps, worst case", ""),
        "worst_case_cpu_s_at_5M_grain_steps_per_s": ("cost, worst case at 5e6 grain-steps/s",
                                                     "s"),
        "fluid_cells": ("fluid cells (with the bed's)", ""),
        "worst_case_fluid_cpu_s": ("fluid cost, worst case (every solve steady)", "s"),
        "worst_case_cpu_s": ("total cost, worst case (run --max-cost)", "s"),
        "memory_estimate_bytes": ("memory, estimate", "bytes"),
    }
    labels["expected_grains_in_flight"] = ("grains in flight expected (Kok 2012 flux)", "")
    labels["sleeping"] = ("sleeping grains", "")
    labels["copies"] = ("copies pooled into one answer (run --copies)", "")
    labels["start"] = ("start", "")
    labels["width_for_10_grains_in_flight_m"] = ("width holding 10 grains in flight", "m")
    for key, value in rep.items():
        if key == "warnings":
            continue
        label, unit = labels.get(key, (key, ""))
        if isinstance(value, float):
            lines.append(f"  {label:48s} {value:.4g} {unit}".rstrip())
        else:
            lines.append(f"  {label:48s} {value}")
    lines += [f"warning: {w}" for w in rep.get("warnings", [])]
    print("\n".join(lines))


def _check(args) -> int:
    from .coupling import saturated
    from .runner import copies_for
    from .scene import load, report
    from .scene.modes import mode_of
    scene = load(args.scene, args.overrides)
    rep = report(scene)
    from .scene.derived import DEFAULT_MAX_COST_S
    worst = rep.get("worst_case_cpu_s")
    if worst is not None and worst > DEFAULT_MAX_COST_S:
        rep.setdefault("warnings", []).append(
            f"sandflow run refuses this scene as it stands: its worst case, {worst:.3g} "
            f"CPU s, is over the default --max-cost of {DEFAULT_MAX_COST_S:.3g} s (give "
            "--max-cost, or inf, to run it)")
    n = copies_for(scene, args.copies, args.scheduler)
    rep["copies"] = (f"{n} ({'actors on the Dask cluster ' + args.scheduler if args.scheduler else 'local processes'})"
                     if n > 1 else "1 (this process)")
    entry = saturated.lookup(scene)
    if not mode_of(scene).in_time:  # stages from the start: no spin-up is discarded
        rep["start"] = (f"saturated state {entry}" if entry is not None else
                        "from rest (a poured and settled bed)") + \
            f", then stages of dem.max_time = {scene.dem.max_time:g} s"
    else:
        rep["start"] = (f"saturated state {entry} (spin-up {scene.coupling.saturated_spin_up:g} s"
                        f"{', then each copy' if n > 1 else ''})" if entry is not None else
                        f"from rest (spin-up {scene.coupling.spin_up:g} s"
                        + (f", then {scene.coupling.saturated_spin_up:g} s per copy"
                           if n > 1 else "") + ")")
    if args.json:   # JSON has no Infinity or NaN: null means "undefined here"
        from .output.rundir import _jsonable
        print(json.dumps(_jsonable(rep), indent=1, allow_nan=False))
    else:
        _print_check(scene, rep)
    return 0


def _run(args) -> int:
    """0 for a result, NO_RESULT_EXIT (4) for a run that ended without one."""
    from .errors import NO_RESULT_EXIT
    from .runner import run_scene
    summary = run_scene(args.scene, args.out, overrides=args.overrides, force=args.force,
              fluid=args.fluid, dem=args.dem, quiet=args.quiet, resume=args.resume,
              ranks=args.np, machine=args.machine, from_run=args.from_run,
              tile=args.tile, kick=args.kick, threads=args.threads, max_cost_s=args.max_cost,
              copies=args.copies, scheduler=args.scheduler)
    return 0 if summary.get("converged") else NO_RESULT_EXIT


def _rerun(args) -> int:
    from .studies.rerun import rerun_iteration
    rerun_iteration(args.run_dir, args.iteration, args.out, force=args.force, ranks=args.np,
                    machine=args.machine, quiet=args.quiet)
    return 0


def _sweep(args) -> int:
    """3 if a point failed, else 4 (NO_RESULT_EXIT) if a point ended without a result
    (recorded as converged false; the other points ran on), else 0."""
    from .errors import NO_RESULT_EXIT
    from .studies.sweep import Batch, sweep
    rec = sweep(args.scene, args.out, args.overrides, batch=Batch.from_args(args))
    failed = [p for p in rec["points"] if p["status"] != "ok"]
    empty = [p for p in rec["points"] if p["status"] == "ok" and not p.get("converged")]
    if not args.quiet:
        print(f"{len(rec['points']) - len(failed)} of {len(rec['points'])} points ok"
              + (f", {len(empty)} of them without a result" if empty else "")
              + f"; see {args.out}/sweep.csv")
    for p in empty:
        print(f"sandflow: point {p['point']} ended without a result: {p.get('reason')}",
              file=sys.stderr)
    if failed:
        for p in failed:
            print(f"sandflow: point {p['point']} failed: {p['error'].splitlines()[0]}",
                  file=sys.stderr)
        return 3
    return NO_RESULT_EXIT if empty else 0


def _crosscheck(args) -> int:
    from .studies.crosscheck import crosscheck, dem_stats_options
    opts = dem_stats_options(args.dem_pair, args.dem_wind_factor, args.dem_prerun,
                             args.dem_warmup)
    rec = crosscheck(args.scene, args.out, args.overrides, sources=args.sources,
                     quiet=args.quiet, dem_stats_s=args.dem_stats, coupled=args.coupled,
                     scatter=args.scatter, seeds=args.seeds, coupled_only=args.coupled_only,
                     dem_options=opts)
    if rec["failed"]:
        print(f"sandflow: crosscheck failed: {'; '.join(rec['failed'])} "
              f"(see {args.out}/crosscheck.md)", file=sys.stderr)
        return 3
    if not args.quiet:
        print(f"crosscheck passed: {len(rec['metrics'])} metrics; see {args.out}/crosscheck.md")
    return 0


def _fluxlaw(args) -> int:
    from .studies.fluxlaw import main
    return main(args)


def _threshold(args) -> int:
    from .studies.threshold import main
    return main(args)


def _tradeoff(args) -> int:
    from .studies.tradeoff import main
    return main(args)


def _on_sigterm(signum, frame):
    """SIGTERM, or SIGHUP (the terminal a run was started from went away): the run stops
    as on SIGTERM, with a failed summary and its checkpoint kept (exit 128 + signal)."""
    import signal
    from .errors import Interrupted
    raise Interrupted(signal.Signals(signum).name, signum)


def main(argv=None) -> int:
    """Exit codes: 0 done, 2 bad input, 3 a solver (or sandflow itself) failed, 4 a run (or
    a sweep's point) ended without a result, 130 SIGINT,
    143 SIGTERM, 129 SIGHUP; every failure is one line on stderr (tracebacks go to the
    run's logs/)."""
    import signal
    previous = {}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        try:
            previous[sig] = signal.signal(sig, _on_sigterm)
        except ValueError:   # not the main thread (a worker): leave the handlers alone
            pass
    try:
        args = _parser().parse_args(argv)
        return {"check": _check, "run": _run, "view": _view,
                "sweep": _sweep, "crosscheck": _crosscheck,
                "tradeoff": _tradeoff, "rerun": _rerun,
                "fluxlaw": _fluxlaw, "threshold": _threshold}[args.command](args)
    except SandflowError as exc:
        print(f"sandflow: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("sandflow: interrupted (SIGINT)", file=sys.stderr)
        return 130
    except SystemExit as exc:  # --help / --version
        return int(exc.code or 0)
    except BrokenPipeError:   # the reader of our output went away (`sandflow check | head`)
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())   # no error at exit
        return 141                                   # 128 + SIGPIPE, as a shell reports it
    except Exception as exc:  # noqa: BLE001 - a bug: one line, the traceback in a file
        import tempfile
        import traceback
        fd, path = tempfile.mkstemp(prefix="sandflow-traceback-", suffix=".txt")
        with open(fd, "w") as fh:
            fh.write("".join(traceback.format_exception(exc)))
        print(f"sandflow: internal error: {type(exc).__name__}: {exc} (traceback: {path})",
              file=sys.stderr)
        return 3
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
