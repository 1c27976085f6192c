"""The wind column solved by OpenFOAM's simpleFoam (kEpsilon), with the grains' sources.

The case is written by ``foam_case`` (a pure function of the scene and the sources), run
through ``harness.launch`` (one log per command in the case directory) and read back
with PyFoam. The result is never trusted from the solver's own "converged" line: the
fields must be finite, the cell centres must be the column's, the k and epsilon
residuals must have fallen below the tolerance and the column's momentum balance
(drive = wall shear + drag) must close; otherwise SolverError (exit 3), and the case
directory with its logs is kept.
"""
from __future__ import annotations

import math
import re
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ... import launch
from ...atomic import atomic_file
from ...errors import CommandFailed, Runaway, SceneError, SolverError
from ...scene.model import Scene
from . import foam_case
from .. import loglaw, profile_tools
from ..base import GrainSources, WindProfile, WindSolver
from ..grid import column as build_column

#: |drive - wall - drag| / drive above which a run is declared not converged
MOMENTUM_TOLERANCE = 1.0e-4
#: in a continuation the final k, epsilon residuals must be below this times their maximum
RESIDUAL_FALL = 1.0e-3
RESIDUAL_FLOOR = 1.0e-6
#: ... and U must change by less than this (relative to max U) over a segment,
U_CHANGE_TOLERANCE = 1.0e-6
#: or, while the segment-to-segment changes shrink geometrically (ratio rho), the
#: remaining iteration error they imply, d rho / (1 - rho), must be below this
ITERATION_ERROR_TOLERANCE = 1.0e-4
#: starts of one case (the relaxation halved each time a run blows up under a sink)
MAX_ATTEMPTS = 5
#: k above this times u*^2/sqrt(Cmu) anywhere is a run-away, not a solution
K_RUNAWAY_FACTOR = 100.0
#: rho above which the changes are not taken as contracting
CONTRACTION_LIMIT = 0.95
STALL_FLOOR = 1.0e-10
# Extrapolation of a slowly contracting continuation (serial only): when three successive
# segments shrank U's change by a steady ratio rho (within EXTRAPOLATION_SPREAD, rho in
# EXTRAPOLATION_RATIOS), the fields jump to x + rho/(1-rho) (x - x_prev), the fixed point
# of that geometric decay, and SIMPLE continues from there; acceptance still needs two
# fresh contracting segments of SIMPLE's own iteration.
EXTRAPOLATION_RATIOS = (0.5, 0.98)
EXTRAPOLATION_SPREAD = 0.05
MAX_EXTRAPOLATIONS = 10
_RESIDUAL_RE = re.compile(r"Solving for (\w+), Initial residual = ([^,\s]+)")
_TIME_RE = re.compile(r"^Time = (\S+)\s*$", re.M)
_CONVERGED_RE = re.compile(r"SIMPLE solution converged in (\S+) iterations")


def _read_field(path: Path):
    """internalField of an OpenFOAM field file as an (N,) or (N, 3) array (PyFoam)."""
    from PyFoam.RunDictionary.ParsedParameterFile import ParsedParameterFile
    field = ParsedParameterFile(str(path))["internalField"]
    return _field_values(field)


def _field_values(field) -> np.ndarray:
    if field.isUniform():
        v = field.val
        return np.array([float(x) for x in v]) if hasattr(v, "vals") else np.array([float(v)])
    vals = field.val
    if vals and hasattr(vals[0], "vals"):
        return np.array([[float(x) for x in v] for v in vals])
    return np.array([float(x) for x in vals])


def _read_patch_value(path: Path, patch: str) -> np.ndarray:
    from PyFoam.RunDictionary.ParsedParameterFile import ParsedParameterFile
    return _field_values(ParsedParameterFile(str(path))["boundaryField"][patch]["value"])


def parse_log(text: str) -> dict:
    """Iterations, convergence line and per-field initial residual histories."""
    residuals: dict[str, list[float]] = {}
    for name, val in _RESIDUAL_RE.findall(text):
        try:
            residuals.setdefault(name, []).append(float(val))
        except ValueError:
            residuals.setdefault(name, []).append(float("nan"))
    times = _TIME_RE.findall(text)
    m = _CONVERGED_RE.search(text)
    return dict(iterations=int(float(times[-1])) if times else 0,
                simple_converged=m is not None,
                residuals={k: np.array(v) for k, v in residuals.items()})


def _latest_time_dir(case: Path) -> Path:
    times = []
    for p in case.iterdir():
        try:
            t = float(p.name)
        except ValueError:
            continue
        if p.is_dir() and t > 0:
            times.append((t, p))
    if not times:
        raise SolverError("no time directory was written", solver="openfoam",
                          directory=case, where="reading results")
    return max(times)[1]


def _write_grain_fields(time_dir: Path, scene: Scene, sources, U_m_per_s) -> None:
    """The grains' fields (foam_case.GRAIN_FIELDS) into one time directory of the case."""
    n = len(np.asarray(U_m_per_s))
    for name, text in foam_case.grain_field_files(scene, sources, U_m_per_s, n,
                                                  time_dir.name).items():
        (time_dir / name).write_text(text)


#: logs at least this long (bytes) are kept gzip-compressed once their solve is accepted,
#: except the last simpleFoam segment's, which stays whole (docs/rundir.md)
TRIM_LOGS_ABOVE_BYTES = 64 * 1024


def _trim_logs(case: Path, last_log: Path) -> None:
    """gzip every large log of the case but the last segment's (a steady solve of
    quick's column wrote 1.3 MB + 5 x 0.43 MB of simpleFoam logs; compressed about a
    tenth); the originals are removed once the .gz is whole."""
    import gzip
    for log in sorted(case.glob("log.*")):
        if (log == last_log or log.suffix == ".gz" or not log.is_file()
                or log.stat().st_size < TRIM_LOGS_ABOVE_BYTES):
            continue
        def compress(fh, log=log):
            with open(log, "rb") as src, gzip.GzipFile(fileobj=fh, mode="wb",
                                                       compresslevel=6) as dst:
                shutil.copyfileobj(src, dst)
        atomic_file(log.with_name(log.name + ".gz"), compress)
        log.unlink()


def _clean_stale(case: Path, keep_attempts: bool = False) -> None:
    """Remove results of an earlier run in this case dir (time dirs > 0, processors, its
    replay and extrapolations; its failed attempts unless keep_attempts: a retry keeps
    the attempts it has just set aside)."""
    if not case.exists():
        return
    for p in case.iterdir():
        stale = (p.name.startswith(("processor", "extrapolation_"))
                 or (p.name.startswith("attempt_") and not keep_attempts)
                 or p.name in ("postProcessing", REPLAY_DIR))
        try:
            stale = stale or float(p.name) > 0
        except ValueError:
            pass
        if stale and p.is_dir():
            shutil.rmtree(p)
        elif p.name == launch.COMMANDS_FILE:   # a new solve records its own commands
            p.unlink()
        elif p.name.startswith("log.") and p.name.endswith(".gz"):   # an earlier solve's
            p.unlink()


def _remaining_error(changes: list) -> float:
    """The iteration error left after the last segment, from the last two segment changes
    of a geometrically contracting iteration: d rho / (1 - rho); inf if not contracting."""
    if len(changes) < 2 or changes[-2] <= 0:
        return math.inf
    rho = changes[-1] / changes[-2]
    return changes[-1] * rho / (1.0 - rho) if rho < CONTRACTION_LIMIT else math.inf


#: Dictionary edits between segments, as foamDictionary commands (recorded in commands.sh
#: like every other command, so the case replays itself): (file, entry, value or None to
#: remove the entry).
def _edits(plan: foam_case.SolvePlan, end: int, continuation: bool) -> list:
    edits = []
    if continuation:
        edits.append(("system/controlDict", "startFrom", "latestTime"))
    edits += [("system/controlDict", "endTime", str(end)),
              ("system/controlDict", "writeInterval", str(end))]
    if continuation:
        edits.append(("system/fvSolution", "SIMPLE/residualControl", None))
    edits += [("system/fvSolution", "relaxationFactors/equations/k", repr(plan.relax_k)),
              ("system/fvSolution", "relaxationFactors/equations/epsilon",
               repr(plan.relax_epsilon))]
    return edits


REPLAY_DIR = "replay"
#: commands.sh's first lines: a replay (`sh commands.sh`) runs in a fresh copy of the case
#: as sandflow wrote it, so the run's own fields and logs are never touched
REPLAY_PREAMBLE = f"""# Replaying runs in a fresh copy of the case as sandflow wrote it, {REPLAY_DIR}/ (the
# dictionaries before any edit: *.orig; the extrapolated fields sandflow wrote between
# segments: extrapolation_N/), so this directory's own fields and logs stay as they are.
rm -rf {REPLAY_DIR} && mkdir {REPLAY_DIR}
cp -r 0 constant system {REPLAY_DIR}/
touch {REPLAY_DIR}/case.foam
for d in extrapolation_*; do if [ -d "$d" ]; then cp -r "$d" {REPLAY_DIR}/; fi; done
rm -rf {REPLAY_DIR}/constant/polyMesh
cd {REPLAY_DIR}
for f in system/controlDict system/fvSolution; do cp "$f.orig" "$f"; done
"""


def _extrapolation_factor(changes: list) -> float | None:
    """rho/(1-rho) when the last three segment changes contract at a steady rate rho,
    else None."""
    if len(changes) < 3 or min(changes[-3:]) <= 0:
        return None
    r1, r2 = changes[-2] / changes[-3], changes[-1] / changes[-2]
    lo, hi = EXTRAPOLATION_RATIOS
    if lo <= r1 <= hi and lo <= r2 <= hi and abs(r1 - r2) <= EXTRAPOLATION_SPREAD:
        return r2 / (1.0 - r2)
    return None


def _write_extrapolation(case: Path, scene: Scene, now, before, factor: float):
    """Replace the latest time's U, k, epsilon, nut with the geometric extrapolation
    now + factor (now - before) (k, epsilon kept >= 1/10 of their current values); returns
    the extrapolated U."""
    latest = _latest_time_dir(case)
    jump = lambda a, b: a + factor * (a - b)  # noqa: E731
    U = jump(now.U_m_per_s, before.U_m_per_s)
    k = np.maximum(jump(now.k_m2_per_s2, before.k_m2_per_s2), 0.1 * now.k_m2_per_s2)
    eps = np.maximum(jump(now.epsilon_m2_per_s3, before.epsilon_m2_per_s3),
                     0.1 * now.epsilon_m2_per_s3)
    for name, values in (("U", U), ("k", k), ("epsilon", eps),
                         ("nut", scene.fluid.c_mu * k * k / eps)):
        path = latest / name
        path.write_text(foam_case.replace_internal_field(path.read_text(), values))
    return U


def _keep_extrapolation(case: Path, n: int) -> None:
    """Copy the extrapolated fields into extrapolation_<n>/ and record in commands.sh
    the copy that puts them back, so a replay repeats the jump."""
    latest = _latest_time_dir(case)
    kept = case / f"extrapolation_{n}"
    kept.mkdir(exist_ok=True)
    names = ("U", "k", "epsilon", "nut")
    for name in names:
        shutil.copyfile(latest / name, kept / name)
    launch.record_line(case, f"cp {' '.join(f'{kept.name}/{f}' for f in names)} {latest.name}/")


def _stalled(changes: list) -> bool:
    """The last continuation segment changed U as much as the one before: the iteration
    cycles instead of converging. (Asked only of a segment that was not accepted, so also
    when U moved by less than U_CHANGE_TOLERANCE: in iteration 16 of `run quick --fluid
    openfoam --dem lammps` k cycled with period 2 in the bounded bed-top cells, U moved a
    constant 8.8e-7 of U_max per odd segment and the momentum balance stayed at 2.9e-4,
    for 100 000 iterations at alpha_k 0.25 until the budget ran out. Changes at round-off,
    below STALL_FLOOR, are a fixed point, not a cycle.)"""
    return (len(changes) >= 2 and changes[-1] > STALL_FLOOR
            and changes[-1] >= CONTRACTION_LIMIT * changes[-2])


@dataclass
class Continuation:
    """The continuation controller of one OpenFOAM solve: pure (no files, no OpenFOAM),
    fed one number per continuation segment, the largest change of U over it (of U_max).

    SIMPLE's residualControl often never fires on this column (k/epsilon residuals bounce
    where k is bounded), so the solve goes on in segments without it. After each segment
    the controller says whether U is still (the change below U_CHANGE_TOLERANCE, or the
    error left by the geometric contraction below ITERATION_ERROR_TOLERANCE), whether the
    iteration cycles instead (a stall: the caller halves its relaxation ceiling), and when
    the changes contract at a steady rate, by how much to jump ahead (at most
    MAX_EXTRAPOLATIONS times, serial cases only). After a jump the modes it excited make
    the changes non-monotone for a segment or two, so acceptance and stall detection start
    afresh."""
    extrapolate: bool = True
    changes: list = field(default_factory=list)   # since the start or the last jump
    jumps: int = 0

    def segment(self, d_U: float) -> tuple[bool, float]:
        """Record one segment's change; (U is still, the remaining error estimate)."""
        remaining = _remaining_error(self.changes + [d_U])
        self.changes.append(float(d_U))
        return d_U < U_CHANGE_TOLERANCE or remaining < ITERATION_ERROR_TOLERANCE, remaining

    def stalled(self) -> bool:
        """The last segment changed U as much as the one before (not judged in the two
        segments right after a jump)."""
        return _stalled(self.changes if self.jumps == 0 or len(self.changes) >= 3 else [])

    def jump(self) -> float | None:
        """The extrapolation factor rho/(1-rho) to apply now, or None; a jump starts the
        record afresh."""
        if not self.extrapolate or self.jumps >= MAX_EXTRAPOLATIONS:
            return None
        factor = _extrapolation_factor(self.changes)
        if factor is not None:
            self.jumps += 1
            self.changes.clear()
        return factor

    def last_change(self) -> float | None:
        return self.changes[-1] if self.changes else None


class OpenFOAMWind(WindSolver):
    """``OpenFOAMWind(scene, ranks=1, launcher=('mpirun',), np_flag='-np')``
    (launcher and np_flag: the machine profile's [openfoam], harness/machine.py)."""
    name = "openfoam"
    concurrent_refusal = ("a transient OpenFOAM case per exchange (a case written, run "
                          "and read back every few milliseconds of simulated time) costs "
                          "seconds per exchange against milliseconds for the native column; "
                          "use --fluid native with coupling.mode = 'concurrent'")

    @classmethod
    def parallel_options(cls, ranks: int, launcher) -> dict:
        return dict(ranks=ranks, launcher=launcher.command, np_flag=launcher.np_flag)

    def __init__(self, scene: Scene, ranks: int = 1,
                 launcher: tuple[str, ...] = launch.DEFAULT_MPI_LAUNCHER,
                 timeout_s: float | None = 600.0, np_flag: str = "-np",
                 extrapolate: bool = True):
        if int(ranks) < 1:
            raise ValueError("ranks must be >= 1")
        try:
            import PyFoam  # noqa: F401  (reads the fields back)
        except ImportError:
            raise SceneError("--fluid openfoam: PyFoam is not installed; install: "
                             'pip install "sandflow[openfoam]"', "--fluid", "openfoam") from None
        if not launch.openfoam_available():
            raise SceneError("--fluid openfoam: simpleFoam is not on PATH; install: "
                             "apt-get install -y openfoam (Debian's OpenFOAM v1912)",
                             "--fluid", "openfoam")
        self.scene = scene
        self.column = build_column(scene)
        self.nprocs = int(ranks)
        self.launcher = tuple(launcher)
        self.np_flag = np_flag
        self.timeout_s = timeout_s
        self._progress = None   # set by each solve()
        self.extrapolate = bool(extrapolate)
        self.env = launch.openfoam_environment()

    # -- running ---------------------------------------------------------------------
    def _run(self, case: Path, args, log_name=None, parallel=False, append=False):
        return launch.run(args, cwd=case, env=self.env, solver=self.name, log_name=log_name,
                          nprocs=self.nprocs if parallel else 1, launcher=self.launcher,
                          parallel_flag="-parallel" if parallel else None,
                          timeout_s=self.timeout_s, np_flag=self.np_flag,
                          preamble=REPLAY_PREAMBLE, append=append, note=(
                              "The dictionary edits between segments are the foamDictionary "
                              "lines; a copy of\nextrapolated fields is the cp line after "
                              "its segment."))

    def run_case(self, case: Path, segment: int = 1) -> Path:
        """blockMesh, topoSet, [decomposePar] (first segment only), then simpleFoam
        [-parallel + reconstructPar] and the wall-shear/cell-centre post-processing.
        Returns the simpleFoam log of this segment."""
        tag = "" if segment == 1 else f".{segment}"
        if segment == 1:
            self._run(case, ["blockMesh"])
            self._run(case, ["topoSet"])
            if self.nprocs > 1:
                self._run(case, ["decomposePar", "-force", "-time", "0"])
        if self.nprocs > 1:
            log = self._run(case, ["simpleFoam"], log_name="simpleFoam" + tag, parallel=True)
            self._run(case, ["reconstructPar", "-latestTime"], log_name="reconstructPar" + tag)
        else:
            log = self._run(case, ["simpleFoam"], log_name="simpleFoam" + tag)
        self._run(case, ["simpleFoam", "-postProcess", "-latestTime",
                         "-funcs", "(wallShearStress writeCellCentres)"],
                  log_name="postProcess" + tag)
        return log

    def _continue_without_residual_control(self, case: Path, latest_iteration: int,
                                           plan: foam_case.SolvePlan) -> bool:
        """Edit the case to run plan.segment_iterations more SIMPLE iterations from the
        latest time with no residualControl. False if the budget is spent."""
        end = min(latest_iteration + plan.segment_iterations, plan.max_iterations)
        if end <= latest_iteration:
            return False
        self._edit_case(case, plan, end, continuation=True)
        return True

    def _edit_case(self, case: Path, plan: foam_case.SolvePlan, end: int,
                   continuation: bool = False) -> None:
        """Set the case's end iteration and k/epsilon relaxation; a continuation also
        starts from the latest time and drops residualControl. Done by foamDictionary,
        so commands.sh records (and a replay repeats) every edit."""
        for path, entry, value in _edits(plan, end, continuation):
            args = (["foamDictionary", path, "-entry", entry, "-remove"] if value is None
                    else ["foamDictionary", path, "-entry", entry, "-set", value])
            self._run(case, args, log_name="foamDictionary", append=True)

    # -- the interface ---------------------------------------------------------------
    def solve(self, sources: GrainSources | None, *, initial: WindProfile | None = None,
              workdir: Path | None = None, progress=None) -> WindProfile:
        case = Path(workdir) if workdir is not None else Path(
            tempfile.mkdtemp(prefix="sandflow-openfoam-"))
        self._progress = progress
        if sources is not None and (initial is None or initial.solver == loglaw.SOLVER_NAME):
            # SIMPLE drains a k that is far from the bed's (the log law's uniform
            # u*^2/sqrt(Cmu) down into the bed) only at the small k relaxation the bed's
            # explicit sink allows: from quick's log law > 138 000 iterations at alpha_k
            # 0.014 without converging; from this column's clear-air solution, 18 000 at
            # 0.23. So start from that (about 5 000 iterations at alpha_k 0.9). Only the
            # start changes: the buoyancy is still linearised about the caller's profile.
            start = self._solve_case(case / "clear_air", None, initial, None)
        else:
            start = initial
        previous = initial
        stratified = sources is not None and np.any(
            profile_tools.buoyancy_gradient(sources.concentration, self.column,
                                            self.scene.fluid.buoyancy_gradient) != 0)
        if previous is None and stratified:
            # the buoyancy terms are linearised about a previous profile (foam_case):
            # without one, take it from a predictor solve without buoyancy
            previous = self._solve_case(case / "predictor", sources, start, None)
        return self._solve_case(case, sources, start, previous)

    def _solve_case(self, case: Path, sources, initial, previous) -> WindProfile:
        """Write and solve one case. A run that blows up (a signal such as SIGFPE, or k
        running away) while an explicit sink is present is started again from its
        initial fields with the k/epsilon relaxation halved; the logs of the failed
        attempt are kept in attempt_N/."""
        case.mkdir(parents=True, exist_ok=True)
        _clean_stale(case)
        files = foam_case.case_files(self.scene, self.column, sources, initial=initial,
                                     previous=previous, nprocs=self.nprocs)
        rows = foam_case.row_sources(self.scene, self.column, sources, previous)
        plan = foam_case.solve_plan(self.scene, self.column, rows,
                                    foam_case.initial_fields(self.scene, self.column, initial))
        sinks = rows.k_Sp.min(initial=0.0) < 0 or rows.epsilon_Sp.min(initial=0.0) < 0
        U0 = foam_case.initial_fields(self.scene, self.column, initial)["U"]
        for attempt in range(1, MAX_ATTEMPTS + 1):
            foam_case.write_case(files, case)
            _write_grain_fields(case / "0", self.scene, sources, U0)
            if attempt > 1:
                self._edit_case(case, plan, min(plan.first_iterations, plan.max_iterations))
            try:
                # after a blow-up the relaxation that blew up is never reached again
                ceiling = ((foam_case.RELAX_TURBULENCE,) * 2 if attempt == 1
                           else (plan.relax_k, plan.relax_epsilon))
                return self._iterate_case(case, sources, previous, rows, plan, ceiling)
            except SolverError as exc:
                blew_up = isinstance(exc, Runaway) or (isinstance(exc, CommandFailed)
                                                       and exc.returncode < 0)
                floor = foam_case.RELAX_TURBULENCE_MIN
                if not (sinks and blew_up and min(plan.relax_k, plan.relax_epsilon) > floor
                        and attempt < MAX_ATTEMPTS):
                    raise
                kept = case / f"attempt_{attempt}"
                kept.mkdir(exist_ok=True)
                for log in [*case.glob("log.*"), case / launch.COMMANDS_FILE]:
                    if log.exists():
                        log.replace(kept / log.name)
                _clean_stale(case, keep_attempts=True)
                plan = foam_case.relaxed_plan(self.scene, max(floor, plan.relax_k / 2),
                                              max(floor, plan.relax_epsilon / 2),
                                              plan.sink_ratio, plan)
        raise AssertionError("unreachable")

    def _iterate_case(self, case: Path, sources, previous, rows, plan, ceiling
                      ) -> WindProfile:
        self._say(case, f"simpleFoam, up to {plan.first_iterations} SIMPLE iterations "
                  f"first (its log: {case / 'log.simpleFoam'})")
        logs = [self.run_case(case)]
        control = Continuation(extrapolate=self.extrapolate and self.nprocs == 1)
        previous_U, before = None, None
        while True:
            profile, problem = self.read_results(case, sources, previous, logs, previous_U,
                                                 control)
            if problem is None:
                profile.extra.update(relax_k=plan.relax_k, relax_epsilon=plan.relax_epsilon,
                                     k_sink_ratio=plan.sink_ratio,
                                     extrapolations=control.jumps)
                self._say(case, f"steady after {profile.iterations} SIMPLE iterations")
                _write_grain_fields(_latest_time_dir(case), self.scene, sources,
                                    profile.U_m_per_s)
                _trim_logs(case, logs[-1])
                return profile
            # residualControl never fired (k/epsilon residuals bounce where k is bounded)
            # or fired too early: continue from the latest time without it
            plan, ceiling = self._replan(plan, ceiling, rows, profile, control.stalled())
            last = control.last_change()
            change = (f"U change {last:.2g} of U_max over the last segment, "
                      if last is not None else "")
            self._say(case, f"{profile.iterations} SIMPLE iterations, {change}next "
                      f"{plan.segment_iterations} at alpha_k {plan.relax_k:.3g} (budget "
                      f"{plan.max_iterations})")
            if not self._continue_without_residual_control(case, profile.iterations, plan):
                raise SolverError(problem, solver=self.name, where=logs[-1].name,
                                  directory=case, log_tail=launch.log_tail(logs[-1]))
            previous_U = profile.U_m_per_s
            factor = control.jump()
            if factor is not None:
                previous_U = _write_extrapolation(case, self.scene, profile, before, factor)
                _keep_extrapolation(case, control.jumps)
                self._say(case, f"extrapolated the geometric decay (rho/(1-rho) = "
                          f"{factor:.3g})")
            before = profile
            logs.append(self.run_case(case, len(logs) + 1))

    def _say(self, case: Path, text: str) -> None:
        """A progress line about this case, if the caller asked for progress."""
        if self._progress is not None:
            self._progress.say(f"    openfoam {case.name}: {text}")

    def _replan(self, plan, ceiling, rows, profile, stalled: bool):
        """The relaxation of the next continuation segment: the stability limit of the
        current fields (it rises as k dies away in the bed), never above a ceiling that
        halves each time a segment stalls (a cycle the limit did not foresee)."""
        if stalled:
            ceiling = tuple(max(foam_case.RELAX_TURBULENCE_MIN, a / 2)
                            for a in (plan.relax_k, plan.relax_epsilon))
        now = foam_case.solve_plan(self.scene, self.column, rows, dict(
            k=profile.k_m2_per_s2, epsilon=profile.epsilon_m2_per_s3,
            nut=profile.nu_t_m2_per_s))
        return foam_case.relaxed_plan(self.scene, min(now.relax_k, ceiling[0]),
                                      min(now.relax_epsilon, ceiling[1]), now.sink_ratio,
                                      plan), ceiling

    def read_results(self, case: Path, sources, previous, logs, previous_U=None,
                     control: Continuation | None = None):
        """(profile, problem): problem is None when the run is accepted, else why not
        (worth continuing). Raises SolverError for what no continuation can fix.
        control: the solve's Continuation, told this segment's change of U (a
        continuation segment: previous_U given)."""
        scene, col = self.scene, self.column
        log = logs[-1]
        info = parse_log("\n".join(p.read_text(errors="replace") for p in logs))
        tail = launch.log_tail(log)

        def fail(msg):
            return SolverError(msg, solver=self.name, where=str(log.name), directory=case,
                               log_tail=tail)

        latest = _latest_time_dir(case)
        try:
            U = _read_field(latest / "U")
            k = _read_field(latest / "k")
            eps = _read_field(latest / "epsilon")
            nut = _read_field(latest / "nut")
            yc = _read_field(latest / "C")
            wss = _read_patch_value(latest / "wallShearStress", "floor")
            nut_wall = float(_read_patch_value(latest / "nut", "floor")[0])
        except (OSError, KeyError, ValueError) as exc:
            raise fail(f"could not read the fields back from {latest.name}: {exc}") from None
        n = col.n
        if U.shape != (n, 3) or any(a.shape != (n,) for a in (k, eps, nut)):
            raise fail(f"fields have the wrong size (expected {n} cells)")
        if yc.shape != (n, 3) or not np.allclose(yc[:, 1], col.centers_m, rtol=0,
                                                 atol=1e-9 * (col.top_m - col.bottom_m)):
            raise fail("the mesh's cell centres are not the column's (blockMesh grading?)")
        Ux = U[:, 0]
        if not all(np.all(np.isfinite(a)) for a in (Ux, k, eps, nut, wss)):
            raise fail("non-finite fields (the run diverged)")
        k_wall = scene.wind.u_star ** 2 / math.sqrt(scene.fluid.c_mu)
        if k.max() > K_RUNAWAY_FACTOR * k_wall:
            i = int(np.argmax(k))
            raise Runaway(f"k ran away: {k[i]:.3g} m^2/s^2 in cell {i} (y = "
                          f"{col.centers_m[i]:.4g} m), over {K_RUNAWAY_FACTOR:g} times "
                          f"u*^2/sqrt(Cmu) = {k_wall:.3g}; a source term grows k there "
                          "(see constant/fvOptions)", solver=self.name, where=str(log.name),
                          directory=case, log_tail=tail)
        wall = float(-wss[0])
        rows = foam_case.row_sources(scene, col, sources, previous)
        budget = profile_tools.momentum_budget(col, rows.body_x, rows.beta_per_s,
                                               rows.u_p_m_per_s, Ux, wall)
        res_k = info["residuals"].get("k", np.array([]))
        res_e = info["residuals"].get("epsilon", np.array([]))
        tol = foam_case.RESIDUAL_TOLERANCE
        if len(res_k) == 0 or len(res_e) == 0:
            raise fail("no k/epsilon residuals in the log")
        finite = np.all(np.isfinite(res_k)) and np.all(np.isfinite(res_e))
        mom_ok = budget["residual"] < MOMENTUM_TOLERANCE
        state = (f"after {info['iterations']} iterations: k, epsilon residuals "
                 f"{res_k[-1] if len(res_k) else 'n/a'}, {res_e[-1] if len(res_e) else 'n/a'}; "
                 f"momentum residual {budget['residual']:.3g} (drive {budget['drive']:.6g}, "
                 f"wall {budget['wall']:.6g}, drag {budget['drag']:.6g} m^2/s^2)")
        if previous_U is None:
            ok = (info["simple_converged"] and finite and res_k[-1] < tol and res_e[-1] < tol
                  and mom_ok)
            problem = None if ok else ("not converged (SIMPLE's own verdict: "
                                       f"{'converged' if info['simple_converged'] else 'no'}) "
                                       + state)
        else:   # continuation: residuals bounce; ask for a fall and a still U
            d_U = float(np.max(np.abs(Ux - previous_U)) / np.max(np.abs(Ux)))
            # "fell": by RESIDUAL_FALL from the peak, or, for a solve started from a
            # converged neighbour (the coupling's previous wind) whose residuals never had
            # far to fall, below RESIDUAL_FLOOR (OpenFOAM's residuals are normalised). The
            # blow-up trap of docs/backends.md is caught by the finite-field, momentum-balance
            # and still-U checks, which stay.
            fell = finite and all(r[-1] < RESIDUAL_FALL * r.max() or r[-1] < RESIDUAL_FLOOR
                                  for r in (res_k, res_e))
            control = Continuation() if control is None else control
            still, remaining = control.segment(d_U)
            ok = fell and mom_ok and still
            problem = None if ok else (f"not converged (max dU/U over the last segment "
                                       f"{d_U:.3g}, remaining error estimate "
                                       f"{remaining:.3g}) " + state)
        nu = scene.air.kinematic_viscosity
        rey, visc, total = profile_tools.stresses(col, Ux, nut, nu, nut_wall)
        u_star, window = profile_tools.recover_u_star(
            col.centers_m, rey, rows.beta_per_s * np.abs(rows.u_p_m_per_s - Ux), col.heights_m,
            scene.domain.height)
        return WindProfile(
            column=col, U_m_per_s=Ux, k_m2_per_s2=k, epsilon_m2_per_s3=eps, nu_t_m2_per_s=nut,
            reynolds_stress_m2_per_s2=rey, viscous_stress_m2_per_s2=visc,
            total_stress_m2_per_s2=total, wall_shear_m2_per_s2=wall,
            u_star_recovered_m_per_s=u_star, momentum_residual=budget["residual"],
            iterations=info["iterations"], converged=problem is None, solver=self.name,
            extra=dict(case_dir=str(case), nprocs=self.nprocs,
                       drive_integral_m2_per_s2=budget["drive"],
                       drag_integral_m2_per_s2=budget["drag"],
                       final_residual_k=float(res_k[-1]), final_residual_epsilon=float(res_e[-1]),
                       zones=int(rows.active.sum()), u_star_fit_window_m=window,
                       nut_wall_m2_per_s=nut_wall, segments=len(logs))), problem

    def versions(self) -> dict:
        return {"openfoam": launch.openfoam_version(),
                "simpleFoam": launch.find_executable("simpleFoam")}
