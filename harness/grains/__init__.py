"""Grain solvers: one interface (base.GrainSolver), several implementations."""
