"""Den Hartog's tuning from its formula."""

from __future__ import annotations

import math

import numpy as np
import pytest

from optim.baselines import den_hartog
from solver import Subsystem


def test_den_hartog_formula() -> None:
    sub = Subsystem(mass=300.0, stiffness=54675.0, damping=40.5, position=15.0)
    ab = den_hartog(sub, 15.0)
    mu = 15.0 / 300.0
    omega_a = math.sqrt(ab.stiffness / ab.mass)
    assert omega_a / math.sqrt(54675.0 / 300.0) == pytest.approx(1 / (1 + mu), rel=1e-12)
    natural = math.sqrt(54675.0 / 300.0)
    zeta = ab.damping / (2 * ab.mass * natural)  # Den Hartog's convention: the subsystem's
    assert zeta == pytest.approx(math.sqrt(3 * mu / (8 * (1 + mu) ** 3)), rel=1e-12)
    zeta_a = ab.damping / (2 * ab.mass * omega_a)  # the same, relative to the absorber's own
    assert zeta_a == pytest.approx(math.sqrt(3 * mu / (8 * (1 + mu))), rel=1e-12)


@pytest.mark.parametrize("mu", [0.01, 0.05, 0.1, 0.2])
def test_den_hartog_flattens_the_response_at_the_fixed_points(mu: float) -> None:
    """The fixed-point theory, independently of the formula: on an undamped subsystem every
    absorber of the optimal frequency ratio passes through two fixed points of height
    ``sqrt(1 + 2 / mu)`` (Den Hartog 1956, sec. 3.3), so the response's peak is at least that;
    Den Hartog's damping brings the peak down to it within 0.33 % for mu <= 0.2. (Damping
    taken relative to the absorber's frequency, 1 + mu too low, leaves it 6.2 % above at
    mu = 0.2.)"""
    sub = Subsystem(mass=300.0, stiffness=54675.0, damping=0.0, position=15.0)
    ab = den_hartog(sub, mu * sub.mass)
    natural = math.sqrt(sub.stiffness / sub.mass)
    w = np.linspace(0.5, 1.5, 200_001) * natural
    a = ab.stiffness + 1j * w * ab.damping  # the absorber's spring and dashpot
    z = sub.stiffness - sub.mass * w**2 + a - a**2 / (a - ab.mass * w**2)
    peak = float(np.abs(sub.stiffness / z).max())  # dynamic over static displacement
    fixed = math.sqrt(1 + 2 / mu)
    assert fixed * (1 - 1e-6) <= peak <= fixed * 1.0033


def test_den_hartog_rejects_bad_mass() -> None:
    sub = Subsystem(mass=300.0, stiffness=54675.0, damping=40.5, position=15.0)
    with pytest.raises(ValueError, match="`mass`"):
        den_hartog(sub, 0.0)
