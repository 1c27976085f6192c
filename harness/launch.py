"""The one place that knows how to launch an external code.

What the code is asked to do (its input files, its arguments) belongs to the backend;
how to start it belongs here: where the executable is, which environment it needs,
how to wrap it in an MPI launcher, where its log goes and what a failure looks like.

- Arguments are always lists, never a shell string.
- Each command writes one log file ``log.<name>`` in the case directory (stdout and
  stderr together), so a user can read it next to the case.
- A non-zero exit raises ``SolverError`` (exit 3) naming the command, the exit status,
  the case directory and the tail of the log.
- Every command, exactly as run, is appended to ``commands.sh`` in its directory, with
  the environment variables the harness set, so the directory can be rerun by hand.
"""
from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
from pathlib import Path
from typing import Mapping, Sequence

from .errors import CommandFailed, SolverError, TimedOut

#: Debian's OpenFOAM v1912 needs only this variable (see docs/openfoam.md).
OPENFOAM_PROJECT_DIR = Path("/usr/share/openfoam")
#: no --allow-run-as-root: MPICH's and Slurm's launchers reject it, and Open MPI, which needs
#: it as root, reads OMPI_ALLOW_RUN_AS_ROOT(_CONFIRM) from openfoam_environment instead
DEFAULT_MPI_LAUNCHER: tuple[str, ...] = ("mpirun",)
LOG_TAIL_LINES = 40


def find_executable(name: str, *, prefer_dir: Path | str | None = None) -> str | None:
    """Absolute path of an executable, looked up first in prefer_dir, then on PATH."""
    if os.sep in name:
        return name if os.access(name, os.X_OK) else None
    if prefer_dir is not None:
        cand = Path(prefer_dir) / name
        if cand.is_file() and os.access(cand, os.X_OK):
            return str(cand)
    return shutil.which(name)


def openfoam_project_dir() -> Path:
    """WM_PROJECT_DIR to use: the caller's, if it looks like an OpenFOAM tree, else Debian's."""
    user = os.environ.get("WM_PROJECT_DIR")
    if user and (Path(user) / "etc" / "controlDict").is_file():
        return Path(user)
    return OPENFOAM_PROJECT_DIR


def openfoam_environment(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment an OpenFOAM binary needs, built from base (default os.environ)."""
    env = dict(os.environ if base is None else base)
    env["WM_PROJECT_DIR"] = str(openfoam_project_dir())
    # Open MPI refuses root unless told; harmless when not root
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
    env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
    return env


def openfoam_available() -> bool:
    return find_executable("simpleFoam") is not None


_OPENFOAM_VERSION: dict[str, str] = {}


def openfoam_version() -> str:
    """The installed OpenFOAM's version, read from `simpleFoam -help` (its "Using:
    OpenFOAM-... (API)" and "Build: ... (patch=...)" lines), e.g. "v1912 (patch 200626)";
    "unknown (...)" with the reason if it cannot be read. Asked once per process."""
    exe = find_executable("simpleFoam")
    if exe is None:
        return "unknown (simpleFoam not on PATH)"
    if exe not in _OPENFOAM_VERSION:
        try:
            out = subprocess.run([exe, "-help"], env=openfoam_environment(), text=True,
                                 capture_output=True, timeout=60).stdout
        except (OSError, subprocess.SubprocessError) as exc:
            out, why = "", f"{exe} -help failed: {exc}"
        else:
            why = f"no version in the output of {exe} -help"
        api = re.search(r"Using:\s*OpenFOAM-(\S*)\s*\((\d+)\)", out)
        patch = re.search(r"Build:.*patch=(\d+)", out)
        if api:
            name = api.group(1) or f"v{api.group(2)}"
            _OPENFOAM_VERSION[exe] = name + (f" (patch {patch.group(1)})" if patch else "")
        else:
            _OPENFOAM_VERSION[exe] = f"unknown ({why})"
    return _OPENFOAM_VERSION[exe]


def log_tail(path: Path, lines: int = LOG_TAIL_LINES) -> str:
    try:
        text = Path(path).read_text(errors="replace").splitlines()
    except OSError:
        return ""
    return "\n".join(text[-lines:])


COMMANDS_FILE = "commands.sh"
_COMMANDS_HEADER = """#!/bin/sh
# The commands sandflow ran in this directory, in order, exactly as run (with the
# environment variables it set). Rerun them by hand with: sh commands.sh
set -e
cd "$(dirname "$0")"
"""


def record_command(cwd: Path, cmd: Sequence[str], env: Mapping[str, str],
                   log: Path | None = None, note: str = "", preamble: str = "",
                   append: bool = False) -> Path:
    """Append one command line to ``cwd/commands.sh`` (created with a header, plus
    ``note`` as comment lines and ``preamble`` as commands that run first). ``append``:
    the command's output is appended to its log (``>>``)."""
    path = Path(cwd) / COMMANDS_FILE
    changed = {k: v for k, v in env.items() if os.environ.get(k) != v and k != "PWD"}
    line = " ".join(f"{k}={shlex.quote(v)}" for k, v in sorted(changed.items()))
    line = (line + " " if line else "") + " ".join(shlex.quote(str(c)) for c in cmd)
    if log is not None:
        line += f" {'>>' if append else '>'} {shlex.quote(Path(log).name)} 2>&1"
    new = not path.exists()
    with open(path, "a") as fh:
        if new:
            fh.write(_COMMANDS_HEADER.replace('set -e', "".join(
                f"# {line}\n" for line in note.splitlines()) + "set -e"))
            fh.write(preamble)
        fh.write(line + "\n")
    if new:
        path.chmod(0o755)
    return path


def record_line(cwd: Path, line: str) -> Path:
    """Append a shell line that is not a launched command (a file copy sandflow made
    between commands) to ``cwd/commands.sh``, which must exist."""
    path = Path(cwd) / COMMANDS_FILE
    with open(path, "a") as fh:
        fh.write(line.rstrip("\n") + "\n")
    return path


def run(args: Sequence[str], *, cwd: Path, env: Mapping[str, str], solver: str,
        log_name: str | None = None, nprocs: int = 1,
        launcher: Sequence[str] = DEFAULT_MPI_LAUNCHER, parallel_flag: str | None = None,
        timeout_s: float | None = None, np_flag: str = "-np", note: str = "",
        preamble: str = "", append: bool = False, log_file: str | None = None,
        launcher_dir: Path | None = None, tail_log: Path | None = None) -> Path:
    """Run one command in cwd, its output in ``cwd/log.<log_name or args[0]>`` (or
    ``cwd/<log_file>``).

    nprocs > 1 wraps the command as ``launcher... NP_FLAG N exe args... [parallel_flag]``
    (launcher and np_flag from the machine profile, harness/machine.py);
    the launcher is looked up in ``launcher_dir`` first (default: the executable's
    directory), so a virtualenv's MPICH ``mpirun`` never shadows the MPI the code was
    built with, and then on PATH. A failure raises CommandFailed (non-zero exit, or killed
    by a signal) or TimedOut, with the tail of ``tail_log`` (default: the command's log,
    for codes that write their own). Returns the log path.
    """
    args = [str(a) for a in args]
    cwd = Path(cwd)
    name = log_name or Path(args[0]).name
    log = cwd / (log_file or f"log.{name}")
    tail_log = log if tail_log is None else Path(tail_log)
    exe = find_executable(args[0])
    if exe is None:
        raise SolverError(f"executable '{args[0]}' not found on PATH", solver=solver,
                          where=" ".join(args), directory=cwd)
    cmd = [exe, *args[1:]]
    if nprocs > 1:
        mpi = find_executable(launcher[0], prefer_dir=launcher_dir or Path(exe).parent)
        if mpi is None:
            raise SolverError(f"MPI launcher '{launcher[0]}' not found", solver=solver,
                              where=" ".join(args), directory=cwd)
        cmd = [mpi, *launcher[1:], np_flag, str(nprocs), *cmd]
        if parallel_flag:
            cmd.append(parallel_flag)
    env = dict(env)
    env["PWD"] = str(cwd.resolve())   # OpenFOAM warns when PWD is not the cwd
    record_command(cwd, cmd, env, log, note, preamble, append)
    with open(log, "a" if append else "w") as fh:
        fh.write("# " + " ".join(cmd) + "\n")
        fh.flush()
        try:
            proc = subprocess.run(cmd, cwd=cwd, env=env, stdout=fh,
                                  stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                  timeout=timeout_s, check=False)
        except subprocess.TimeoutExpired:
            raise TimedOut(f"timed out after {timeout_s} s", command=cmd, timeout_s=timeout_s,
                           log=log, solver=solver, where=" ".join(cmd), directory=cwd,
                           log_tail=log_tail(tail_log) or log_tail(log)) from None
    if proc.returncode != 0:
        raise CommandFailed(f"command {CommandFailed.outcome(proc.returncode)}", command=cmd,
                            returncode=proc.returncode,
                            log=log, solver=solver, where=" ".join(cmd), directory=cwd,
                            log_tail=log_tail(tail_log) or log_tail(log))
    return log
