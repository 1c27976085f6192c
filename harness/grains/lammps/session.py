"""Running the LAMMPS input: in process (library mode) or as a child process (standalone).

Both sessions start from a GrainState (a data file), or from a restart file of that
state given to them (``restart=``, contact histories kept), or from the restart they
wrote last,
advance by ``run(steps, sample_every)`` and return the samples taken every
``sample_every`` steps (after the full step, as a dump does) plus the final state.

- LibrarySession: one ``lammps.lammps`` instance kept for the whole life of the solver;
  drag by ``fix external pf/callback`` and a NumPy callback (np = 1 only: no mpi4py).
- StandaloneSession: ``lmp -in input.NNNN.lammps`` (numbered per interval) (under the mpich wheel's ``mpirun -np N``
  when np > 1) per call, state carried over in ``state.restart`` (contact histories too),
  drag from atom-style variables and ``fix addforce``: no Python in the time loop.

Every LAMMPS failure (lost atoms, bad input, a missing style) becomes SolverError
(exit 3) with the tail of the session's log.
"""
from __future__ import annotations

import shutil

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import SceneError, SolverError
from ... import launch
from ...physics.drag import drag_linear_coefficient
from ...scene.model import Scene
from ...wind.grid import Column
from ..base import GrainState
from .. import lammps_env
from . import state_io, writer

SOLVER = "LAMMPS"
LOG_TAIL_LINES = 30
REQUIRED_STYLES = (("atom", "sphere"), ("pair", "gran/hooke/history"), ("fix", "wall/gran"),
                   ("fix", "wall/reflect"), ("fix", "gravity"), ("fix", "nve/sphere"),
                   ("fix", "enforce2d"), ("fix", "external"), ("fix", "addforce"),
                   ("compute", "global/atom"))


@dataclass
class Sample:
    state: GrainState
    drag_c_kg_per_s: np.ndarray   # linear drag coefficient c at the sample (full-step v)


def log_tail(path: Path, lines: int = LOG_TAIL_LINES) -> str:
    return launch.log_tail(path, lines)


def check_styles(lmp) -> None:
    """Refuse to start when the LAMMPS build lacks a style the input needs."""
    missing = [f"{cat} {name}" for cat, name in REQUIRED_STYLES if not lmp.has_style(cat, name)]
    if missing:
        raise SolverError(f"this LAMMPS build lacks {', '.join(missing)} (needs the GRANULAR "
                          f"package); install: {lammps_env.INSTALL_HINT}", solver=SOLVER,
                          where="start-up style check")


_HISTORY_FIX = re.compile(rb"NEIGH_HISTORY_HH(\d+)")
HISTORY_PROBE = "pair_style gran/hooke/history 1.0 1.0 1.0 1.0 0.5 1"


def history_fix_instance(restart: bytes) -> int | None:
    """The instance number k of the pair's contact-history fix (ID NEIGH_HISTORY_HHk)
    recorded in a restart file, or None.

    LAMMPS numbers pair-style instances per process (a static counter), and a restart's
    pair contact histories are restored only into a fix of the same ID: a restart written
    by the process's k-th granular pair restores its histories only in a reader whose
    pair is also the k-th of its process."""
    m = _HISTORY_FIX.search(bytes(restart))
    return int(m.group(1)) if m else None


#: characters LAMMPS's input parser treats specially (comments, variables, quotes, the
#: continuation mark); a path holding any of them would reach a command altered
LAMMPS_SPECIAL = set('#$"\'&{}\\')


def _check_dir(workdir: Path) -> Path:
    """The work directory, refused (exit 2) when its path holds white space or a character
    the LAMMPS parser would take for a comment, a variable or a quote: every path LAMMPS
    sees is this folder, passed once as the variable statedir."""
    workdir = Path(workdir).resolve()
    bad = sorted({c for c in str(workdir) if c.isspace() or c in LAMMPS_SPECIAL})
    if bad:
        raise SceneError(f"the LAMMPS work directory {workdir} holds {' '.join(map(repr, bad))}"
                         ", which the LAMMPS input parser treats specially (comment, variable,"
                         " quote or white space): choose an --out without them", "--out",
                         str(workdir))
    workdir.mkdir(parents=True, exist_ok=True)
    return workdir


class _Base:
    def __init__(self, scene: Scene, column: Column, workdir: Path, state: GrainState,
                 wind_U_m_per_s=None, restart: bytes | None = None):
        self.scene, self.column = scene, column
        self.workdir = _check_dir(workdir)
        self.dt = writer.contact_parameters(scene).time_step_s
        self.wind_U = None if wind_U_m_per_s is None else np.asarray(wind_U_m_per_s, float)
        self._state = state
        (self.workdir / "state.data").write_text(state_io.data_text(state, scene))
        # a restart of this very state (contact histories included) replaces the data file
        self.restart_given = restart is not None
        self.history_instance = None
        # None: not started from a restart; else whether the pair contact histories of the
        # restart were restored (set after the first run)
        self.pair_history_restored: bool | None = None
        if restart is not None:
            (self.workdir / "state.restart").write_bytes(bytes(restart))
            self.history_instance = history_fix_instance(restart)

    @property
    def state(self) -> GrainState:
        return self._state

    def drag_c(self, st: GrainState) -> np.ndarray:
        if self.wind_U is None:
            return np.zeros(st.n)
        a = self.scene.air
        U = np.interp(st.y_m - self.scene.bed.depth, self.column.centers_m, self.wind_U)
        rel = np.hypot(U - st.vx_m_per_s, st.vy_m_per_s)
        return drag_linear_coefficient(rel, st.diameter_m, a.density, a.kinematic_viscosity)


#: the first lines of a library session's input.lammps: why `lmp -in` alone cannot run it
LIBRARY_NOTE = ("# library mode: the wind's drag comes from sandflow's Python callback (fix "
                "external),\n# so `lmp -in` alone stops at the first run. To rerun a stage: "
                "python replay.py\n# in its directory stages/iter_NN/dem/ "
                "(harness/grains/lammps/replay.py).\n")


class LibrarySession(_Base):
    """In-process LAMMPS through the ``lammps`` module (one rank)."""

    def __init__(self, scene, column, workdir, state, wind_U_m_per_s=None, *,
                 pour_damping_per_s: float = 0.0, drag: bool = True,
                 restart: bytes | None = None):
        super().__init__(scene, column, workdir, state, wind_U_m_per_s, restart)
        mod = lammps_env.import_lammps()
        self.log = self.workdir / "log.lammps"
        self.lmp = mod.lammps(cmdargs=["-log", str(self.log), "-screen", "none", "-nocite",
                                       "-var", "statedir", str(self.workdir)])
        check_styles(self.lmp)
        if self.history_instance:
            self._align_pair_instance(self.history_instance)
        self.drag = drag
        self.pour_damping = pour_damping_per_s > 0.0
        spec = writer.RunSpec(standalone=False, drag=drag, start_step=state.step,
                              from_restart=self.restart_given,
                              pour_damping_per_s=pour_damping_per_s)
        text = writer.input_text(scene, column, self.wind_U, spec)
        (self.workdir / "input.lammps").write_text(LIBRARY_NOTE + text)
        for cmd in writer.commands(text):
            self.command(cmd)
        self.command(f"reset_timestep {int(state.step)}")
        if drag:
            self.lmp.set_fix_external_callback("wind", self._wind_callback, self.lmp)
        self._time_s = float(state.time_s)
        self._started = False
        # (step, file) of a restart of the current state, if one exists: the restart this
        # session started from, or the last it wrote; None once the state moved on
        self.restart_file = ((int(state.step), self.workdir / "state.restart")
                             if self.restart_given else None)

    def _align_pair_instance(self, k: int) -> None:
        """Make read_restart's pair the process's k-th (see history_fix_instance): probe
        the next instance number by creating throw-away pairs until it is k. Impossible
        when this process already made more than k pairs: checked after the first run."""
        for c in ("units si", "dimension 2", "atom_style sphere"):
            self.command(c)
        while True:
            self.command(HISTORY_PROBE)
            ids = [i for i in self.lmp.available_ids("fix") if
                   i.startswith("NEIGH_HISTORY_HH_DUMMY")]
            self.command("pair_style none")
            if not ids or int(ids[-1][len("NEIGH_HISTORY_HH_DUMMY"):]) + 1 >= k:
                return

    def _check_history(self) -> None:
        if self.restart_given and self.pair_history_restored is None:
            k = self.history_instance
            self.pair_history_restored = k is None or \
                f"NEIGH_HISTORY_HH{k}" in self.lmp.available_ids("fix")

    # -- LAMMPS calls, errors turned into SolverError
    def command(self, cmd: str) -> None:
        try:
            self.lmp.command(cmd)
        except Exception as exc:  # noqa: BLE001 - the lammps module raises plain Exception
            raise SolverError(str(exc).strip().splitlines()[0] if str(exc).strip() else
                              "LAMMPS error", solver=SOLVER, where=cmd, directory=self.workdir,
                              log_tail=log_tail(self.log)) from None

    def _wind_callback(self, caller, step, nlocal, tag, x, f):
        """fix external pf/callback: the drag F = c (U(y) - u, -v) with the half-step
        velocities LAMMPS holds at post_force."""
        v = caller.numpy.extract_atom("v")[:nlocal]
        r = caller.numpy.extract_atom("radius")[:nlocal]
        if self.wind_U is None:
            f[:, :] = 0.0
            return
        a = self.scene.air
        U = np.interp(x[:, 1] - self.scene.bed.depth, self.column.centers_m, self.wind_U)
        ux, uy = U - v[:, 0], -v[:, 1]
        c = drag_linear_coefficient(np.sqrt(ux * ux + uy * uy), 2.0 * r, a.density,
                                    a.kinematic_viscosity)
        f[:, 0] = c * ux
        f[:, 1] = c * uy
        f[:, 2] = 0.0

    def set_wind(self, wind_U_m_per_s) -> None:
        if wind_U_m_per_s is not None and not self.drag:
            raise ValueError("this session was started without drag")
        self.wind_U = None if wind_U_m_per_s is None else np.asarray(wind_U_m_per_s, float)

    def stop_pour_damping(self) -> None:
        if self.pour_damping:
            self.command("unfix pourdamp")
            self.pour_damping = False
            self._started = False   # the fix set changed: the next run sets up again

    def quench(self) -> None:
        """All velocities and spins to zero (bed preparation only, as the native bed.py)."""
        self.restart_file = None
        self.command("velocity all set 0.0 0.0 0.0")
        self.command("set group all omega 0.0 0.0 0.0")
        self._started = False       # forces depend on the velocities: set up again
        st = self._extract()
        self._state = st

    def _extract(self) -> GrainState:
        L = self.lmp.numpy
        n = int(self.lmp.extract_global("nlocal"))
        tag = L.extract_atom("id")[:n]
        order = np.argsort(tag, kind="stable")
        x = L.extract_atom("x")[:n][order]
        v = L.extract_atom("v")[:n][order]
        om = L.extract_atom("omega")[:n][order]
        r = L.extract_atom("radius")[:n][order]
        step = int(self.lmp.get_thermo("step"))
        return GrainState(x_m=state_io.wrap_x(x[:, 0], self.scene.bed.width),
                          y_m=x[:, 1].copy(), vx_m_per_s=v[:, 0].copy(),
                          vy_m_per_s=v[:, 1].copy(), omega_rad_per_s=om[:, 2].copy(),
                          diameter_m=2.0 * r, time_s=self._time_s, step=step)

    def run(self, steps: int, sample_every: int = 0) -> list[Sample]:
        """Advance ``steps`` steps; sample every ``sample_every`` (0: no samples). The
        first run sets up (forces from the current state, as LAMMPS always does); later
        runs continue without a new set-up, so chunks equal one long run."""
        samples: list[Sample] = []
        self.restart_file = None
        chunk = sample_every if sample_every > 0 else steps
        done = 0
        while done < steps:
            k = min(chunk, steps - done)
            self.command(f"run {k}" + (" pre no post no" if self._started else " post no"))
            self._started = True
            self._check_history()
            done += k
            self._time_s += k * self.dt
            if sample_every > 0 and k == chunk:
                st = self._extract()
                samples.append(Sample(st, self.drag_c(st)))
        self._state = self._extract()
        return samples

    def write_restart(self, path: Path) -> None:
        # only the checked statedir reaches the LAMMPS command; Python moves the file
        self.command("write_restart ${statedir}/written.restart")
        shutil.move(str(self.workdir / "written.restart"), str(Path(path)))
        self.restart_file = (int(self._state.step), Path(path))
        # write_restart re-initialises LAMMPS and migrates atoms: the next run must set
        # up again (forces, neighbour lists) instead of continuing with 'pre no'
        self._started = False

    def close(self) -> None:
        if getattr(self, "lmp", None) is not None:
            self.lmp.close()
            self.lmp = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass


class StandaloneSession(_Base):
    """LAMMPS as a child process, one process per ``run`` call, optionally under MPI."""

    def __init__(self, scene, column, workdir, state, wind_U_m_per_s=None, *, np_: int = 1,
                 pour_damping_per_s: float = 0.0, drag: bool = True,
                 timeout_s: float | None = None, restart: bytes | None = None,
                 launcher: tuple[str, ...] = ("mpirun",), np_flag: str = "-np"):
        super().__init__(scene, column, workdir, state, wind_U_m_per_s, restart)
        self.np, self.drag, self.timeout_s = int(np_), drag, timeout_s
        self.launcher, self.np_flag = tuple(launcher), np_flag
        self.pour_damping_per_s = pour_damping_per_s
        self.from_restart = self.restart_given
        # every interval keeps its own input, log and stdout (input.0001.lammps, ...), so
        # commands.sh replays the whole session; numbering goes on after earlier intervals
        self.interval = max([int(m.group(1)) for m in (re.fullmatch(r"input\.(\d+)\.lammps", p.name)
                                                     for p in self.workdir.glob("input.*.lammps"))
                             if m] + [0])
        self.log = self.workdir / "log.lammps"
        lmp = lammps_env.import_lammps().lammps(cmdargs=["-log", "none", "-screen", "none"])
        try:
            check_styles(lmp)
        finally:
            lmp.close()

    def set_wind(self, wind_U_m_per_s) -> None:
        self.wind_U = None if wind_U_m_per_s is None else np.asarray(wind_U_m_per_s, float)

    def stop_pour_damping(self) -> None:
        self.pour_damping_per_s = 0.0

    def quench(self) -> None:
        """All velocities and spins to zero at the start of the next run (bed
        preparation only, as the native bed.py)."""
        self._quench = True

    def _names(self) -> tuple[str, str, str]:
        """This interval's input, log and stdout file names."""
        n = f"{self.interval:04d}"
        return f"input.{n}.lammps", f"log.{n}.lammps", f"stdout.{n}.lammps"

    def _launch(self, out_name: str) -> None:
        """One lmp run of this interval through harness.launch (the one place that starts
        external codes): ``lmp -in input.NNNN.lammps -log log.NNNN.lammps``, under the
        machine profile's launcher on np > 1 ranks, its stdout in stdout.NNNN.lammps and
        the command in commands.sh."""
        inp, log, _ = self._names()
        args = [str(lammps_env.lmp_executable()), "-in", inp, "-log", log,
                "-screen", "none", "-nocite", "-var", "statedir", "."]
        launcher_dir = None
        if self.np > 1 and self.launcher[0] == "mpirun":
            # plain mpirun: the mpich wheel's (liblammps' MPI), never the system Open MPI
            try:
                launcher_dir = lammps_env.mpirun_executable().parent
            except ImportError as exc:
                raise SolverError(str(exc), solver=SOLVER, where="lmp",
                                  directory=self.workdir) from None
        launch.run(args, cwd=self.workdir, env=lammps_env.subprocess_environment(),
                   solver=SOLVER, nprocs=self.np, launcher=self.launcher, np_flag=self.np_flag,
                   launcher_dir=launcher_dir, timeout_s=self.timeout_s, log_file=out_name,
                   tail_log=self.log, note=(
                       "lmp ran once per DEM check interval, each run continuing from the "
                       "restart and\nstate files the previous one left here; each interval's "
                       "input, log and stdout\nare numbered (input.0001.lammps, ...), so the "
                       "lines below replay the session."))

    def run(self, steps: int, sample_every: int = 0) -> list[Sample]:
        st0 = self._state
        every = sample_every if sample_every > 0 else max(int(steps), 1)
        spec = writer.RunSpec(standalone=True, from_restart=self.from_restart,
                              drag=self.drag and self.wind_U is not None,
                              start_step=st0.step, steps=int(steps), sample_every=every,
                              pour_damping_per_s=self.pour_damping_per_s,
                              quench=getattr(self, "_quench", False))
        self._quench = False
        text = writer.input_text(self.scene, self.column, self.wind_U, spec)
        self.interval += 1
        inp, log_name, out_name = self._names()
        self.log = self.workdir / log_name
        (self.workdir / inp).write_text(text)
        for name in ("samples.dump", "final.dump"):
            (self.workdir / name).unlink(missing_ok=True)
        self._launch(out_name)
        if not (self.workdir / "final.dump").exists():
            raise SolverError("lmp exited without writing final.dump", solver=SOLVER,
                              where=f"lmp -in {inp}", directory=self.workdir,
                              log_tail=log_tail(self.log))
        if self.restart_given and self.pair_history_restored is None:
            log = log_tail(self.log, 100000)
            self.pair_history_restored = not re.search(
                r"Unused restart file peratom fix info:\s*\n\s*fix style: NEIGH_HISTORY", log)
        self.from_restart = True
        t0, s0 = st0.time_s, st0.step
        samples = []
        if sample_every > 0:
            for fr in state_io.read_dump(self.workdir / "samples.dump"):
                if fr.step == s0:
                    continue
                st = state_io.state_from_columns(fr.columns, step=fr.step,
                                                 time_s=t0 + (fr.step - s0) * self.dt)
                st.x_m = state_io.wrap_x(st.x_m, self.scene.bed.width)
                samples.append(Sample(st, self.drag_c(st)))
        fr = state_io.read_dump(self.workdir / "final.dump")[-1]
        st = state_io.state_from_columns(fr.columns, step=fr.step,
                                         time_s=t0 + (fr.step - s0) * self.dt)
        st.x_m = state_io.wrap_x(st.x_m, self.scene.bed.width)
        self._state = st
        return samples

    def write_restart(self, path: Path) -> None:
        src = self.workdir / "state.restart"
        if Path(path).resolve() != src:
            Path(path).write_bytes(src.read_bytes())

    def close(self) -> None:
        pass
