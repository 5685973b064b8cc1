"""The contract's models: names, defaults, and rejection of bad input naming the field."""

from __future__ import annotations

import copy
import json
from typing import Any

import pytest
from pydantic import ValidationError

from service.fields import field_errors
from solver import Scenario, simulate
from tests.conftest import ROOT

CONTRACT = json.loads((ROOT / "examples" / "parametric_10m.json").read_text())


def test_contract_round_trip() -> None:
    scn = Scenario.model_validate(CONTRACT)
    dumped = scn.model_dump(mode="json")
    # v1.1 adds the beam's layout, imported modes, stations, the modes' tolerance and the
    # static correction, with defaults that keep the v1 meaning
    assert dumped.pop("modal_model") is None
    assert dumped.pop("beam_absorbers") == []
    assert dumped["beam"].pop("supports") == ["pinned", "pinned"]
    assert dumped["beam"].pop("spans") is None
    assert dumped.pop("stations") == []
    assert dumped.pop("modes_rtol") == 1e-6
    assert dumped.pop("static_correction") is False
    assert dumped["subsystems"][0].pop("absorbers") is None
    assert dumped == CONTRACT


def test_defaults() -> None:
    body = copy.deepcopy(CONTRACT)
    for key in ("load_model", "coupling", "duration", "modes", "gravity"):
        del body[key]
    del body["beam"]["damping_ratio"]
    del body["loads"][0]["entry_time"]
    scn = Scenario.model_validate(body)
    assert (scn.load_model.value, scn.coupling.value, scn.duration, scn.modes, scn.gravity) == (
        "moving_mass",
        "one_way",
        None,
        20,
        9.81,
    )
    assert scn.window == pytest.approx(20.0 / 4.0)


def test_the_default_load_model_is_the_full_one() -> None:
    """moving_mass by default in Python and in the committed HTTP contract; the paper's
    reproductions name linear_inertia."""
    import yaml

    body = {k: v for k, v in CONTRACT.items() if k != "load_model"}
    scn = Scenario.model_validate(body)
    assert scn.load_model == "moving_mass" and simulate(scn).solver.method == "collocation"
    spec = yaml.safe_load((ROOT / "openapi.yaml").read_text())
    assert spec["components"]["schemas"]["Scenario"]["properties"]["load_model"]["default"] == (
        "moving_mass"
    )
    for name in ("parametric_10m", "parametric_5m", "table3_crane"):
        paper = json.loads((ROOT / "examples" / f"{name}.json").read_text())
        assert paper["load_model"] == "linear_inertia", name


def test_result_contract_names() -> None:
    res = simulate(Scenario.model_validate(CONTRACT), samples=3).model_dump(mode="json")
    assert set(res) == {
        "duration",
        "beam",
        "subsystems",
        "beam_absorbers",
        "series",
        "envelope",
        "solver",
    }
    assert res["envelope"] is None  # (with a range: `solver.models.Envelope`)
    assert set(res["beam"]) == {"natural_frequencies", "midspan_deflection", "stations"}
    sub = res["subsystems"][0]
    assert set(sub) == {"natural_frequencies", "damping_ratios", "peaks", "absorbers"}
    assert sub["absorbers"] == [{"stroke": sub["peaks"]["absorber_stroke"]}]  # v1.1: each one
    assert set(sub["peaks"]) == {
        "displacement",
        "velocity",
        "acceleration",
        "relative_displacement",
        "absorber_stroke",
        "beam_deflection",
    }
    assert set(sub["peaks"]["displacement"]) == {"value", "time", "at"}
    assert set(res["series"]) == {
        "time",
        "midspan_deflection",
        "subsystems",
        "stations",
        "beam_absorbers",
    }
    assert len(res["series"]["time"]) == 3
    assert set(res["solver"]) == {"method", "modes", "wall_time", "modes_change"}


def test_no_absorber_has_no_stroke() -> None:
    body = copy.deepcopy(CONTRACT)
    body["subsystems"][0]["absorber"] = None
    res = simulate(Scenario.model_validate(body), samples=2)
    assert res.subsystems[0].peaks.absorber_stroke is None
    assert res.series is not None and res.series.subsystems[0].absorber_stroke is None


def _with(path: tuple[Any, ...], value: Any) -> dict[str, Any]:
    body = copy.deepcopy(CONTRACT)
    node = body
    for p in path[:-1]:
        node = node[p]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return body


class _Delete:
    """Marks a field to leave out (a stable repr: pytest-xdist's workers must collect the
    same test ids)."""

    def __repr__(self) -> str:
        return "DELETE"


_DELETE = _Delete()

INVALID = [
    (("beam", "length"), 0.0, ("beam", "length"), "greater than 0"),
    (("beam", "length"), 5e-324, ("beam", "length"), "between 1e-30 and 1e[+]30"),
    (("beam", "density"), 1e40, ("beam", "density"), "between 1e-30 and 1e[+]30"),
    (("beam", "youngs_modulus"), -1.0, ("beam", "youngs_modulus"), "greater than 0"),
    (("beam", "density"), float("nan"), ("beam", "density"), "finite"),
    (("beam", "second_moment_of_area"), float("inf"), ("beam", "second_moment_of_area"), "finite"),
    (("beam", "cross_section_area"), "big", ("beam", "cross_section_area"), "number"),
    (("beam", "damping_ratio"), 1.0, ("beam", "damping_ratio"), "less than 1"),
    (("beam", "damping_ratio"), -0.1, ("beam", "damping_ratio"), "greater than or equal"),
    (("beam", "colour"), "red", ("beam", "colour"), "Extra inputs"),
    (("loads",), [], ("loads",), "at least 1"),
    (("loads", 0, "speed"), 0.0, ("loads", 0, "speed"), "greater than 0"),
    (("loads", 0, "mass"), -5.0, ("loads", 0, "mass"), "greater than 0"),
    (("loads", 0, "entry_time"), -1.0, ("loads", 0, "entry_time"), "greater than or equal"),
    (("subsystems", 0, "position"), 25.0, ("subsystems",), r"subsystems\[0\].position"),
    (("subsystems", 0, "position"), _DELETE, ("subsystems", 0), "exactly one"),
    (("subsystems", 0, "on_load"), 0, ("subsystems", 0), "exactly one"),
    (("subsystems", 0, "damping"), -1.0, ("subsystems", 0, "damping"), "greater than or equal"),
    (("subsystems", 0, "absorber", "mass"), 0.0, ("subsystems", 0, "absorber", "mass"), "greater"),
    (("load_model",), "rigid", ("load_model",), "moving_force"),
    (("coupling",), "both", ("coupling",), "one_way"),
    (("modes",), 0, ("modes",), "an integer from 1 to 500"),
    (("modes",), 501, ("modes",), "an integer from 1 to 500"),
    (("modes",), 2.5, ("modes",), "integer"),
    (("modes",), "many", ("modes",), "or \"auto\"; got 'many'"),
    (("duration",), 0.0, ("duration",), "greater than 0"),
    (("duration",), 1e5, ("duration",), "less than or equal"),
    (("gravity",), 0.0, ("gravity",), "greater than 0"),
    (("subsystems", 0, "on_load"), False, ("subsystems", 0, "on_load"), "valid integer"),
    (("modes",), True, ("modes",), "got True"),
    (("beam", "length"), True, ("beam", "length"), "valid number"),  # numbers are numbers
    (("loads", 0, "mass"), "10000", ("loads", 0, "mass"), "valid number"),
    (("beam", "damping_ratio"), False, ("beam", "damping_ratio"), "valid number"),
    (("duration",), "5", ("duration",), "valid number"),
    (("loads", 0, "speed"), 1e-4, ("duration",), "last load leaves"),
    (("modes",), 500, ("modes",), "mode-seconds"),
]


@pytest.mark.parametrize(("path", "value", "loc", "match"), INVALID, ids=lambda x: str(x))
def test_invalid_scenario_names_field(
    path: tuple[Any, ...], value: Any, loc: tuple[Any, ...], match: str
) -> None:
    body = _with(path, value)
    if path == ("modes",) and value == 500:
        body["duration"] = 1000.0
    with pytest.raises(ValidationError, match=match) as info:
        Scenario.model_validate(body)
    locs = [tuple(e["loc"]) for e in field_errors(info.value)]
    assert loc in locs


def test_riding_index_checked() -> None:
    body = _with(("subsystems", 0, "position"), _DELETE)
    body["subsystems"][0]["on_load"] = 3
    with pytest.raises(ValidationError, match=r"subsystems\[0\].on_load: 3"):
        Scenario.model_validate(body)


def test_samples_bounded() -> None:
    scn = Scenario.model_validate(CONTRACT)
    with pytest.raises(ValueError, match="`samples`"):
        simulate(scn, samples=10**7)
    with pytest.raises(ValueError, match="`samples`"):
        simulate(scn, samples=-1)


def test_time_integration_work_is_bounded() -> None:
    body = copy.deepcopy(CONTRACT)
    body["load_model"] = "moving_mass"
    body["modes"] = 400
    scn = Scenario.model_validate(body)
    with pytest.raises(ValueError, match="`modes`: time integration would need"):
        simulate(scn, method="time_integration")


def test_unvalidated_copy_updates_take_effect() -> None:
    """`model_copy(update=...)` does not validate: a plain string must still select the model."""
    scn = Scenario.model_validate(CONTRACT)
    for model in ("moving_force", "linear_inertia"):
        copied = simulate(scn.model_copy(update={"load_model": model}))
        validated = simulate(Scenario.model_validate({**CONTRACT, "load_model": model}))
        assert copied.beam.midspan_deflection == validated.beam.midspan_deflection
    forced = simulate(Scenario.model_validate({**CONTRACT, "load_model": "moving_force"}))
    inertia = simulate(Scenario.model_validate({**CONTRACT, "load_model": "linear_inertia"}))
    assert forced.beam.midspan_deflection.value != inertia.beam.midspan_deflection.value


def test_time_integration_time_limit() -> None:
    from solver.integrate import TimeLimitError

    scn = Scenario.model_validate({**CONTRACT, "load_model": "moving_mass"})
    with pytest.raises(TimeLimitError, match="`modes`: the time integration") as info:
        simulate(scn, method="time_integration", time_limit=0.2)
    assert isinstance(info.value, ValueError)  # refused like every other bound


def test_the_subsystem_model_takes_any_number_of_absorbers() -> None:
    """`solver.dva.state_rows` with two absorbers: each absorber's modes are its own, and the
    quartic of one absorber is the characteristic polynomial of the one-absorber matrix."""
    import numpy as np

    from solver import dva

    m1, k1, c1 = 300.0, 54675.0, 40.5
    one = (30.0, 4270.86, 8.4575)
    two = (5.0, 900.0, 0.0)
    A1 = np.array(dva.state_rows(m1, k1, c1, one), float)
    A2 = np.array(dva.state_rows(m1, k1, c1, one, two), float)
    assert A2.shape == (6, 6)
    np.testing.assert_array_equal(A2[:4, :4][[0, 2, 3]], A1[[0, 2, 3]])  # rows of X, XA_1
    # the X'' row carries both absorbers' springs and dampers
    assert A2[1, 0] == -(k1 + one[1] + two[1]) / m1 and A2[1, 5] == two[2] / m1
    # with nothing attached: the bare subsystem
    np.testing.assert_array_equal(
        np.array(dva.state_rows(m1, k1, c1), float), [[0, 1], [-k1 / m1, -c1 / m1]]
    )
    a3, a2, a1, a0 = dva.characteristic(m1, k1, c1, *one)
    np.testing.assert_allclose(np.poly(A1), [1.0, a3, a2, a1, a0], rtol=1e-12)
    # the acceleration rows are the state form of the assembled M, C, K of the three masses
    M = np.diag([m1, one[0], two[0]])
    K = np.array(
        [[k1 + one[1] + two[1], -one[1], -two[1]], [-one[1], one[1], 0], [-two[1], 0, two[1]]]
    )
    C = np.array(
        [[c1 + one[2] + two[2], -one[2], -two[2]], [-one[2], one[2], 0], [-two[2], 0, two[2]]]
    )
    order = [0, 2, 4]  # positions in the state (X, X', XA_1, XA_1', XA_2, XA_2')
    np.testing.assert_allclose(A2[1::2][:, order], -np.linalg.solve(M, K), rtol=1e-14)
    np.testing.assert_allclose(A2[1::2][:, [1, 3, 5]], -np.linalg.solve(M, C), rtol=1e-14)
