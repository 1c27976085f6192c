"""Physics shared by every backend: plain functions, SI units in names or docstrings."""
