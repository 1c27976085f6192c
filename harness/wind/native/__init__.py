"""The built-in wind: a 1-D k-epsilon column (solver.py), finite volumes on the column of
wind.grid (fv_column.py), with the wall functions OpenFOAM v1912 uses (wind.wallfunctions)."""
from .solver import NativeWind

__all__ = ["NativeWind"]
