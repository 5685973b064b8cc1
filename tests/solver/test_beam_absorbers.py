"""Tuned mass dampers on the beam itself (`Scenario.beam_absorbers`).

A beam absorber is a mass on a spring and damper that acts on the beam whatever the
scenario's coupling: the same equations as a subsystem without absorber coupled both ways, so
its stroke must equal such a subsystem's relative displacement, bit for bit in the physics
(a reference built from the two-way path, checked itself against the time integration). With
one-way subsystems beside it the closed form couples the beam absorbers to the beam and
cascades the subsystems on their base motion: checked against the time integration of the
same equations, every peak to 1e-6.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from pydantic import ValidationError

from solver import Scenario, simulate
from tests.solver.scenarios import case
from tests.solver.test_random_scenarios import assert_same_peaks

TMD = {"position": 4.0, "mass": 2.0, "stiffness": 600.0, "damping": 8.0}


def with_tmds(scn: Scenario, *tmds: dict[str, Any]) -> Scenario:
    return Scenario.model_validate({**scn.model_dump(), "beam_absorbers": list(tmds)})


@pytest.mark.parametrize("load_model", ["moving_force", "linear_inertia"])
def test_a_beam_absorber_is_a_two_way_mount(load_model: str) -> None:
    """The beam alone with an absorber on it, against the same mass on its spring as a
    subsystem coupled both ways: the stroke is that subsystem's relative displacement."""
    bare = case(load_model, 0.02, 3, "fixed", False, "two_way").model_copy(
        update={"subsystems": [], "stations": [2.0, 6.5]}
    )
    tmd = with_tmds(bare, TMD)
    mount = {k: TMD[k] for k in ("position", "mass", "stiffness", "damping")}
    as_sub = Scenario.model_validate({**bare.model_dump(), "subsystems": [mount]})
    a, b = simulate(tmd), simulate(as_sub)
    assert a.solver.method == b.solver.method == "closed_form"
    stroke = a.beam_absorbers[0].stroke
    want = b.subsystems[0].peaks.relative_displacement
    assert stroke.value == pytest.approx(want.value, rel=1e-12)
    assert stroke.time == pytest.approx(want.time, abs=1e-9)
    assert a.beam.midspan_deflection.value == pytest.approx(
        b.beam.midspan_deflection.value, rel=1e-12
    )
    for sa, sb in zip(a.beam.stations, b.beam.stations, strict=True):
        assert sa.acceleration.value == pytest.approx(sb.acceleration.value, rel=1e-12)
    # (and the absorber acts at all: the beam alone moves otherwise)
    alone = simulate(bare).beam.midspan_deflection.value
    assert abs(a.beam.midspan_deflection.value / alone - 1.0) > 1e-3


@pytest.mark.parametrize(
    ("coupling", "mount"), [("one_way", "fixed"), ("one_way", "riding"), ("two_way", "fixed")]
)
def test_beam_absorbers_beside_subsystems_against_time_integration(
    coupling: str, mount: str
) -> None:
    scn = case("linear_inertia", 0.02, 1, mount, True, coupling)
    scn = with_tmds(scn.model_copy(update={"stations": [3.0]}), TMD, {**TMD, "position": 7.5})
    fast, ref = simulate(scn, samples=7), simulate(scn, method="time_integration", samples=7)
    assert fast.solver.method == "closed_form" and ref.solver.method == "time_integration"
    assert_same_peaks(fast, ref, 1e-15)
    for a, b in zip(fast.beam_absorbers, ref.beam_absorbers, strict=True):
        assert a.position == b.position
        assert a.stroke.value == pytest.approx(b.stroke.value, rel=1e-6)
    assert fast.series is not None and ref.series is not None
    got = np.array([s.stroke for s in fast.series.beam_absorbers])
    want = np.array([s.stroke for s in ref.series.beam_absorbers])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6 * np.abs(want).max())


def test_beam_absorbers_under_moving_mass_take_the_time_integration() -> None:
    scn = with_tmds(case("moving_mass", 0.02, 1, "fixed", False, "one_way"), TMD)
    res = simulate(scn)
    assert res.solver.method == "time_integration"
    assert res.beam_absorbers[0].stroke.value > 0.0


def test_a_beam_absorber_off_the_beam_names_the_field() -> None:
    with pytest.raises(ValidationError) as err:
        with_tmds(
            case("moving_force", 0.0, 1, "fixed", False, "one_way"), {**TMD, "position": 11.0}
        )
    first = err.value.errors()[0]
    assert first["loc"] == ("beam_absorbers",)
    assert "beam_absorbers[0].position: 11.0 m is outside the beam" in first["msg"]
