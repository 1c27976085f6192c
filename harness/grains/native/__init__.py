"""The native (built-in) DEM backend: numba kernel, pour/settle, frozen-wind stages."""
from .solver import NativeDEM

__all__ = ["NativeDEM"]
