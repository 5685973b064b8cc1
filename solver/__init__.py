"""dvatune solver: moving loads on a simply supported beam, subsystems and absorbers.

Physics and numerics only: no HTTP, no storage. The front door is `simulate`; the optimisers
use `batch_peaks`.
"""

from importlib.metadata import PackageNotFoundError, version

from solver.batch import batch_peaks
from solver.models import (
    QUANTITIES,
    Absorber,
    Beam,
    Coupling,
    LoadModel,
    MovingLoad,
    Peak,
    Scenario,
    SimulationResult,
    Subsystem,
)
from solver.simulate import simulate

try:
    __version__ = version("dvatune")
except PackageNotFoundError:  # run from a source tree that was never installed
    __version__ = "0+unknown"


def accuracy() -> dict[str, float]:
    """The solver's accuracy settings (every numerical constant of its modules), by
    ``module.NAME``: what, besides the version, makes two results comparable."""
    from solver import batch, expsum, integrate, peaks

    return {
        f"{m.__name__}.{k}": float(v)
        for m in (batch, expsum, integrate, peaks)
        for k, v in sorted(vars(m).items())
        if k.isupper() and isinstance(v, int | float) and not isinstance(v, bool)
    }


__all__ = [
    "QUANTITIES",
    "Absorber",
    "Beam",
    "Coupling",
    "LoadModel",
    "MovingLoad",
    "Peak",
    "Scenario",
    "SimulationResult",
    "Subsystem",
    "__version__",
    "accuracy",
    "batch_peaks",
    "simulate",
]
