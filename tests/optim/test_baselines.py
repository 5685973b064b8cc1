"""Den Hartog's tuning from its formula."""

from __future__ import annotations

import math

import pytest

from optim.baselines import den_hartog
from solver import Subsystem


def test_den_hartog_formula() -> None:
    sub = Subsystem(mass=300.0, stiffness=54675.0, damping=40.5, position=15.0)
    ab = den_hartog(sub, 15.0)
    mu = 15.0 / 300.0
    omega_a = math.sqrt(ab.stiffness / ab.mass)
    assert omega_a / math.sqrt(54675.0 / 300.0) == pytest.approx(1 / (1 + mu), rel=1e-12)
    zeta = ab.damping / (2 * ab.mass * omega_a)
    assert zeta == pytest.approx(math.sqrt(3 * mu / (8 * (1 + mu) ** 3)), rel=1e-12)


def test_den_hartog_rejects_bad_mass() -> None:
    sub = Subsystem(mass=300.0, stiffness=54675.0, damping=40.5, position=15.0)
    with pytest.raises(ValueError, match="`mass`"):
        den_hartog(sub, 0.0)
