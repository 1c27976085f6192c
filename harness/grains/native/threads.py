"""The threads of the native DEM's force loop (numba's thread pool, one per process).

The pair loop runs its chunks of cell rows on ``current()`` threads; the results do not
depend on the number (kernel.compute_forces sums every grain's forces in one fixed
order), so this is a speed setting, never part of a scene.
"""
from __future__ import annotations

import os

import numba


def available() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:          # not Linux
        return os.cpu_count() or 1


def max_threads() -> int:
    """Size of numba's pool (fixed when numba starts: NUMBA_NUM_THREADS)."""
    return int(numba.config.NUMBA_NUM_THREADS)


_default: int | None = None


def set_default(n: int) -> None:
    """What use(None) means in this process from now on (a sweep worker's share)."""
    global _default
    _default = max(1, min(int(n), max_threads()))


def use(n: int | None = None) -> int:
    """Run the force loop on n threads (None: the process default, else every core this
    process may use, at most the pool). Returns the number set; ValueError for n < 1 or
    beyond the pool."""
    if n is None:
        n = _default if _default is not None else min(available(), max_threads())
    n = int(n)
    if not 1 <= n <= max_threads():
        raise ValueError(f"threads = {n}: between 1 and {max_threads()} (numba's pool, "
                         "NUMBA_NUM_THREADS) on this machine")
    numba.set_num_threads(n)
    return n


def current() -> int:
    return int(numba.get_num_threads())


class Chooser:
    """One thread or the pool for each kernel call, whichever has lately run faster.

    The results do not depend on it (bit for bit), so the choice may follow the machine:
    on a quiet 2-core machine the pool ran the paper bed 1.3-1.6 times faster, but with
    the other core busy (a second run, a test suite) 2-10 times slower, every step
    waiting at its barriers for a thread the kernel has parked. The first calls and a few
    in every REPROBE_EVERY alternate the two and time them (wall seconds per
    grain-step); the rest take the faster."""
    PROBES = 3
    REPROBE_EVERY = 500

    def __init__(self):
        self.calls = 0
        self.seconds: dict[int, list[float]] = {}

    def pick(self, n: int) -> int:
        if n <= 1:
            return 1
        phase = self.calls % self.REPROBE_EVERY
        if phase < 2 * self.PROBES:
            return 1 if phase % 2 == 0 else n
        one, many = self.seconds.get(1), self.seconds.get(n)
        if not one or not many:
            return 1
        return n if sum(many) / len(many) < sum(one) / len(one) else 1

    def record(self, n: int, seconds_per_grain_step: float) -> None:
        if self.calls % self.REPROBE_EVERY < 2 * self.PROBES:
            times = self.seconds.setdefault(n, [])
            if self.calls % self.REPROBE_EVERY < 2:
                times.clear()          # a new probe replaces the old one
            times.append(seconds_per_grain_step)
        self.calls += 1
