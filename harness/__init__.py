"""sandflow: a co-simulation harness for wind-blown sand (k-epsilon wind + granular DEM)."""
__version__ = "0.1.0"
