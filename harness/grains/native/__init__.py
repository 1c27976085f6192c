"""The native (built-in) DEM backend: numba kernel, pour/settle, frozen-wind stages."""
from .solver import NativeDEM
from . import threads

__all__ = ["NativeDEM", "threads"]
