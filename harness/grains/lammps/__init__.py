"""LAMMPS grain backend (``--dem lammps``): the native DEM's problem run by LAMMPS."""
