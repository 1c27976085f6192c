"""Compile the native DEM ahead of the first run: ``python -m harness.compile``.

The kernels are numba functions cached on disk beside their source (``__pycache__``), so
only the first run after an install compiles them (55-95 s on a 2-core machine of this
kind); ``scripts/setup.sh`` runs this module so that even the first ``sandflow run`` does
not wait, and a run that finds no compiled code says so before it waits
(``cached()``). The warm-up is two tiny coupled runs (the concurrent mode, sleeping on
with a floor of grains, and off with a flat floor) into a temporary directory: every
kernel a run calls, with the argument types a run gives it.
"""
from __future__ import annotations

import sys
import tempfile
import time

from .backends import native_dem

_WARM = ["bed.grains=40", "fluid.cells=12", "dem.settle_time=0.01",
         "dem.check_interval=0.005", "coupling.mode=concurrent",
         "coupling.exchange_interval=0.0025", "coupling.spin_up=0.005",
         "coupling.max_time=0.015", "output.figures=false", "coupling.saturated_start=false"]


def warm() -> float:
    """Compile (or load) every kernel by two tiny runs; the wall seconds it took."""
    import contextlib
    import io

    from .runner import run_scene
    t0 = time.monotonic()
    said = io.StringIO()      # the tiny runs' own warnings (a slab of 40 grains) are no news
    try:
        with tempfile.TemporaryDirectory(prefix="sandflow-compile-") as td, \
                contextlib.redirect_stderr(said):
            for k, extra in enumerate((["dem.sleep=true", "bed.floor=grains"],
                                       ["dem.sleep=false"])):
                run_scene("quick", f"{td}/run{k}", overrides=_WARM + extra, quiet=True,
                          copies=1, threads=None)
    except BaseException:
        sys.stderr.write(said.getvalue())
        raise
    return time.monotonic() - t0


def main() -> int:
    jit = native_dem("jitcache")
    was = jit.cached()
    if was:
        print("sandflow: the native DEM's kernels are compiled (numba cache found)",
              file=sys.stderr)
        return 0
    print(f"sandflow: {jit.NOTICE}", file=sys.stderr, flush=True)
    seconds = warm()
    print(f"sandflow: compiled in {seconds:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
