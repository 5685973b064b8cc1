"""Classical absorber tunings used as baselines."""

from __future__ import annotations

import math

from optim.errors import OptimError
from solver.models import Absorber, Subsystem


def den_hartog(subsystem: Subsystem, mass: float) -> Absorber:
    """Den Hartog's tuning of an absorber of `mass` (kg) on `subsystem` on a rigid base.

    With ``mu = mass / M1`` and ``Omega = sqrt(K1 / M1)`` the subsystem's undamped natural
    frequency (rad/s): frequency ratio ``f = 1 / (1 + mu)``, absorber frequency ``f Omega``,
    and ``c = 2 m Omega zeta`` with ``zeta = sqrt(3 mu / (8 (1 + mu)^3))`` (Den Hartog,
    Mechanical Vibrations, 1956, sec. 3.3: the ratio is to the critical damping ``2 m Omega``
    of the absorber's mass at the *subsystem's* frequency; relative to the absorber's own
    frequency it is ``sqrt(3 mu / (8 (1 + mu)))``).
    """
    if not (math.isfinite(mass) and mass > 0):
        raise OptimError(f"`mass` must be finite and positive, got {mass}")
    mu = mass / subsystem.mass
    natural = math.sqrt(subsystem.stiffness / subsystem.mass)
    omega = natural / (1.0 + mu)
    zeta = math.sqrt(3.0 * mu / (8.0 * (1.0 + mu) ** 3))
    return Absorber(mass=mass, stiffness=mass * omega**2, damping=2.0 * zeta * mass * natural)
