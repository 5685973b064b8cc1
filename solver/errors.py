"""The solver's own error: input or work it refuses, named by the argument or field."""

from __future__ import annotations


class SolverError(ValueError):
    """The solver refuses this input or this much work.

    The message starts with the argument or scenario field it names, in backticks
    (```modes`: ...``), so that a service can point its caller to it. Any other exception
    out of the solver is a fault of the solver, not of its input.
    """
