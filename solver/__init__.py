"""dvatune solver: moving loads on a simply supported beam, subsystems and absorbers.

Physics and numerics only: no HTTP, no storage. The front door is `simulate`; the optimisers
use `batch_peaks`. Names load on first use, so that importing the models (the client, the
command line's help) does not compile the numerical kernels.
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from solver.batch import batch_peaks
    from solver.front import simulate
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

try:
    __version__ = version("dvatune")
except PackageNotFoundError:  # run from a source tree that was never installed
    __version__ = "0+unknown"

__all__ = [
    "QUANTITIES",
    "Absorber",
    "Beam",
    "BeamAbsorber",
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
#: Where each public name that loads on first use lives (the models, but for these two).
_HOMES = {
    name: {"batch_peaks": "solver.batch", "simulate": "solver.front"}.get(name, "solver.models")
    for name in __all__
    if name not in ("__version__", "accuracy")
}


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        return getattr(importlib.import_module(_HOMES[name]), name)
    raise AttributeError(f"module 'solver' has no attribute {name!r}")


def accuracy() -> dict[str, float]:
    """The solver's accuracy settings by ``module.NAME``: `solver.tolerances` and the other
    numerical constants of its modules; what, besides the version, makes two results
    comparable."""
    from solver import (
        _batch_particular,
        _batch_poles,
        _batch_search,
        _batch_stepped,
        batch,
        collocation,
        expsum,
        integrate,
        peaks,
        tolerances,
    )

    return {
        f"{m.__name__}.{k}": float(v)
        for m in (
            tolerances,
            batch,
            _batch_poles,
            _batch_particular,
            _batch_search,
            _batch_stepped,
            collocation,
            expsum,
            integrate,
            peaks,
        )
        for k, v in sorted(vars(m).items())
        if k.isupper() and isinstance(v, int | float) and not isinstance(v, bool)
    }
