"""Classical absorber tunings used as baselines."""

from __future__ import annotations

import math

from optim.errors import OptimError
from solver.models import Absorber, Subsystem


def den_hartog(subsystem: Subsystem, mass: float) -> Absorber:
    """Den Hartog's tuning of an absorber of `mass` (kg) on `subsystem` on a rigid base.

    Frequency ratio ``f = 1 / (1 + mu)`` and damping ratio ``zeta_A = sqrt(3 mu / (8 (1 + mu)^3))``
    with ``mu = mass / M1`` (Den Hartog, Mechanical Vibrations, 1956, sec. 3.3), about the
    subsystem's undamped natural frequency ``sqrt(K1 / M1)``.
    """
    if not (math.isfinite(mass) and mass > 0):
        raise OptimError(f"`mass` must be finite and positive, got {mass}")
    mu = mass / subsystem.mass
    omega = math.sqrt(subsystem.stiffness / subsystem.mass) / (1.0 + mu)
    zeta = math.sqrt(3.0 * mu / (8.0 * (1.0 + mu) ** 3))
    return Absorber(mass=mass, stiffness=mass * omega**2, damping=2.0 * zeta * mass * omega)
