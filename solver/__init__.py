"""dvatune solver: moving loads on a simply supported beam, subsystems and absorbers.

Physics and numerics only: no HTTP, no storage. The front door is `simulate`; the optimisers
use `batch_peaks`.
"""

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
    "batch_peaks",
    "simulate",
]
