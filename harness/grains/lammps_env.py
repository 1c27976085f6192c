"""Where the PyPI LAMMPS wheel and its MPI live, and how to load them.

The ``lammps`` wheel is built against MPICH and links ``libmpi.so.12``, which the
``lammps[mpi]`` extra installs as the ``mpich`` wheel (into ``<venv>/lib``). The dynamic
loader does not look there, so a plain ``import lammps`` followed by ``lammps.lammps()``
fails with "libmpi.so.12: cannot open shared object file". ``import_lammps`` loads that
library first with ``RTLD_GLOBAL`` (so liblammps resolves against it), then imports the
module: a user never sets LD_LIBRARY_PATH by hand. For subprocesses (the standalone mode),
``subprocess_environment`` adds the directory to the child's LD_LIBRARY_PATH instead.
"""
from __future__ import annotations

import ctypes
import os
import sys
from functools import lru_cache
from pathlib import Path

INSTALL_HINT = 'pip install "sandflow[lammps]" (the lammps[mpi] wheel)'
MPI_SONAME = "libmpi.so.12"


@lru_cache(maxsize=1)
def mpi_library_dir() -> Path | None:
    """Directory holding the mpich wheel's libmpi.so.12, or None if it is not installed."""
    try:
        from importlib import metadata
        for p in metadata.files("mpich") or ():
            if Path(str(p)).name == MPI_SONAME:
                return Path(p.locate()).resolve().parent
    except Exception:  # noqa: BLE001 - no mpich distribution: fall back to the prefix
        pass
    cand = Path(sys.prefix) / "lib" / MPI_SONAME
    return cand.parent if cand.exists() else None


@lru_cache(maxsize=1)
def import_lammps():
    """Load the wheel's MPI library, import and return the ``lammps`` module.

    Raises ImportError with an install hint when the module or its MPI is absent, and
    when a LAMMPS instance cannot be created (that is where a missing libmpi shows)."""
    libdir = mpi_library_dir()
    if libdir is not None:
        ctypes.CDLL(str(libdir / MPI_SONAME), mode=ctypes.RTLD_GLOBAL)
    try:
        import lammps  # noqa: PLC0415 - heavy optional dependency, imported where used
    except ImportError as exc:
        raise ImportError(f"the lammps Python module is not installed ({exc}); "
                          f"install: {INSTALL_HINT}") from None
    try:
        probe = lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        probe.close()
    except OSError as exc:
        raise ImportError(f"the lammps module cannot load its libraries ({exc}); "
                          f"install: {INSTALL_HINT}") from None
    return lammps


def package_dir() -> Path:
    """Directory of the installed lammps package (holds the ``lmp`` binary)."""
    mod = import_lammps()
    return Path(mod.__file__).resolve().parent


def lmp_executable() -> Path:
    """The wheel's LAMMPS binary (not the Python entry-point wrapper in bin/)."""
    exe = package_dir() / "lmp"
    if not exe.is_file():
        raise ImportError(f"no lmp binary in {exe.parent}; install: {INSTALL_HINT}")
    return exe


def mpirun_executable() -> Path:
    """The mpich wheel's mpirun (next to the venv's python), matching liblammps' MPI."""
    for d in (Path(sys.executable).parent, Path(sys.prefix) / "bin"):
        cand = d / "mpirun"
        if cand.is_file() and os.access(cand, os.X_OK):
            return cand
    raise ImportError(f"the mpich wheel's mpirun was not found; install: {INSTALL_HINT}")


def subprocess_environment(base: dict | None = None) -> dict:
    """Environment for running ``lmp`` as a child process: the wheel's libmpi on the
    loader path (set only for the child, never in the user's shell)."""
    env = dict(os.environ if base is None else base)
    libdir = mpi_library_dir()
    if libdir is not None:
        old = env.get("LD_LIBRARY_PATH", "")
        env["LD_LIBRARY_PATH"] = f"{libdir}:{old}" if old else str(libdir)
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


def versions() -> dict:
    mod = import_lammps()
    lmp = mod.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    try:
        return {"lammps": str(lmp.version())}
    finally:
        lmp.close()
