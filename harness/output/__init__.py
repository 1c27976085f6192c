"""Output: the run directory, tables, figures."""
