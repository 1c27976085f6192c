"""Machine profiles: how MPI jobs are launched here, kept out of the scene (physics) and
out of the code (no launcher is hard-coded beyond the local default).

A profile is a small TOML file given with ``sandflow run --machine FILE`` (or the
environment variable SANDFLOW_MACHINE); without one the local profile below is used::

    name = "my-cluster"          # recorded in the run directory
    np = 4                       # MPI ranks for OpenFOAM and LAMMPS (--np overrides)

    [openfoam]                   # decomposePar + parallel simpleFoam
    launcher = ["srun", "--mpi=pmix"]
    np_flag = "-n"

    [lammps]                     # the standalone lmp (the library mode is serial)
    launcher = ["srun", "--mpi=pmi2"]
    np_flag = "-n"

The tables are the registered backends' launcher keys (harness/backends.py, one per
backend that runs under MPI); a backend added there gets its table here without a change.
The two codes have separate launchers because they are built against different MPIs:
Debian's OpenFOAM against Open MPI, the PyPI LAMMPS wheel against MPICH. A launcher
named plain ``mpirun`` is resolved next to the code's executable first (OpenFOAM:
/usr/bin; LAMMPS: the virtualenv's MPICH ``mpirun``), so the two never cross.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from .backends import launcher_keys
from .errors import SceneError

ENV_VAR = "SANDFLOW_MACHINE"


@dataclass(frozen=True)
class Launcher:
    command: tuple[str, ...]          # the launcher and its fixed arguments
    np_flag: str = "-np"              # the flag that takes the rank count
    # harness.launch.run puts them in front of the command: command... np_flag N exe args


def _default_launchers() -> dict:
    return {key: Launcher(("mpirun",)) for key in launcher_keys()}


@dataclass(frozen=True)
class Machine:
    name: str = "local"
    np: int = 1                       # the profile's key: MPI ranks (--np overrides)
    launchers: dict = field(default_factory=_default_launchers)   # {table: Launcher}
    source: str = "built in"

    def launcher(self, key: str) -> Launcher:
        """The launcher of the backend whose registry entry names table ``key``."""
        return self.launchers[key]

    def record(self, ranks: int, applies_to: list[str]) -> dict:
        """What the run directory keeps about the parallel setup."""
        return {"machine": self.name, "profile": self.source, "np": int(ranks),
                "applies_to": applies_to,
                **{f"{key}_launcher": list(la.command) + [la.np_flag]
                   for key, la in self.launchers.items()}}


def _launcher(raw, key: str, default: Launcher) -> Launcher:
    if raw is None:
        return default
    if not isinstance(raw, dict):
        raise SceneError(f"machine profile: [{key}] must be a table", key, raw)
    unknown = set(raw) - {"launcher", "np_flag"}
    if unknown:
        raise SceneError(f"machine profile: unknown key(s) {sorted(unknown)} in [{key}] "
                         "(known: launcher, np_flag)", f"{key}.{sorted(unknown)[0]}", None)
    cmd = raw.get("launcher", list(default.command))
    if (not isinstance(cmd, list) or not cmd
            or not all(isinstance(c, str) and c for c in cmd)):
        raise SceneError(f"machine profile: {key}.launcher = {cmd!r}: must be a non-empty "
                         "list of strings, e.g. [\"mpirun\"] or [\"srun\", \"--mpi=pmix\"]",
                         f"{key}.launcher", cmd)
    flag = raw.get("np_flag", default.np_flag)
    if not isinstance(flag, str) or not flag.startswith("-"):
        raise SceneError(f"machine profile: {key}.np_flag = {flag!r}: must be an option "
                         "such as \"-np\" (mpirun) or \"-n\" (srun)", f"{key}.np_flag", flag)
    return Launcher(tuple(cmd), flag)


def load_machine(path: str | os.PathLike | None = None) -> Machine:
    """The profile in ``path`` (else $SANDFLOW_MACHINE, else the built-in local one)."""
    path = path if path is not None else os.environ.get(ENV_VAR) or None
    if path is None:
        return Machine()
    p = Path(path).expanduser()
    from .scene.loader import read_toml
    raw = read_toml(p, f"--machine {path}", "--machine")
    tables = launcher_keys()
    unknown = set(raw) - {"name", "np", *tables}
    if unknown:
        raise SceneError(f"machine profile {p}: unknown key(s) {sorted(unknown)} (known: "
                         f"name, np, {', '.join(f'[{t}]' for t in tables)})",
                         sorted(unknown)[0], None)
    base = Machine()
    ranks = raw.get("np", 1)
    if not isinstance(ranks, int) or isinstance(ranks, bool) or ranks < 1:
        raise SceneError(f"machine profile {p}: np = {ranks!r}: must be an integer >= 1",
                         "np", ranks)
    name = raw.get("name", p.stem)
    if not isinstance(name, str) or not name:
        raise SceneError(f"machine profile {p}: name = {name!r}: must be a non-empty string",
                         "name", name)
    return Machine(name=name, np=ranks,
                   launchers={t: _launcher(raw.get(t), t, base.launcher(t)) for t in tables},
                   source=str(p.resolve()))
