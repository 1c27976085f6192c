"""Progress lines for long work: simulated time, stage, rate and ETA (to stderr)."""
from __future__ import annotations

import sys
import time
from pathlib import Path


class Progress:
    """Callable (done, total, message) -> prints at most every ``every_s`` seconds."""

    def __init__(self, stream=None, every_s: float = 2.0, quiet: bool = False, log=None):
        """``log``: a file the lines are appended to as well, quiet or not (a run's
        ``logs/run.log``: what the terminal showed, kept with the run)."""
        self.stream = stream or sys.stderr
        self.every_s = every_s
        self.quiet = quiet
        self.log = None if log is None else Path(log)
        self._t0 = time.monotonic()
        self._last = -1e9
        self._stage_t0 = self._t0
        self._stage = None

    def stage(self, name: str) -> None:
        self._stage, self._stage_t0 = name, time.monotonic()
        self.say(f"[{self.elapsed():7.1f} s] {name}")

    def elapsed(self) -> float:
        return time.monotonic() - self._t0

    def say(self, text: str) -> None:
        if not self.quiet:
            print(text, file=self.stream, flush=True)
        if self.log is not None:
            try:
                with self.log.open("a") as fh:
                    fh.write(text + "\n")
            except OSError:
                self.log = None   # a log that cannot be written must not stop the run

    def __call__(self, done: float, total: float, message: str = "") -> None:
        now = time.monotonic()
        if now - self._last < self.every_s and done < total:
            return
        self._last = now
        spent = now - self._stage_t0
        rate = done / spent if spent > 0 else 0.0
        eta = max(total - done, 0.0) / rate if rate > 0 else float("nan")
        self.say(f"[{self.elapsed():7.1f} s] {self._stage or ''}: {done:.3g}/{total:.3g} s "
                 f"simulated ({rate:.3g} s/s, ETA <= {eta:.0f} s) {message}")


def batch_eta(done: int, total: int, elapsed_s: float, upper: bool = False) -> str:
    """'; ETA ~12 min' for a batch of ``total`` points of which ``done`` finished in
    ``elapsed_s`` of wall time (however many run at once); '' when nothing is left or
    nothing finished yet. ``upper``: the total may shrink (a flux-law chain that ends early
    skips its points), so the ETA is at most that."""
    left = total - done
    if done <= 0 or left <= 0 or not elapsed_s > 0:
        return ""
    s = elapsed_s * left / done
    shown = f"{s:.0f} s" if s < 120 else f"{s / 60:.0f} min" if s < 7200 else f"{s / 3600:.1f} h"
    return f"; ETA {'<= ' if upper else '~'}{shown}"
