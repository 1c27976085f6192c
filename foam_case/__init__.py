"""OpenFOAM case templates, installed as the data package harness.foam_case (harness/templates.py)."""
