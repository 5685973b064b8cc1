"""`simulate`: the front door of the solver (the package exports it as `solver.simulate`)."""

from __future__ import annotations

import time
from typing import Literal

import numpy as np

from solver import channels, closed_form, collocation
from solver.channels import STATION_QUANTITIES
from solver.collocation import collocate
from solver.errors import SolverError
from solver.expsum import DefectiveError, ExpSum, Real
from solver.integrate import integrate
from solver.models import (
    MAX_SAMPLES,
    QUANTITIES,
    BeamResult,
    Peak,
    Scenario,
    Series,
    SimulationResult,
    SolverInfo,
    StationResult,
    StationSeries,
    SubsystemPeaks,
    SubsystemResult,
    SubsystemSeries,
)
from solver.peaks import peaks, sample
from solver.system import SubsystemMatrices, beam_omegas, rigid_base_modes, subsystem_matrices

Method = Literal["auto", "closed_form", "collocation", "time_integration"]


def simulate(
    scenario: Scenario,
    samples: int = 0,
    *,
    method: Method = "auto",
    time_limit: float | None = None,
) -> SimulationResult:
    """Response of `scenario`: peaks of every reported quantity, and histories if asked.

    Parameters
    ----------
    scenario : Scenario
        The beam, loads and subsystems.
    samples : int
        Number of evenly spaced series samples over the window; 0 for none.
    method : {'auto', 'closed_form', 'collocation', 'time_integration'}
        "auto" takes the closed form whenever it applies (``moving_force`` and
        ``linear_inertia`` loads, unless a riding subsystem is coupled both ways), else the
        collocation (`solver.collocation`: every model, moving mass included, on one
        pinned-pinned span; else the time integration), which for
        one-way absorbers on a beam already collocated solves only the absorber's subsystem,
        exactly, on the kept base motion. "collocation" collocates the whole scenario.
        "time_integration" is scipy's explicit integrator, the independent check.
    time_limit : float or None
        Wall-time bound of a collocation or time integration, s (None: only their step
        bounds); beyond it `solver.integrate.TimeLimitError` (a ValueError) is raised.

    Returns
    -------
    SimulationResult, with `solver.method` the path used.
    """
    if not 0 <= samples <= MAX_SAMPLES:
        raise SolverError(f"`samples` must be in [0, {MAX_SAMPLES}], got {samples}")
    auto = method == "auto"
    if auto:
        if closed_form.applies(scenario):
            method = "closed_form"
        else:
            method = _stepped(scenario)
    start = time.perf_counter()
    mats = [subsystem_matrices(s) for s in scenario.subsystems]
    t_series = np.linspace(0.0, scenario.window, samples) if samples else np.zeros(0)
    if method == "closed_form":
        try:
            segs = closed_form.segments(scenario, mats)
        except DefectiveError:
            if not auto:
                raise
            return simulate(scenario, samples, method=_stepped(scenario), time_limit=time_limit)
        values, times = peaks(segs)
        series = sample(segs, t_series) if samples else None
    elif method == "collocation":
        col = collocate(scenario, mats, samples, time_limit=time_limit, traces=auto)
        values, times, series = col.values, col.times, col.series
    elif method == "time_integration":
        res = integrate(scenario, samples, time_limit=time_limit)
        values, times, series = res.values, res.times, res.series
    else:
        raise SolverError(
            f"`method` must be auto, closed_form, collocation or time_integration, got {method!r}"
        )
    wall = time.perf_counter() - start
    return _result(scenario, mats, method, values, times, t_series, series, wall)


def _stepped(scn: Scenario) -> Literal["collocation", "time_integration"]:
    """The path where the closed form does not apply: the collocation where it covers the
    beam, else the time integration."""
    return "collocation" if collocation.covers(scn) else "time_integration"


def base_motions(scenario: Scenario, subsystem: int) -> list[tuple[float, float, ExpSum]]:
    """``(start, length, Y)`` windows of a one-way subsystem's base motion (m) as exponential
    sums: exact where the closed form applies, else fitted to the collocation within
    `solver.collocation.FIT_RTOL` (`solver.collocation.base_motions`)."""
    if closed_form.applies(scenario):
        return closed_form.base_motions(scenario, subsystem)
    return collocation.base_motions(scenario, subsystem)


def _result(
    scn: Scenario,
    mats: list[SubsystemMatrices],
    method: Literal["closed_form", "collocation", "time_integration"],
    values: Real,
    times: Real,
    t_series: Real,
    series: Real | None,
    wall: float,
) -> SimulationResult:
    subs, sub_series = [], []
    for j, (sub, mt) in enumerate(zip(scn.subsystems, mats, strict=True)):
        freqs, ratios = rigid_base_modes(mt)
        base = channels.first(j)
        pk = {
            name: Peak(value=float(values[base + i]), time=float(times[base + i]))
            for i, name in enumerate(QUANTITIES)
        }
        if sub.absorber is None:
            pk.pop("absorber_stroke")
        subs.append(
            SubsystemResult(
                natural_frequencies=freqs, damping_ratios=ratios, peaks=SubsystemPeaks(**pk)
            )
        )
        if series is not None:
            hist = {name: series[base + i].tolist() for i, name in enumerate(QUANTITIES)}
            if sub.absorber is None:
                hist.pop("absorber_stroke")
            sub_series.append(SubsystemSeries(**hist))
    J = len(scn.subsystems)

    def peak(c: int) -> Peak:
        return Peak(value=float(values[c]), time=float(times[c]))

    at = [[channels.station(J, k, q) for q in STATION_QUANTITIES] for k in range(len(scn.stations))]
    stations = [
        StationResult(position=x, deflection=peak(d), acceleration=peak(a))
        for x, (d, a) in zip(scn.stations, at, strict=True)
    ]
    return SimulationResult(
        duration=scn.window,
        beam=BeamResult(
            natural_frequencies=(beam_omegas(scn) / (2 * np.pi)).tolist(),
            midspan_deflection=peak(channels.MIDSPAN),
            stations=stations,
        ),
        subsystems=subs,
        series=None
        if series is None
        else Series(
            time=t_series.tolist(),
            midspan_deflection=series[channels.MIDSPAN].tolist(),
            subsystems=sub_series,
            stations=[
                StationSeries(deflection=series[d].tolist(), acceleration=series[a].tolist())
                for d, a in at
            ],
        ),
        solver=SolverInfo(method=method, modes=scn.modes, wall_time=wall),
    )
