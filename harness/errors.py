"""The error family. The command line maps each to an exit code.

SceneError  -> exit 2: bad input (names the field, the value and the rule).
SolverError -> exit 3: a solver failed or diverged (names what, where, and the run dir).
  CommandFailed: an external command (OpenFOAM, LAMMPS) exited non-zero;
  TimedOut: an external command ran past its time limit and was killed;
  Runaway: a solve ran away (OpenFOAM's k beyond its bound) without the command failing.

A run that ends without a result is not an error (its run directory is whole and explains
itself) but exits with NO_RESULT_EXIT, so that a batch script tells it from a result.
"""
from __future__ import annotations


#: exit code of a run that finished without a result: transport died out, or the time or
#: iteration cap came before the flux was steady (summary.json: converged false, reason)
NO_RESULT_EXIT = 4


class SandflowError(Exception):
    exit_code = 1


#: a message longer than this is shortened in its middle (a 900 kB value was echoed whole)
MAX_MESSAGE = 2000


def shortened(text: str, limit: int = MAX_MESSAGE) -> str:
    """``text``, or its head and tail around '[... N characters ...]' if it is longer."""
    text = str(text)
    if len(text) <= limit:
        return text
    head, tail = text[:limit * 2 // 3], text[-(limit // 4):]
    return f"{head}[... {len(text) - len(head) - len(tail)} characters ...]{tail}"


class SceneError(SandflowError):
    """Bad input: a scene key, a value, a file, a refused step."""
    exit_code = 2

    def __init__(self, message: str, field: str | None = None, value=None):
        self.field = field
        self.value = value
        super().__init__(shortened(message))


class SolverError(SandflowError):
    """A solver failed or diverged. ``where`` is a step, iteration or command;
    ``directory`` the run or case directory that keeps the logs."""
    exit_code = 3

    def __init__(self, message: str, *, solver: str = "", where: str = "",
                 directory=None, log_tail: str = ""):
        self.solver, self.where, self.directory, self.log_tail = solver, where, directory, log_tail
        parts = [f"{solver}: {message}" if solver else message]
        if where:
            parts.append(f"at {where}")
        if directory:
            parts.append(f"(see {directory})")
        text = " ".join(parts)
        if log_tail:
            text += "\n--- log tail ---\n" + log_tail
        super().__init__(text)


class CommandFailed(SolverError):
    """An external command exited with a non-zero status (negative: killed by that
    signal). ``command`` the argument list, ``returncode``, ``log`` its log file."""

    def __init__(self, message: str, *, command, returncode: int, log, **kw):
        self.command, self.returncode, self.log = list(command), int(returncode), log
        super().__init__(message, **kw)

    @property
    def signal(self) -> int | None:
        """The signal that killed the command, or None if it exited by itself."""
        return -self.returncode if self.returncode < 0 else None

    @staticmethod
    def outcome(returncode: int) -> str:
        """How a command with this status ended, for a message."""
        return (f"was killed by signal {-returncode}" if returncode < 0
                else f"failed with exit status {returncode}")


class TimedOut(SolverError):
    """An external command ran past its time limit (``timeout_s``, s) and was killed.
    ``command`` the argument list, ``log`` its log file."""

    def __init__(self, message: str, *, command, timeout_s: float, log, **kw):
        self.command, self.timeout_s, self.log = list(command), float(timeout_s), log
        super().__init__(message, **kw)


class Runaway(SolverError):
    """A solve ran away (a field beyond its physical bound) though the solver itself
    finished; a smaller relaxation may save it."""


class Interrupted(SandflowError):
    """SIGTERM (or SIGINT) during a run: exit 128 + the signal number; the run directory
    has a failed summary and stays resumable."""

    def __init__(self, signal_name: str, number: int):
        self.exit_code = 128 + int(number)
        super().__init__(f"interrupted ({signal_name})")
