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
