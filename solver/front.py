"""`simulate`: the front door of the solver (the package exports it as `solver.simulate`)."""

from __future__ import annotations

import time
from typing import Literal

import numpy as np

from solver import channels, closed_form, collocation
from solver.channels import STATION_QUANTITIES
from solver.collocation import collocate
from solver.envelope import envelope
from solver.errors import SolverError
from solver.expsum import DefectiveError, ExpSum, Real
from solver.integrate import TimeLimitError, end_time, integrate
from solver.models import (
    AUTO_MODES,
    MAX_SAMPLES,
    QUANTITIES,
    AbsorberResult,
    AbsorberSeries,
    BeamAbsorberResult,
    BeamAbsorberSeries,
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
    unit_of,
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
    if scenario.ranges:
        return _envelope(scenario, samples, method, time_limit)
    if scenario.modes == "auto":
        return _converged(scenario, samples, method, time_limit)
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


def _envelope(
    scn: Scenario, samples: int, method: Method, time_limit: float | None
) -> SimulationResult:
    """A ranged scenario: `solver.envelope.envelope`, each point within what is left of
    `time_limit`."""
    if len(scn.ranges) > 1:
        raise SolverError(
            f"`scenario`: simulate gives the envelope over one range, got "
            f"{', '.join(n for n, _ in scn.ranges)} (a design problem takes several)"
        )
    if samples:
        raise SolverError(
            f"`samples`: a range gives no series (each point of it has its own); ask for "
            f"them at one value of {scn.ranges[0][0]}"
        )
    end = end_time(time_limit)

    def run(point: Scenario) -> SimulationResult:
        left = None if end == float("inf") else end - time.perf_counter()
        if left is not None and left <= 0:
            raise TimeLimitError(f"the envelope took more than `time_limit` ({time_limit} s)")
        return simulate(point, method=method, time_limit=left)

    return envelope(scn, run)


def resolve_modes(scenario: Scenario) -> Scenario:
    """`scenario` with modes "auto" replaced by the count its peaks converge at (as
    `simulate` finds it); an integer count is kept."""
    if scenario.modes != "auto":
        return scenario
    middle = scenario.at({n: (r.min + r.max) / 2 for n, r in scenario.ranges})  # (ranged)
    return scenario.model_copy(update={"modes": simulate(middle).solver.modes})


def _converged(
    scn: Scenario, samples: int, method: Method, time_limit: float | None
) -> SimulationResult:
    """Modes "auto": `AUTO_MODES`, doubled (up to `Scenario.mode_cap`) until no peak changes
    by more than ``modes_rtol`` of itself (with a floor of 1e-9 of the largest peak of its
    unit: a peak that is zero up to rounding has no digits to converge)."""
    start = time.perf_counter()
    end = end_time(time_limit)
    n, cap = AUTO_MODES, scn.mode_cap
    last = None
    change = None
    while True:
        left = None if end == float("inf") else max(end - time.perf_counter(), 1e-3)
        try:
            res = simulate(
                scn.model_copy(update={"modes": n}), samples, method=method, time_limit=left
            )
        except TimeLimitError:
            raise
        except SolverError:
            if last is None:
                raise
            # more modes than the path can take (`solver.modes.MAX_REACH`, the work bounds):
            # the count before, with its change (None: no doubling was possible)
            return _stamped(last, change, start)
        if last is not None:
            change = _change(last, res)
            if change <= scn.modes_rtol or n == cap:
                return _stamped(res, change, start)
        last, n = res, min(2 * n, cap)


def _stamped(res: SimulationResult, change: float | None, start: float) -> SimulationResult:
    """`res` with the last doubling's `change` and the wall time since `start` (s)."""
    info = res.solver.model_copy(
        update={"modes_change": change, "wall_time": time.perf_counter() - start}
    )
    return res.model_copy(update={"solver": info})


def _change(a: SimulationResult, b: SimulationResult) -> float:
    """Largest relative change of a peak from `a` to `b` (see `_converged`)."""
    old = np.array([v for v, _ in _peaks_of(a)])
    pairs = _peaks_of(b)
    new, units = np.array([v for v, _ in pairs]), np.array([u for _, u in pairs])
    floor = np.array([1e-9 * new[units == u].max() for u in units])
    return float((np.abs(new - old) / np.maximum(np.maximum(np.abs(new), floor), 1e-300)).max())


def _peaks_of(r: SimulationResult) -> list[tuple[float, str]]:
    """Every reported peak of `r` with its unit."""
    out = [(r.beam.midspan_deflection.value, "m")]
    for st in r.beam.stations:
        out += [(st.deflection.value, "m"), (st.acceleration.value, unit_of("acceleration"))]
    for sub in r.subsystems:
        for name, peak in sub.peaks:
            if peak is not None:
                out.append((peak.value, unit_of(name)))
        out += [(a.stroke.value, "m") for a in sub.absorbers[1:]]  # (the first: absorber_stroke)
    out += [(ab.stroke.value, "m") for ab in r.beam_absorbers]
    return out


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
    strokes_of = channels.absorber_strokes(scn)
    for j, (sub, mt) in enumerate(zip(scn.subsystems, mats, strict=True)):
        freqs, ratios = rigid_base_modes(mt)
        base = channels.first(j)
        pk = {
            name: Peak(value=float(values[base + i]), time=float(times[base + i]))
            for i, name in enumerate(QUANTITIES)
        }
        if not sub.fitted:
            pk.pop("absorber_stroke")
        subs.append(
            SubsystemResult(
                natural_frequencies=freqs,
                damping_ratios=ratios,
                peaks=SubsystemPeaks(**pk),
                absorbers=[
                    AbsorberResult(stroke=Peak(value=float(values[c]), time=float(times[c])))
                    for c in strokes_of[j]
                ],
            )
        )
        if series is not None:
            hist = {name: series[base + i].tolist() for i, name in enumerate(QUANTITIES)}
            if not sub.fitted:
                hist.pop("absorber_stroke")
            several = len(sub.fitted) > 1
            each = [AbsorberSeries(stroke=series[c].tolist()) for c in strokes_of[j] if several]
            sub_series.append(SubsystemSeries(**hist, absorbers=each))
    J = len(scn.subsystems)

    def peak(c: int) -> Peak:
        return Peak(value=float(values[c]), time=float(times[c]))

    at = [[channels.station(J, k, q) for q in STATION_QUANTITIES] for k in range(len(scn.stations))]
    stations = [
        StationResult(position=x, deflection=peak(d), acceleration=peak(a))
        for x, (d, a) in zip(scn.stations, at, strict=True)
    ]
    strokes = [
        channels.beam_absorber(J, len(scn.stations), i) for i in range(len(scn.beam_absorbers))
    ]
    return SimulationResult(
        duration=scn.window,
        beam=BeamResult(
            natural_frequencies=(beam_omegas(scn) / (2 * np.pi)).tolist(),
            midspan_deflection=peak(channels.MIDSPAN),
            stations=stations,
        ),
        subsystems=subs,
        beam_absorbers=[
            BeamAbsorberResult(position=ab.position, stroke=peak(c))
            for ab, c in zip(scn.beam_absorbers, strokes, strict=True)
        ],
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
            beam_absorbers=[BeamAbsorberSeries(stroke=series[c].tolist()) for c in strokes],
        ),
        solver=SolverInfo(method=method, modes=scn.mode_count, wall_time=wall),
    )
