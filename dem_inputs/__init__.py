"""LAMMPS input templates, installed as the data package harness.dem_inputs (harness/templates.py)."""
