"""The backend registry: the only place that knows which backends exist.

Each backend declares itself here: its role (a wind solver, ``fluid``, or a grain solver,
``dem``), its name, where its class lives, how to install it, its options, the machine
profile's launcher table it runs under MPI with (None: serial only) and what it supports
(``restart``: it loads a saved state, for ``--from``, a seeded start and ``--resume`` of a
concurrent run; ``mpi``: ``--np`` applies to it; ``concurrent``: coupling.mode =
"concurrent", in at least one of its modes). Its versions come from the instance
(``versions()``). The command line, the runner, the machine profiles, the sweeps and the
coupled cross-check ask this module; the coupler never imports a backend.

Imports are lazy: an absent optional dependency becomes a clear error with the install
line, not an ImportError traceback. tests/test_backend_contract.py checks every entry
against its class (what it declares is what it does) and runs the shared contract.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass

from .errors import SceneError

ROLES = ("fluid", "dem")
SUPPORTS = ("restart", "mpi", "concurrent")


@dataclass(frozen=True)
class Backend:
    role: str                      # "fluid" (a wind.base.WindSolver) or "dem" (a grains.base.GrainSolver)
    name: str                      # --fluid NAME / --dem NAME
    module: str
    cls: str
    install: str                   # the install line, "built in" for the native ones
    launcher: str | None = None    # the machine profile's [TABLE] for its MPI launcher
    supports: tuple[str, ...] = ()
    options: str = ""              # what its constructor takes beyond (scene[, column])
    #: a wind under MPI: below this many cells per rank --np costs more than it saves
    #: (the run warns)
    min_cells_per_rank: int | None = None
    #: characters its input files or commands cannot take in a path (besides white
    #: space); a run directory holding one is refused before anything is written
    path_forbidden: str = ""
    #: who takes those characters for syntax, named in the refusal
    path_reader: str = ""

    def path_refusal(self, path) -> str | None:
        """Why this backend cannot run in the directory ``path`` (None: it can)."""
        if not self.path_forbidden:
            return None
        text = str(path)
        bad = sorted({c for c in text if c.isspace() or c in self.path_forbidden})
        if not bad:
            return None
        reader = self.path_reader or f"the {self.name} backend's input files and commands"
        return (f"--out {text}: holds {' '.join(map(repr, bad))}, which {reader} cannot "
                "take in a path (comments, variables, quotes, white space); choose an --out "
                "without them")

    def load(self):
        """The backend's class; SceneError (exit 2) with the install line if absent."""
        try:
            return getattr(importlib.import_module(self.module), self.cls)
        except (ImportError, AttributeError) as exc:
            raise SceneError(f"--{self.role} {self.name}: this backend is not available "
                             f"here ({exc}); install: {self.install}",
                             f"--{self.role}", self.name) from None


#: the parts of the native DEM the batch code reaches through the registry (never by
#: importing the backend: lint-imports forbids it): the force loop's thread setting and
#: numba's compile cache
NATIVE_DEM_PARTS = ("threads", "jitcache")


def native_dem(part: str):
    """``harness.grains.native.<part>`` for a part of NATIVE_DEM_PARTS, loaded lazily: the
    runner, the sweeps, the copies and the compile command set the DEM's threads and check
    its cache through here."""
    if part not in NATIVE_DEM_PARTS:
        raise ValueError(f"native_dem({part!r}): one of {NATIVE_DEM_PARTS}")
    return importlib.import_module(f"harness.grains.native.{part}")


BUILT_IN: tuple[Backend, ...] = (
    Backend("fluid", "native", "harness.wind.native", "NativeWind", "built in",
            supports=("concurrent",)),
    Backend("fluid", "openfoam", "harness.wind.openfoam", "OpenFOAMWind",
            'pip install "sandflow[openfoam]" and apt-get install -y openfoam '
            "(Debian package, OpenFOAM v1912)",
            launcher="openfoam", supports=("mpi",),
            options="ranks (decomposePar + parallel simpleFoam), launcher, np_flag, timeout_s",
            # measured: an 80-cell column took 56 s on 2 ranks, 8.6 s serial (docs/openfoam.md)
            min_cells_per_rank=2000,
            # OpenFOAM dictionaries take # and // for comments, $ for macros, quotes and
            # ; { } ( ) as syntax; the replay scripts pass paths through a shell
            path_forbidden='#$"\'`&;{}()\\|<>*?',
            path_reader="OpenFOAM's dictionaries and the shell of the replay scripts"),
    Backend("dem", "native", "harness.grains.native", "NativeDEM", "built in",
            supports=("restart", "concurrent"), options="threads"),
    Backend("dem", "lammps", "harness.grains.lammps", "LammpsDEM",
            'pip install "sandflow[lammps]"',
            launcher="lammps", supports=("restart", "mpi", "concurrent"),
            options="mode = library (one rank, concurrent) | standalone (lmp, MPI ranks), "
                    "ranks, launcher, np_flag",
            path_forbidden='#$"\'&{}\\',    # session.LAMMPS_SPECIAL
            path_reader="the LAMMPS input parser"),
)

#: the entry-point group another package declares its backends in: in its pyproject.toml,
#: ``[project.entry-points."sandflow.backends"] NAME = "its_module:BACKEND"``, BACKEND a
#: Backend of this module naming its class (docs/architecture.md, "A new backend")
ENTRY_POINTS = "sandflow.backends"


def _plugins() -> tuple[Backend, ...]:
    """The backends installed packages declare (ENTRY_POINTS). One that cannot be loaded,
    is no Backend or takes a name already registered is left out with a warning: a
    broken plugin must not break sandflow."""
    import sys
    from importlib.metadata import entry_points
    out: list[Backend] = []
    taken = {(b.role, b.name) for b in BUILT_IN}
    for ep in entry_points(group=ENTRY_POINTS):
        try:
            b = ep.load()
        except Exception as exc:  # noqa: BLE001 - any failure of a third party's import
            print(f"sandflow: warning: backend entry point {ep.name} ({ep.value}) could "
                  f"not be loaded: {type(exc).__name__}: {exc}", file=sys.stderr)
            continue
        why = ("is not a harness.backends.Backend" if not isinstance(b, Backend)
               else f"has the role {b.role!r}, not one of {ROLES}" if b.role not in ROLES
               else f"takes the name --{b.role} {b.name}, already registered"
               if (b.role, b.name) in taken else None)
        if why:
            print(f"sandflow: warning: backend entry point {ep.name} ({ep.value}) {why}; "
                  "left out", file=sys.stderr)
            continue
        taken.add((b.role, b.name))
        out.append(b)
    return tuple(out)


#: every backend: the built-in ones, then those of installed packages
REGISTRY: tuple[Backend, ...] = BUILT_IN + _plugins()


def names(role: str) -> tuple[str, ...]:
    return tuple(b.name for b in REGISTRY if b.role == role)


#: the names of each role, in registry order (for choices and error messages)
FLUID = names("fluid")
DEM = names("dem")


def backend(role: str, name: str) -> Backend:
    for b in REGISTRY:
        if b.role == role and b.name == name:
            return b
    raise SceneError(f"--{role} {name}: unknown backend; choose one of "
                     f"{', '.join(names(role))}", f"--{role}", name)


def launcher_keys() -> tuple[str, ...]:
    """The machine-profile tables the registered backends launch with, in order."""
    return tuple(dict.fromkeys(b.launcher for b in REGISTRY if b.launcher))


def check_names(fluid: str, dem: str) -> None:
    """Both backend names exist (a grain backend is named even when a scene has no grains:
    a typo is bad input either way)."""
    backend("fluid", fluid)
    backend("dem", dem)


def parallel_options(fluid: str, dem: str, ranks: int, machine, *, grains: bool = True
                     ) -> tuple[dict, dict, list]:
    """Constructor keywords of the two backends for ``ranks`` MPI ranks on ``machine``
    (harness.machine.Machine), each from its class's ``parallel_options``, and the launcher
    tables the ranks apply to (the native solvers are serial). ``grains`` False: the scene
    has none, so the grain backend's class is not imported."""
    kws, applies = [], []
    for role, name in (("fluid", fluid), ("dem", dem)):
        b = backend(role, name)
        if b.launcher is None:
            kws.append({})
            continue
        applies.append(b.launcher)
        kws.append(b.load().parallel_options(ranks, machine.launcher(b.launcher))
                   if role == "fluid" or grains else {})
    return kws[0], kws[1], applies


def wind_solver(name: str, scene, **kwargs):
    return backend("fluid", name).load()(scene, **kwargs)


def grain_solver(name: str, scene, column, **kwargs):
    return backend("dem", name).load()(scene, column, **kwargs)
