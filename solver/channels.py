"""The layout of a simulation's output channels, the same on every path.

Channel 0 is the midspan deflection (m); then each subsystem has `PER_SUBSYSTEM` channels in
`solver.models.QUANTITIES` order; then each station of the scenario has `PER_STATION`
channels in `STATION_QUANTITIES` order; then each beam absorber its stroke (m); then the
stroke of every absorber beyond a subsystem's first (m), subsystem by subsystem (the first's
is its ``absorber_stroke``). The closed form, the time integration and the result builder
read and write channels only through these functions.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from solver.models import QUANTITIES, Peak, Scenario, SimulationResult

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


def absorber_strokes(scn: Scenario) -> list[list[int]]:
    """Per subsystem of `scn`, the channels of its absorbers' strokes, in order."""
    J, S, B = len(scn.subsystems), len(scn.stations), len(scn.beam_absorbers)
    out, k = [], count(J, S, B)
    for j, sub in enumerate(scn.subsystems):
        n = len(sub.fitted)
        out.append([channel(j, "absorber_stroke"), *range(k, k + n - 1)][:n])
        k += max(n - 1, 0)
    return out


def total(scn: Scenario) -> int:
    """Number of output channels of `scn`."""
    extra = sum(max(len(s.fitted) - 1, 0) for s in scn.subsystems)
    return count(len(scn.subsystems), len(scn.stations), len(scn.beam_absorbers)) + extra


def peaks(r: SimulationResult, scn: Scenario) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Every peak of `r` (the result of `scn`) and its time, s, in channel order (a channel
    the result leaves out, a subsystem's absorber stroke without absorber: 0 at t = 0)."""
    values, times = np.zeros(total(scn)), np.zeros(total(scn))

    def put(ch: int, pk: Peak | None) -> None:
        if pk is not None:
            values[ch], times[ch] = pk.value, pk.time

    put(MIDSPAN, r.beam.midspan_deflection)
    J = len(scn.subsystems)
    for j, (sub, strokes) in enumerate(zip(r.subsystems, absorber_strokes(scn), strict=True)):
        for q in QUANTITIES:
            put(channel(j, q), getattr(sub.peaks, q))
        for ch, ab in zip(strokes, sub.absorbers, strict=True):
            put(ch, ab.stroke)
    for k, st in enumerate(r.beam.stations):
        put(station(J, k, "deflection"), st.deflection)
        put(station(J, k, "acceleration"), st.acceleration)
    for i, tmd in enumerate(r.beam_absorbers):
        put(beam_absorber(J, len(scn.stations), i), tmd.stroke)
    return values, times
