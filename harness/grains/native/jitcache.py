"""Whether the native DEM's kernels are compiled yet (numba's disk cache).

The kernels are numba functions cached beside their source (``__pycache__``): only the
first run after an install compiles them (55-95 s on a 2-core machine of this kind).
``python -m harness.compile`` (run by scripts/setup.sh) compiles them ahead; a run that
finds no compiled code says so before it waits.
"""
from __future__ import annotations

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
