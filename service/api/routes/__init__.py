"""One router per resource: the service itself, the solver, the optimiser, jobs."""
