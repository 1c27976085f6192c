"""sandflow: a co-simulation harness for wind-blown sand (k-epsilon wind + granular DEM).

``harness.run``, ``harness.open_run`` and ``harness.open_batch`` are the Python interface
(harness/api.py, docs/api.md); they are imported on first use, so ``import harness`` stays
light."""
__version__ = "0.1.0"
__all__ = ["run", "open_run", "open_batch", "__version__"]


def __getattr__(name):
    if name in ("run", "open_run", "open_batch", "Run", "Batch"):
        from . import api
        return getattr(api, name)
    raise AttributeError(f"module 'harness' has no attribute {name!r}")
