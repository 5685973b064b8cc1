"""The layout of a simulation's output channels, the same on every path.

Channel 0 is the midspan deflection (m); then each subsystem has `PER_SUBSYSTEM` channels in
`solver.models.QUANTITIES` order; then each station of the scenario has `PER_STATION`
channels in `STATION_QUANTITIES` order; then each beam absorber its stroke (m). The closed
form, the time integration and the result builder read and write channels only through these
functions.
"""

from __future__ import annotations

from solver.models import QUANTITIES

#: Output channels per subsystem, in `solver.models.QUANTITIES` order.
PER_SUBSYSTEM = len(QUANTITIES)
#: What a station reports: the beam's deflection there (m) and its acceleration (m/s^2).
STATION_QUANTITIES = ("deflection", "acceleration")
#: Output channels per station.
PER_STATION = len(STATION_QUANTITIES)
#: The midspan deflection's channel.
MIDSPAN = 0


def channel(j: int, quantity: str) -> int:
    """Index of subsystem j's `quantity` among the output channels."""
    return first(j) + QUANTITIES.index(quantity)


def first(j: int) -> int:
    """Index of subsystem j's first channel."""
    return 1 + PER_SUBSYSTEM * j


def station(subsystems: int, k: int, quantity: str) -> int:
    """Index of station k's `quantity` in a scenario with `subsystems` subsystems."""
    return first(subsystems) + PER_STATION * k + STATION_QUANTITIES.index(quantity)


def beam_absorber(subsystems: int, stations: int, i: int) -> int:
    """Index of beam absorber i's stroke in a scenario with `subsystems` subsystems and
    `stations` stations."""
    return first(subsystems) + PER_STATION * stations + i


def count(subsystems: int, stations: int = 0, beam_absorbers: int = 0) -> int:
    """Number of output channels of a scenario with `subsystems` subsystems, `stations`
    stations and `beam_absorbers` beam absorbers."""
    return first(subsystems) + PER_STATION * stations + beam_absorbers
