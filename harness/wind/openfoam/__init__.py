"""The OpenFOAM wind: a one-cell-wide simpleFoam case of the column (foam_case.py writes
it, solver.py runs and reads it back through harness.launch)."""
from .solver import OpenFOAMWind

__all__ = ["OpenFOAMWind"]
