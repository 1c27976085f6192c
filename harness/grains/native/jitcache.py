"""Whether the native DEM's kernels are compiled yet (numba's disk cache).

The kernels are numba functions cached beside their source (``__pycache__``): only the
first run after an install compiles them (55-95 s on a 2-core machine of this kind).
``python -m harness.compile`` (run by scripts/setup.sh) compiles them ahead; a run that
finds no compiled code says so before it waits.
"""
from __future__ import annotations

from pathlib import Path

#: what a run says when it has to compile first
NOTICE = ("compiling the native DEM's kernels (numba; once per installation, about a "
          "minute on 2 cores; scripts/setup.sh does it ahead)")


def cached() -> bool | None:
    """Whether numba's disk cache holds the compiled step loop for this source (None:
    cannot tell, e.g. another numba's cache layout)."""
    try:
        from . import kernel
        return bool(kernel.run_steps._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - numba internals: no answer rather than an error
        return None


def _dispatchers():
    from . import kernel, sampling
    for mod in (kernel, sampling):
        for name in dir(mod):
            d = getattr(mod, name)
            if hasattr(getattr(d, "_cache", None), "_cache_file"):   # njit(cache=True)
                yield d


def repair() -> list[str]:
    """Read every compiled kernel numba keeps on disk for this source; the cache files of
    one that cannot be read (a truncated or corrupted index or data file: numba raised
    UnpicklingError from the middle of a run) are removed, so it is compiled afresh.
    Returns the names of those removed (a warning's worth)."""
    removed = []
    for d in _dispatchers():
        try:
            cf = d._cache._cache_file
            for key in cf._load_index():
                cf.load(key)
        except Exception:  # noqa: BLE001 - any damage: compile afresh
            try:     # kernel.NAME-LINE.py311.nbi and its kernel.NAME-LINE.py311.K.nbc
                index = d._cache._cache_file._index_name
                stem = index[:-len(".nbi")] if index.endswith(".nbi") else index
                for f in Path(d._cache._cache_path).glob(f"{stem}.*"):
                    f.unlink(missing_ok=True)
                removed.append(d.py_func.__name__)
            except Exception:  # noqa: BLE001 - numba internals; nothing more to do
                removed.append(d.py_func.__name__ + " (not removed)")
    return removed
