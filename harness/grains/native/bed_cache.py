"""A cache of settled beds shared by runs: the same pour, settled by the same code, is
settled once.

A settled bed depends only on what ``NativeDEM._meta`` lists (grains, seed, sizes,
contact law, step, settle time, floor) and on the code that pours and integrates it. Runs
of a sweep over u* (or a tradeoff's points, or a fluxlaw's chains, or a test suite) pour
the same bed again and again; on ``paper`` that is some minutes of CPU each time. The
cache keeps each settled state under a key that hashes the bed's description, the source
of every module the settle runs through (harness/grains, harness/physics, harness/scene),
the numba and numpy versions and the machine type, so any change to any of them is a new
key: a bed from the cache is the bit-for-bit state a fresh settle gives (tested).

Where: ``$SANDFLOW_BED_CACHE`` (a directory; ``off`` disables it), else
``$XDG_CACHE_HOME/sandflow/beds``, else ``~/.cache/sandflow/beds``. Entries are .npz
arrays read without pickle; a damaged or mismatching entry is ignored and rewritten.
Remove the directory to clear it.
"""
from __future__ import annotations

import hashlib
import json
import platform
from functools import lru_cache
from pathlib import Path

import numpy as np

ENV_VAR = "SANDFLOW_BED_CACHE"
_PACKAGES = ("grains", "physics", "scene")   # harness subpackages the settle runs through


def directory() -> Path | None:
    """The cache directory, or None if the cache is off."""
    from ..state_io import cache_directory
    return cache_directory(ENV_VAR, "beds")


@lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """sha256 over the source of every module a settle runs through, with the numba and
    numpy versions and the machine type."""
    import numba
    root = Path(__file__).resolve().parents[2]
    h = hashlib.sha256()
    for pkg in _PACKAGES:
        for f in sorted((root / pkg).rglob("*.py")):
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
    h.update(f"numba {numba.__version__} numpy {np.__version__} "
             f"{platform.machine()} {platform.python_version()}".encode())
    return h.hexdigest()


def key(meta: dict) -> str:
    """The cache key of a bed with this description (NativeDEM._meta)."""
    text = json.dumps({k: (float(v) if isinstance(v, (int, float)) else v)
                       for k, v in sorted(meta.items())}, sort_keys=True)
    return hashlib.sha256((text + "|" + code_fingerprint()).encode()).hexdigest()


def path_for(meta: dict) -> Path | None:
    d = directory()
    return None if d is None else d / f"{key(meta)[:32]}.npz"


def save(path: Path, state, meta: dict) -> None:
    """Write a settled state to the cache entry ``path`` (atomically, under a name of this
    process's own; skipped if the cache cannot be written)."""
    from ..state_io import save_state
    try:
        save_state(path, state, meta)    # atomic (harness/atomic.py)
    except OSError:
        pass
