"""Design problems over several absorbers, beam absorbers and station quantities (`tune`)."""

from __future__ import annotations

import copy
import functools
import itertools
import json
import re
from typing import Any

import numpy as np
import pytest
from pydantic import ValidationError

from optim import DesignProblem, optimize, reference
from optim.evaluate import Evaluator, evaluate, place
from service.fields import field_errors
from solver import Scenario, simulate
from tests.conftest import ROOT

#: The cab's absorber and a beam absorber at midspan, both stiffnesses free (a 2-D problem a
#: dense grid covers).
CAB_BOX = {"mass": [10.0, 10.0], "stiffness": [300.0, 10000.0], "damping": [40.0, 40.0]}
TMD_BOX = {"mass": [300.0, 300.0], "stiffness": [1e4, 1e6], "damping": [800.0, 800.0]}


def body(**update: Any) -> dict[str, Any]:
    """The crane cab (6 modes) with a beam absorber at midspan and a station at 20 m, its
    absorber and the beam absorber tuned together."""
    out: dict[str, Any] = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
    scn = out["scenarios"][0]
    scn["modes"] = 6
    scn["beam_absorbers"] = [{"position": 20.0, "mass": 300.0, "stiffness": 1e5, "damping": 800.0}]
    scn["stations"] = [20.0]
    out["tune"] = [{"subsystem": 0}, {"beam_absorber": 0}]
    out["bounds"] = [CAB_BOX, TMD_BOX]
    out.update(update)
    return out


def problem(**update: Any) -> DesignProblem:
    return DesignProblem.model_validate(body(**update))


@functools.cache
def _grid() -> float:
    return reference.grid_optimum(problem(), points=30)


def test_auto_tunes_two_absorbers_at_once_to_the_dense_grid() -> None:
    """The issue's target: `auto` tuning the cab's absorber and a beam absorber together ends
    within 0.1 % of the dense-grid optimum (30 x 30, its best points polished), and below
    both the bare structure and the Den Hartog tunings."""
    res = optimize(problem())
    best = _grid()
    assert res.status.value == "converged", res.message
    assert res.objective <= best * (1 + 1e-3)
    assert res.objective < res.baselines.den_hartog < res.baselines.no_absorber
    assert len(res.absorbers) == 2 and res.absorber == res.absorbers[0]
    # the result is what a simulation of the returned absorbers reports
    scn = body()["scenarios"][0]
    scn["subsystems"][0]["absorber"] = res.absorbers[0].model_dump()
    scn["beam_absorbers"][0].update(res.absorbers[1].model_dump())
    sim = simulate(Scenario.model_validate(scn))
    assert res.objective == pytest.approx(
        sim.subsystems[0].peaks.relative_displacement.value, rel=1e-12
    )
    stroke = max(sim.subsystems[0].peaks.absorber_stroke.value, sim.beam_absorbers[0].stroke.value)
    assert res.absorber_stroke == pytest.approx(stroke, rel=1e-12)


def _free(**update: Any) -> DesignProblem:
    """Two absorbers on the cab, every parameter free (6 variables), a short budget."""
    b = body(**update)
    b["tune"] = [{"subsystem": 0, "absorber": 0}, {"subsystem": 0, "absorber": 1}]
    box = {"mass": [2.0, 8.0], "stiffness": [200.0, 20000.0], "damping": [5.0, 500.0]}
    b["bounds"] = box
    return DesignProblem.model_validate(b)


@pytest.mark.parametrize("method", ["ipopt", "slp", "optuna", "auto"])
def test_every_method_takes_three_variables_per_absorber(method: str) -> None:
    """Six free variables: each method ends feasible, better than the bare cab, never worse
    than Den Hartog's tuning it starts from (the gradient-based ones), and its design's values
    are its own simulation's."""
    budget = 400 if method == "optuna" else 1500  # (TPE's own cost grows with its trials)
    p = _free(method=method, max_total_absorber_mass=10.0, max_evaluations=budget)
    res = optimize(p)
    assert res.method == method
    assert res.feasible, res.message
    design = tuple(x for a in res.absorbers for x in (a.mass, a.stiffness, a.damping))
    assert sum(a.mass for a in res.absorbers) <= 10.0 * (1 + 1e-9)
    assert res.objective == pytest.approx(evaluate(p, design).objective, rel=1e-12)
    assert res.objective < 0.6 * res.baselines.no_absorber
    if method != "optuna":
        assert res.objective <= res.baselines.den_hartog * (1 + 1e-9)


def test_pareto_is_total_mass_against_objective() -> None:
    res = optimize(_free(method="pareto", max_evaluations=4000))
    front = res.front
    assert front is not None and len(front) >= 3
    masses = [p.total_mass for p in front]
    objectives = [p.objective for p in front]
    assert all(m is not None for m in masses)
    assert masses == sorted(masses)  # type: ignore[type-var]
    assert all(b < a for a, b in itertools.pairwise(objectives))
    for p in front:
        assert p.absorbers is not None and len(p.absorbers) == 2
        assert p.total_mass == pytest.approx(sum(a.mass for a in p.absorbers), rel=1e-12)


def test_a_station_objective_and_a_station_limit() -> None:
    """The beam's acceleration at the station as the objective falls below the bare beam's;
    a station acceleration limit between that optimum and the cab optimum's acceleration
    binds and holds."""
    free = optimize(problem(objective={"station": 0, "quantity": "acceleration"}, method="ipopt"))
    assert free.feasible and free.objective < 0.9 * free.baselines.no_absorber
    assert free.scenarios[0].station_acceleration is None  # reported only with the limit
    # near the cab's optimum (`test_auto_tunes_two_absorbers_at_once_to_the_dense_grid`)
    cab = (10.0, 1499.4, 40.0, 300.0, 63226.0, 800.0)
    at_cab = evaluate(problem(max_station_acceleration=1.0), cab).scenarios[0]
    assert at_cab.station_acceleration is not None
    limit = 0.5 * (at_cab.station_acceleration + free.objective)
    res = optimize(problem(method="ipopt", max_station_acceleration=limit))
    assert res.feasible, res.message
    value = res.scenarios[0].station_acceleration
    assert value is not None and limit * (1 - 1e-3) <= value <= limit * (1 + 1e-9)
    assert res.objective > at_cab.objective  # the limit costs the cab


def test_the_v1_problem_spelled_with_tune_is_the_same_problem() -> None:
    """`tune` naming the v1 absorber with a slack mass limit takes the general path (every
    design simulated); it gives v1's values to 1e-12 (the batch and the casadi twin's path)."""
    v1 = DesignProblem.model_validate(
        json.loads((ROOT / "examples" / "crane_cab.json").read_text())
    )
    general = v1.model_copy(update={"tune": v1.tuned, "max_total_absorber_mass": 1e6})
    assert not v1.general and general.general
    for design in [(10.0, 3000.0, 40.0), (25.0, 9000.0, 400.0)]:
        a, b = evaluate(v1, design), evaluate(general, design)
        assert b.objective == pytest.approx(a.objective, rel=1e-12)
        assert b.stroke == pytest.approx(a.stroke, rel=1e-12)
    # and the general screen (each design simulated) is the batched screen within 1e-6
    designs = np.array([[10.0, 3000.0, 40.0], [25.0, 9000.0, 400.0]])
    o1, _ = Evaluator(v1).screen(designs)
    o2, _ = Evaluator(general).screen(designs)
    np.testing.assert_allclose(o2, o1, rtol=1e-6)


def test_placing_a_design_sets_each_tuned_absorber_and_adds_new_ones() -> None:
    p = _free()
    scn = place(p, 0, (3.0, 1000.0, 10.0, 4.0, 2000.0, 20.0))
    fitted = scn.subsystems[0].fitted
    assert [(a.mass, a.stiffness, a.damping) for a in fitted] == [
        (3.0, 1000.0, 10.0),
        (4.0, 2000.0, 20.0),
    ]
    assert scn.beam_absorbers == p.scenarios[0].beam_absorbers  # not tuned: as given
    bare = place(problem(), 0, None)
    assert bare.subsystems[0].fitted == [] and bare.beam_absorbers == []


def _errors(update: dict[str, Any], scenario: dict[str, Any] | None = None) -> list[Any]:
    b = body(**update)
    if scenario:
        b["scenarios"][0].update(scenario)
    with pytest.raises(ValidationError) as info:
        DesignProblem.model_validate(b)
    return field_errors(info.value)


@pytest.mark.parametrize(
    ("update", "scenario", "loc", "match"),
    [
        ({"tune": [{"subsystem": 3}]}, None, ["tune"], r"tune\[0\]: scenarios\[0\] has 1 sub"),
        ({"tune": [{"beam_absorber": 1}]}, None, ["tune"], "1 beam absorbers; no index 1"),
        ({"tune": [{"subsystem": 0, "absorber": 2}]}, None, ["tune"], "next indices 0"),
        ({"tune": [{"subsystem": 0}, {"subsystem": 0}]}, None, ["tune"], "repeats"),
        ({"tune": [{"subsystem": 0, "colour": 1}]}, None, ["tune", 0, "colour"], "Extra"),
        ({"tune": [{"beam_absorber": -1}]}, None, ["tune", 0, "beam_absorber"], "greater"),
        ({"bounds": [CAB_BOX]}, None, ["bounds"], "1 boxes for 2 tuned absorbers"),
        (
            {"bounds": [CAB_BOX, {**TMD_BOX, "mass": [5.0, 1.0]}]},
            None,
            ["bounds", 1, "mass"],
            "exceeds",
        ),
        (
            {"objective": {"station": 2, "quantity": "acceleration"}},
            None,
            ["objective"],
            "no index 2",
        ),
        (
            {"objective": {"station": 0, "quantity": "jerk"}},
            None,
            ["objective", "quantity"],
            "deflection",
        ),
        (
            {"max_station_acceleration": 1.0},
            {"stations": []},
            ["max_station_acceleration"],
            "no stations",
        ),
        ({"max_station_acceleration": -1.0}, None, ["max_station_acceleration"], "greater than 0"),
        (
            {"max_total_absorber_mass": 100.0},
            None,
            ["max_total_absorber_mass"],
            "310 kg, above 100",
        ),
        ({"tolerances": {"stiffness": 0.05}}, None, [], "tolerances: a worst case"),
        (
            {},
            {"loads": [{"mass": 15000.0, "speed": {"min": 2.0, "max": 3.0}, "entry_time": 0.0}]},
            ["tune"],
            r"scenarios\[0\]\.loads\[0\]\.speed is a range",
        ),
    ],
    ids=lambda x: str(x)[:40],
)
def test_an_invalid_tune_problem_names_its_field(
    update: dict[str, Any], scenario: dict[str, Any] | None, loc: list[Any], match: str
) -> None:
    errors = _errors(update, scenario)
    assert any(e["loc"] == loc and re.search(match, e["msg"]) for e in errors), errors


def test_several_absorbers_on_the_v1_subsystem_ask_for_tune() -> None:
    b = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
    ab = {"mass": 5.0, "stiffness": 1000.0, "damping": 10.0}
    b["scenarios"][0]["subsystems"][0]["absorbers"] = [ab, ab]
    with pytest.raises(ValidationError, match="say which of its absorbers are tuned in `tune`"):
        DesignProblem.model_validate(copy.deepcopy(b))
    b["tune"] = [{"subsystem": 0, "absorber": 1}]
    p = DesignProblem.model_validate(b)  # the first stays as given, the second is tuned
    scn = place(p, 0, (7.0, 2000.0, 30.0))
    assert [a.mass for a in scn.subsystems[0].fitted] == [5.0, 7.0]


def test_a_beam_alone_with_a_tuned_mass_damper_for_a_deck_limit() -> None:
    """No subsystem: a beam absorber tuned for the midspan station's acceleration; then for
    its deflection under a deck limit halfway between the bare beam's acceleration and the
    tuned one's (the limit holds; the detuning table has the damper's stiffness only)."""
    b = body(tune=[{"beam_absorber": 0}], bounds=TMD_BOX, method="ipopt")
    b["objective"] = {"station": 0, "quantity": "acceleration"}
    b["scenarios"][0]["subsystems"] = []
    free = optimize(DesignProblem.model_validate(b))
    bare = free.baselines.no_absorber
    assert free.feasible and free.objective < 0.9 * bare, free.message
    assert {p.variable for p in free.detuning} == {"absorber_stiffness"}
    limit = 0.5 * (free.objective + bare)
    b.update(objective={"station": 0, "quantity": "deflection"}, max_station_acceleration=limit)
    limited = optimize(DesignProblem.model_validate(b))
    assert limited.feasible, limited.message
    value = limited.scenarios[0].station_acceleration
    assert value is not None and value <= limit * (1 + 1e-9)
    with pytest.raises(ValidationError, match="a quantity of `subsystem` 0, but scenarios"):
        DesignProblem.model_validate(dict(b, objective="displacement"))
