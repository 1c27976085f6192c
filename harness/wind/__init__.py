"""Wind solvers: one interface (base.WindSolver), several implementations."""
