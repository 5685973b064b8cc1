"""Several absorbers on one subsystem (`subsystems[j].absorbers`)."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from optim import DesignProblem
from service.fields import field_errors
from solver import Scenario, batch_peaks, simulate
from solver.errors import SolverError
from tests.solver.scenarios import BEAM, ONE_LOAD, THREE_LOADS

THREE = [
    {"mass": 0.3, "stiffness": 95.0, "damping": 1.2},
    {"mass": 0.2, "stiffness": 40.0, "damping": 0.5},
    {"mass": 0.1, "stiffness": 160.0, "damping": 0.3},
]


def _scenario(absorbers: object, coupling: str = "one_way", **where: object) -> Scenario:
    sub = {"mass": 3.0, "stiffness": 3000.0, "damping": 4.0, **(where or {"position": 6.0})}
    sub.update(absorbers if isinstance(absorbers, dict) else {"absorbers": absorbers})
    return Scenario.model_validate(
        {
            "beam": BEAM.model_copy(update={"damping_ratio": 0.02}).model_dump(),
            "loads": [ld.model_dump() for ld in THREE_LOADS],
            "load_model": "linear_inertia",
            "coupling": coupling,
            "subsystems": [sub],
            "modes": 4,
            "duration": 4.5,
        }
    )


def _peaks(res: object) -> np.ndarray:
    sub = res.subsystems[0]  # type: ignore[attr-defined]
    return np.array([pk.value for _, pk in sub.peaks] + [a.stroke.value for a in sub.absorbers])


@pytest.mark.parametrize(
    "coupling, where",
    [("one_way", {"position": 6.0}), ("two_way", {"position": 6.0}), ("one_way", {"on_load": 1})],
)
def test_three_absorbers_meet_the_time_integration(coupling: str, where: dict[str, object]) -> None:
    """Closed form against scipy's integration of the same equations, every peak and each
    absorber's stroke to 1e-6 (measured 6e-11)."""
    scn = _scenario(THREE, coupling, **where)
    fast = simulate(scn)
    assert fast.solver.method == "closed_form"
    assert len(fast.subsystems[0].absorbers) == 3
    ref = simulate(scn, method="time_integration")
    np.testing.assert_allclose(_peaks(fast), _peaks(ref), rtol=1e-6)
    sub = fast.subsystems[0]
    assert sub.peaks.absorber_stroke == sub.absorbers[0].stroke
    assert len(sub.natural_frequencies) == 4  # the subsystem's and each absorber's


@pytest.mark.parametrize("coupling", ["one_way", "two_way"])
def test_two_halves_act_as_one_absorber(coupling: str) -> None:
    """Two identical absorbers of half the mass, stiffness and damping move together: the
    subsystem answers as with the whole absorber, and each stroke is the whole one's
    (an exact identity; 1e-9)."""
    one = {"mass": 0.4, "stiffness": 120.0, "damping": 1.5}
    half = {k: v / 2 for k, v in one.items()}
    whole = simulate(_scenario({"absorber": one}, coupling))
    halves = simulate(_scenario([half, half], coupling))
    w, h = _peaks(whole), _peaks(halves)
    np.testing.assert_allclose(h[: w.size], w, rtol=1e-9)
    np.testing.assert_allclose(h[w.size :], w[-1], rtol=1e-9)  # the second stroke: the same


def test_converged_modes_weigh_every_absorber() -> None:
    """`modes: "auto"` compares every reported peak between doublings, each stroke too."""
    from solver.front import _peaks_of

    res = simulate(_scenario(THREE))
    strokes = [a.stroke.value for a in res.subsystems[0].absorbers]
    assert len(strokes) == 3 and set(strokes) <= {v for v, _ in _peaks_of(res)}


def test_the_series_carry_every_absorber() -> None:
    """With several absorbers each one's sampled stroke (the first is `absorber_stroke`'s),
    bounded by its peak; with one, none past `absorber_stroke` (v1's series)."""
    res = simulate(_scenario(THREE), samples=33)
    assert res.series is not None
    sub = res.series.subsystems[0]
    assert [len(a.stroke) for a in sub.absorbers] == [33, 33, 33]
    assert sub.absorbers[0].stroke == sub.absorber_stroke
    for a, peak in zip(sub.absorbers, res.subsystems[0].absorbers, strict=True):
        assert max(abs(x) for x in a.stroke) <= peak.stroke.value * (1 + 1e-12)
    one = simulate(_scenario([THREE[0]]), samples=33)
    assert one.series is not None and one.series.subsystems[0].absorbers == []


def test_a_list_of_one_is_the_absorber() -> None:
    listed, single = _scenario([THREE[0]]), _scenario({"absorber": THREE[0]})
    assert listed == single and listed.subsystems[0].absorbers is None
    assert _scenario([]).subsystems[0].absorber is None


def test_both_spellings_are_a_422_naming_the_list() -> None:
    with pytest.raises(ValidationError) as err:
        _scenario({"absorber": THREE[0], "absorbers": THREE[:2]})
    (e,) = field_errors(err.value)
    assert e["loc"] == ["subsystems", 0, "absorbers"]
    assert "not both" in e["msg"]


def _moving_mass(scn: Scenario) -> Scenario:
    return scn.model_copy(update={"load_model": "moving_mass", "loads": ONE_LOAD, "duration": 3.0})


def test_the_collocation_takes_several_absorbers() -> None:
    """Under moving_mass the collocation (its subsystem slots widened to six states) meets
    the time integration of the same equations (a riding cab), every peak and stroke to
    1e-6; coupled both ways, two identical halves meet the whole absorber to 1e-6 (the
    collocation's tolerance: its step differs with the slots)."""
    scn = _moving_mass(_scenario(THREE[:2], "one_way", on_load=0))
    fast = simulate(scn)
    assert fast.solver.method == "collocation"
    np.testing.assert_allclose(
        _peaks(fast), _peaks(simulate(scn, method="time_integration")), rtol=1e-6
    )
    one = {"mass": 0.4, "stiffness": 120.0, "damping": 1.5}
    half = {k: v / 2 for k, v in one.items()}
    whole = simulate(_moving_mass(_scenario({"absorber": one}, "two_way")))
    halves = simulate(_moving_mass(_scenario([half, half], "two_way")))
    assert halves.solver.method == "collocation"
    w, h = _peaks(whole), _peaks(halves)
    np.testing.assert_allclose(h[: w.size], w, rtol=1e-6)
    np.testing.assert_allclose(h[w.size :], w[-1], rtol=1e-6)


def test_tuning_the_subsystem_that_carries_several_is_refused() -> None:
    scn = _scenario(THREE)
    with pytest.raises(SolverError, match="several absorbers"):
        batch_peaks(scn, np.array([[0.3, 90.0, 1.0]]))
    body = {
        "scenarios": [scn.model_dump(mode="json")],
        "bounds": {"mass": [0.1, 1.0], "stiffness": [10.0, 500.0], "damping": [0.0, 5.0]},
    }
    with pytest.raises(ValidationError, match=r"scenarios\[0\]\.subsystems\[0\]\.absorbers"):
        DesignProblem.model_validate(body)
    body["scenarios"][0]["subsystems"] = []  # (the default subsystem 0 is checked too)
    with pytest.raises(ValidationError, match=r"scenarios\[0\] has 0 subsystems"):
        DesignProblem.model_validate(body)


def test_an_envelope_reports_every_stroke() -> None:
    scn = _scenario(THREE)
    body = scn.model_dump(mode="json")
    body["loads"][0]["speed"] = {"min": 3.0, "max": 6.0}
    res = simulate(Scenario.model_validate(body))
    assert res.envelope is not None
    assert {f"subsystems[0].absorbers[{i}].stroke" for i in range(3)} <= set(res.envelope.peaks)
    assert all(a.stroke.at is not None for a in res.subsystems[0].absorbers)
