"""Beam outputs at stations, and scenarios without subsystems."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from pydantic import ValidationError

from solver import Scenario, simulate
from solver.channels import STATION_QUANTITIES, station
from solver.errors import SolverError
from solver.integrate import integrate
from tests.solver.moving_mass_cases import moving_mass_scenario
from tests.solver.test_structures import random_structure


def _with_stations(scn: Scenario, stations: list[float]) -> Scenario:
    return Scenario.model_validate({**scn.model_dump(), "stations": stations})


@pytest.mark.parametrize("seed", [2, 7])
def test_station_peaks_against_time_integration(seed: int) -> None:
    """Deflection and acceleration peaks and their times at random stations (one on a
    support) against a time integration at rtol 1e-12: accelerations weigh the highest
    mode by omega^2, so the default 1e-10 leaves them 1e-6 off."""
    base = random_structure(seed)
    rng = np.random.default_rng(seed)
    length = base.beam.length
    scn = _with_stations(base, [float(x) for x in rng.uniform(0, length, 3)] + [length])
    fast = simulate(scn)
    assert fast.solver.method == "closed_form"
    ref = integrate(scn, rtol=1e-12, atol_scale=1e-14)
    J = len(scn.subsystems)
    for k, got in enumerate(fast.beam.stations):
        assert got.position == scn.stations[k]
        for q in STATION_QUANTITIES:
            c = station(J, k, q)
            peak = getattr(got, q)
            assert peak.value == pytest.approx(ref.values[c], rel=1e-6, abs=1e-12), (k, q)
            if ref.values[c] > 1e-9:
                # (a peak's time is flat to first order: 1e-4 of the window)
                assert peak.time == pytest.approx(ref.times[c], abs=1e-4 * scn.window)


def test_a_station_at_midspan_is_the_midspan_deflection() -> None:
    scn = random_structure(0)
    res = simulate(_with_stations(scn, [scn.beam.midspan, 0.0]), samples=64)
    mid, end = res.beam.stations
    assert mid.deflection == res.beam.midspan_deflection
    assert res.series is not None
    mid_series = np.array(res.series.midspan_deflection)
    np.testing.assert_allclose(
        res.series.stations[0].deflection, mid_series, rtol=0, atol=1e-12 * np.abs(mid_series).max()
    )
    # without the stations: the same peaks (to roundoff: the time grid follows the outputs)
    alone = simulate(scn, samples=64)
    assert alone.beam.midspan_deflection.value == pytest.approx(mid.deflection.value, rel=1e-12)
    for a, b in zip(alone.subsystems, res.subsystems, strict=True):
        for name, peak in a.peaks:
            if peak is not None:
                assert peak.value == pytest.approx(getattr(b.peaks, name).value, rel=1e-12)
    if scn.beam.supports[0] != "free":
        assert end.deflection.value < 1e-15 and end.acceleration.value < 1e-9


def test_station_series_differentiate_to_the_acceleration() -> None:
    """The sampled acceleration is the second time derivative of the sampled deflection."""
    scn = _with_stations(random_structure(3).model_copy(update={"duration": None}), [2.0])
    res = simulate(scn, samples=20_001)
    assert res.series is not None
    t = np.array(res.series.time)
    u = np.array(res.series.stations[0].deflection)
    a = np.array(res.series.stations[0].acceleration)
    second = np.gradient(np.gradient(u, t), t)
    inner = slice(50, -50)
    scale = np.abs(a).max()
    assert np.abs(second[inner] - a[inner]).max() < 2e-2 * scale


def test_the_beam_alone() -> None:
    """`subsystems` may be empty or left out: the beam's own results."""
    body = random_structure(2).model_dump(mode="json")
    body["subsystems"] = []
    body["stations"] = [1.0]
    res = simulate(Scenario.model_validate(body), samples=10)
    assert res.subsystems == []
    assert res.series is not None and res.series.subsystems == []
    del body["subsystems"]
    again = simulate(Scenario.model_validate(body), samples=10)
    assert again.beam == res.beam


def test_the_beam_alone_under_moving_mass() -> None:
    """The collocation takes a scenario without subsystems."""
    body: dict[str, Any] = random_structure(0).model_dump(mode="json")
    body["beam"].update(spans=None, supports=["pinned", "pinned"])
    body.update(subsystems=[], load_model="moving_mass")
    res = simulate(Scenario.model_validate(body))
    ref = simulate(Scenario.model_validate(body), method="time_integration")
    assert res.solver.method == "collocation"
    assert res.beam.midspan_deflection.value == pytest.approx(
        ref.beam.midspan_deflection.value, rel=1e-6
    )


@pytest.mark.parametrize(
    ("stations", "words"),
    [([1.0, -0.5], "stations[1]: -0.5 m is outside"), ([1e9], "stations[0]"),
     (["a"], "valid number"), ([float("nan")], "finite"), ([1.0] * 65, "at most 64")],
)  # fmt: skip
def test_bad_stations_name_the_field(stations: list[Any], words: str) -> None:
    body = random_structure(0).model_dump(mode="json")
    body["stations"] = stations
    with pytest.raises(ValidationError) as err:
        Scenario.model_validate(body)
    first = err.value.errors()[0]
    assert first["loc"][0] == "stations"
    assert words in f"{first['loc']} {first['msg']}".replace("'", "") or words in first["msg"]


@pytest.mark.parametrize("seed", [0, 3])
def test_station_peaks_under_moving_mass_against_time_integration(seed: int) -> None:
    """The collocation's stations (accelerations from the equations of motion at each step
    end and refined peak) against a time integration at rtol 1e-12."""
    base = moving_mass_scenario(seed)
    length = base.beam.length
    scn = _with_stations(base, [0.3 * length, 0.5 * length])
    fast = simulate(scn)
    assert fast.solver.method == "collocation"
    ref = integrate(scn, rtol=1e-12, atol_scale=1e-14)
    J = len(scn.subsystems)
    for k, got in enumerate(fast.beam.stations):
        for q in STATION_QUANTITIES:
            value = getattr(got, q).value
            assert value == pytest.approx(ref.values[station(J, k, q)], rel=1e-6), (k, q)


def test_the_beam_alone_at_extreme_magnitudes_is_refused_or_answered() -> None:
    """Found by the fuzz: no subsystems, two-way, every input near 1e16-1e30. A load that
    crosses in 0.04 s but enters at 3e16 s cannot be resolved in time (the crossing is below
    a double's resolution there): refused, naming the load; entering at 0 it is answered
    (under the moving mass too, or refused by the collocation's bounds), never a crash."""
    body: dict[str, Any] = {
        "beam": {"cross_section_area": 5.0566617139281224e16,
                 "youngs_modulus": 5.4009348166246256e29, "density": 3.737016012483885e16,
                 "length": 3.656870170574747e16, "second_moment_of_area": 2.2959098411320024e29},
        "loads": [{"entry_time": 3.1439510991925036e16, "mass": 2.6353103458677652e29,
                   "speed": 9.711649318974552e29}],
        "coupling": "two_way", "load_model": "moving_force",
    }  # fmt: skip
    with pytest.raises(ValidationError, match=r"loads\[0\]: its crossing of the beam") as err:
        Scenario.model_validate(body)
    assert err.value.errors()[0]["loc"] == ("loads",)
    body["loads"][0]["entry_time"] = 0.0
    res = simulate(Scenario.model_validate(body), samples=600)
    assert res.series is not None and np.isfinite(res.series.midspan_deflection).all()
    try:  # the moving mass: answered, or refused by the collocation's bounds (a 422)
        mass = simulate(Scenario.model_validate({**body, "load_model": "moving_mass"}))
    except SolverError as exc:
        assert "`duration`" in str(exc)
    else:
        assert mass.solver.method == "collocation"
        assert np.isfinite(mass.beam.midspan_deflection.value)
