"""The layout of a simulation's output channels, the same on every path.

Channel 0 is the midspan deflection (m); then each subsystem has `PER_SUBSYSTEM` channels in
`solver.models.QUANTITIES` order. The closed form, the time integration and the result
builder read and write channels only through these functions.
"""

from __future__ import annotations

from solver.models import QUANTITIES

#: Output channels per subsystem, in `solver.models.QUANTITIES` order.
PER_SUBSYSTEM = len(QUANTITIES)
#: The midspan deflection's channel.
MIDSPAN = 0


def channel(j: int, quantity: str) -> int:
    """Index of subsystem j's `quantity` among the output channels."""
    return first(j) + QUANTITIES.index(quantity)


def first(j: int) -> int:
    """Index of subsystem j's first channel."""
    return 1 + PER_SUBSYSTEM * j


def count(subsystems: int) -> int:
    """Number of output channels of a scenario with `subsystems` subsystems."""
    return first(subsystems)
