"""LAMMPS grain backend (``--dem lammps``): the native DEM's problem run by LAMMPS.

``LammpsDEM(scene, column, mode='library'|'standalone', ranks=1)``; see docs/lammps.md.
"""
from .solver import LammpsDEM

__all__ = ["LammpsDEM"]
