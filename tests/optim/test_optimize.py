"""The optimisers: against a dense grid, each other, their promises and bad problems."""

from __future__ import annotations

import copy
import itertools
import json

import numpy as np
import pytest
from pydantic import ValidationError

from optim import DesignProblem, Status, den_hartog, optimize
from optim.baselines import TUNINGS
from optim.evaluate import Evaluator, evaluate
from optim.front import dh_start
from optim.methods._ipopt import solve_from
from optim.problem import DETUNING_FACTORS
from optim.twin import Twin
from service.fields import field_errors
from tests.conftest import ROOT
from tests.optim.problems import crane_cab, fixed_mass, grid_optimum

METHODS = ["ipopt", "optuna", "slp", "auto"]


@pytest.fixture(scope="module")
def results() -> dict[str, object]:
    p = fixed_mass("displacement")
    return {m: optimize(p.model_copy(update={"method": m})) for m in METHODS}


@pytest.mark.parametrize("method", METHODS)
def test_within_grid_optimum(results: dict[str, object], method: str) -> None:
    res = results[method]
    tol = 1e-3 if method == "auto" else 5e-3
    assert res.objective <= grid_optimum("displacement") * (1 + tol)  # type: ignore[attr-defined]
    assert res.absorber.mass == pytest.approx(30.0, rel=1e-12)  # type: ignore[attr-defined]


def test_methods_agree(results: dict[str, object]) -> None:
    values = [r.objective for r in results.values()]  # type: ignore[attr-defined]
    assert max(values) / min(values) - 1 < 5e-3


def test_result_is_complete_and_verified(results: dict[str, object]) -> None:
    res = results["auto"]
    p = fixed_mass("displacement")
    ab = res.absorber  # type: ignore[attr-defined]
    again = evaluate(p, (ab.mass, ab.stiffness, ab.damping))
    assert res.objective == pytest.approx(again.objective, rel=1e-12)  # type: ignore[attr-defined]
    assert res.baselines.no_absorber == pytest.approx(evaluate(p, None).objective, rel=1e-12)  # type: ignore[attr-defined]
    dh = den_hartog(p.scenarios[0].subsystems[0], 30.0)
    dh_value = evaluate(p, (dh.mass, dh.stiffness, dh.damping)).objective
    assert res.baselines.den_hartog == pytest.approx(dh_value, rel=1e-12)  # type: ignore[attr-defined]
    assert res.objective < res.baselines.den_hartog < res.baselines.no_absorber  # type: ignore[attr-defined]
    for name, tuning in TUNINGS.items():  # every classical baseline, at the optimum's mass
        a = tuning(p.scenarios[0].subsystems[0], 30.0)
        value = evaluate(p, (a.mass, a.stiffness, a.damping)).objective
        assert getattr(res.baselines, name) == pytest.approx(value, rel=1e-12)  # type: ignore[attr-defined]
        assert res.objective < value
    detuned = {(d.variable, d.factor): d.objective for d in res.detuning}  # type: ignore[attr-defined]
    assert list(detuned) == [
        (v, f) for v in ("absorber_stiffness", "subsystem_stiffness") for f in DETUNING_FACTORS
    ]
    for f in DETUNING_FACTORS:  # each the design re-evaluated with one stiffness scaled
        k = evaluate(p, (ab.mass, ab.stiffness * f, ab.damping)).objective
        assert detuned["absorber_stiffness", f] == pytest.approx(k, rel=1e-12)
        s = evaluate(p.with_subsystem_stiffness(f), (ab.mass, ab.stiffness, ab.damping))
        assert detuned["subsystem_stiffness", f] == pytest.approx(s.objective, rel=1e-12)
        assert detuned["absorber_stiffness", f] > res.objective  # type: ignore[attr-defined]
    assert res.reduction == pytest.approx(1 - res.objective / res.baselines.no_absorber)  # type: ignore[attr-defined]
    assert res.status is Status.converged and res.feasible  # type: ignore[attr-defined]
    hist = [h.objective for h in res.history]  # type: ignore[attr-defined]
    assert hist == sorted(hist, reverse=True) and hist[-1] >= res.objective * (1 - 1e-4)  # type: ignore[attr-defined]
    assert res.evaluations >= len(hist)  # type: ignore[attr-defined]
    body = json.loads(res.model_dump_json())  # type: ignore[attr-defined]
    assert set(body) >= {
        "absorber",
        "objective",
        "baselines",
        "reduction",
        "absorber_stroke",
        "feasible",
        "scenarios",
        "front",
        "method",
        "status",
        "message",
        "evaluations",
        "wall_time",
        "seed",
        "history",
    }


def test_ipopt_never_worse_than_start() -> None:
    p = fixed_mass("relative_displacement")
    ev = Evaluator(p)
    start = dh_start(ev)
    best, _, _ = solve_from(ev, Twin(p), start)
    assert best.objective <= evaluate(p, start).objective


def test_same_seed_same_result() -> None:
    p = fixed_mass("displacement").model_copy(update={"method": "optuna", "seed": 7})
    a, b = optimize(p), optimize(p)
    assert a.absorber == b.absorber and a.objective == b.objective


def _robust_problem(aggregate: str = "max") -> DesignProblem:
    p = fixed_mass("displacement")
    base = p.scenarios[0]
    scns = [
        base.model_copy(
            update={
                "loads": [base.loads[0].model_copy(update={"mass": m, "speed": v})],
                "duration": 40.0 / v + 8.0,
            }
        )
        for m, v in [(10000.0, 2.0), (15000.0, 3.0), (15000.0, 4.0)]
    ]
    return p.model_copy(update={"scenarios": scns, "aggregate": aggregate, "method": "auto"})


@pytest.mark.slow
def test_robust_no_worse_than_nominal() -> None:
    robust = _robust_problem()
    res = optimize(robust)
    nominal = optimize(robust.model_copy(update={"scenarios": robust.scenarios[1:2]}))
    ab = nominal.absorber
    nominal_worst = evaluate(robust, (ab.mass, ab.stiffness, ab.damping)).objective
    assert res.objective <= nominal_worst * (1 + 1e-9)
    assert len(res.scenarios) == 3
    assert res.objective == pytest.approx(max(s.objective for s in res.scenarios), rel=1e-12)


def test_mean_aggregate() -> None:
    res = optimize(
        _robust_problem("mean").model_copy(update={"method": "optuna", "max_evaluations": 200})
    )
    assert res.objective == pytest.approx(np.mean([s.objective for s in res.scenarios]), rel=1e-12)


@pytest.mark.slow
def test_stroke_constraint_holds() -> None:
    free = crane_cab(objective="displacement")
    unconstrained = optimize(free)
    limit = 0.7 * unconstrained.absorber_stroke
    res = optimize(free.model_copy(update={"max_absorber_stroke": limit}))
    assert res.feasible and res.status is not Status.infeasible
    ab = res.absorber
    again = evaluate(free, (ab.mass, ab.stiffness, ab.damping))
    assert again.stroke <= limit * (1 + 1e-9)
    assert res.absorber_stroke == pytest.approx(again.stroke, rel=1e-12)


def test_impossible_stroke_is_infeasible_not_an_error() -> None:
    p = crane_cab(
        objective="displacement", max_absorber_stroke=1e-9, method="optuna", max_evaluations=128
    )
    res = optimize(p)
    assert res.status is Status.infeasible and not res.feasible
    assert "least violating" in res.message
    assert res.absorber_stroke > 1e-9


def test_budget_exhausted_reports_best_so_far() -> None:
    res = optimize(crane_cab(method="auto", max_evaluations=70))
    assert res.status is Status.budget_exhausted
    assert res.evaluations <= 70 + IPOPT_SLACK
    assert res.objective < res.baselines.no_absorber


#: Constraint evaluations IPOPT may make beyond the budget in its last iteration (its line
#: search), the only evaluations a method cannot stop in the middle of.
IPOPT_SLACK = 8


@pytest.mark.parametrize("method", [*METHODS, "pareto"])
@pytest.mark.parametrize("budget", [10, 60])
def test_evaluation_budget_is_kept(method: str, budget: int) -> None:
    res = optimize(crane_cab(method=method, max_evaluations=budget))
    slack = IPOPT_SLACK if method in ("ipopt", "auto", "pareto") else 0
    assert res.evaluations <= budget + slack
    assert res.history and res.history[-1].evaluations <= res.evaluations


@pytest.mark.slow
def test_pareto_front_is_monotone() -> None:
    res = optimize(crane_cab(objective="displacement", method="pareto"))
    assert res.front is not None and len(res.front) >= 2
    masses = [f.absorber.mass for f in res.front]
    values = [f.objective for f in res.front]
    assert masses == sorted(masses)
    assert all(b < a for a, b in itertools.pairwise(values))
    assert res.objective == pytest.approx(min(values), rel=1e-12)
    # each mass is tuned, not only continued: at the heaviest mass the front meets the grid
    # optimum (Den Hartog's tuning and continuation alone stopped at 0.1300 by 12 kg)
    assert masses[-1] == pytest.approx(30.0, rel=1e-12)
    assert values[-1] <= grid_optimum("displacement") * (1 + 1e-3)


CONTRACT = json.loads((ROOT / "examples" / "crane_cab.json").read_text())

INVALID = [
    ({"scenarios": []}, ("scenarios",), "at least 1"),
    ({"subsystem": 2}, ("subsystem",), "no index 2"),
    ({"objective": "absorber_stroke"}, ("objective",), "displacement"),
    ({"aggregate": "median"}, ("aggregate",), "max"),
    (
        {"bounds": {"mass": [5.0, 3.0], "stiffness": [1.0, 2.0], "damping": [0, 1]}},
        ("bounds", "mass"),
        "exceeds",
    ),
    (
        {"bounds": {"mass": [0.0, 3.0], "stiffness": [1.0, 2.0], "damping": [0, 1]}},
        ("bounds", "mass"),
        "at least 1e-30",
    ),
    (
        {"bounds": {"mass": [1.0, 3.0], "stiffness": [1.0, float("inf")], "damping": [0, 1]}},
        ("bounds", "stiffness", 1),
        "finite",
    ),
    (
        {"bounds": {"mass": [1.0, 3.0], "stiffness": [1.0, 2.0], "damping": [-1, 1]}},
        ("bounds", "damping", 0),
        "greater than or equal",
    ),
    ({"max_absorber_stroke": 0.0}, ("max_absorber_stroke",), "greater than 0"),
    ({"method": "newton"}, ("method",), "ipopt"),
    ({"seed": -1}, ("seed",), "greater than or equal"),
    ({"max_evaluations": 0}, ("max_evaluations",), "greater than or equal to 1"),
    ({"time_limit": 1e9}, ("time_limit",), "less than or equal"),
    ({"time_limit": 0}, ("time_limit",), "greater than 0"),
    ({"colour": 1}, ("colour",), "Extra inputs"),
]


@pytest.mark.parametrize(("update", "loc", "match"), INVALID, ids=lambda x: str(x))
def test_invalid_problem_names_field(
    update: dict[str, object], loc: tuple[object, ...], match: str
) -> None:
    body = copy.deepcopy(CONTRACT)
    body.update(update)
    with pytest.raises(ValidationError, match=match) as info:
        DesignProblem.model_validate(body)
    assert loc in [tuple(e["loc"]) for e in field_errors(info.value)]


def test_all_fixed_is_evaluated() -> None:
    p = crane_cab(
        bounds={"mass": [30.0, 30.0], "stiffness": [4270.86, 4270.86], "damping": [8.4575, 8.4575]}
    )
    res = optimize(p)
    assert res.status is Status.converged and "fixed" in res.message
    assert res.objective == pytest.approx(evaluate(p, (30.0, 4270.86, 8.4575)).objective, rel=1e-12)
    # a fixed design worse than none is said to be so
    worse = crane_cab(
        bounds={"mass": [10.0, 10.0], "stiffness": [3000.0, 3000.0], "damping": [20.0, 20.0]}
    )
    assert optimize(worse).status is Status.no_benefit


def test_pareto_under_a_budget_reaches_every_mass() -> None:
    res = optimize(crane_cab(method="pareto", max_evaluations=120))
    assert res.front is not None and len(res.front) >= 3
    masses = [p.absorber.mass for p in res.front]
    objectives = [p.objective for p in res.front]
    assert masses == sorted(masses) and objectives == sorted(objectives, reverse=True)
    assert res.evaluations <= 120 + IPOPT_SLACK


def test_moving_mass_search_keeps_its_budget() -> None:
    """Under moving_mass a search runs on the collocation: an optuna search of 40 evaluations
    spends its budget and reports a design whose objective is its full-model value."""
    body = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
    body["scenarios"][0]["load_model"] = "moving_mass"
    body.update(method="optuna", max_evaluations=40)
    p = DesignProblem.model_validate(body)
    res = optimize(p)
    assert res.method == "optuna" and res.evaluations <= 40 + IPOPT_SLACK
    assert res.model_check is None  # already the full model
    design = (res.absorber.mass, res.absorber.stiffness, res.absorber.damping)
    assert res.objective == pytest.approx(evaluate(p, design).objective, rel=1e-12)
    assert res.objective < res.baselines.no_absorber


def test_time_limit_stops_ipopt_mid_solve() -> None:
    """The wall-time budget reaches into IPOPT (its iteration callback): a 3-free robust
    problem given 0.5 s ends with the best design verified so far, status budget_exhausted."""
    p = _robust_problem()
    p = p.model_copy(update={"bounds": crane_cab().bounds, "method": "ipopt", "time_limit": 0.5})
    res = optimize(p)
    assert res.status is Status.budget_exhausted
    assert res.objective < res.baselines.no_absorber
    assert res.wall_time < 5.0  # unbounded, the same problem takes several seconds


def test_model_check_is_the_full_model_simulation() -> None:
    """Tuned under linear inertia, the crane cab's design and bare subsystem are re-simulated
    under moving_mass; a difference beyond 5 % is said in the message."""
    from solver import simulate

    res = optimize(crane_cab(max_evaluations=60))
    check = res.model_check
    assert check is not None and check.load_model == "moving_mass"
    scn = crane_cab().scenarios[0].model_copy(update={"load_model": "moving_mass"})
    full = simulate(scn.with_absorber(0, res.absorber)).subsystems[0].peaks
    bare = simulate(scn.without_absorbers()).subsystems[0].peaks
    assert check.objective == full.relative_displacement.value
    assert check.no_absorber == bare.relative_displacement.value
    assert check.difference == pytest.approx(check.objective / res.objective - 1, rel=1e-12)
    assert abs(check.difference) > 0.05 and "moving-mass model" in res.message


def test_two_way_moving_mass_runs_optuna_and_says_so() -> None:
    """The twin needs one-way coupling: `auto` on a two-way problem runs optuna on the
    collocation, and `method` and `message` say so."""
    p = crane_cab(max_evaluations=24)
    scn = p.scenarios[0].model_copy(update={"load_model": "moving_mass", "coupling": "two_way"})
    res = optimize(p.model_copy(update={"scenarios": [scn]}))
    assert res.method == "optuna" and res.objective < res.baselines.no_absorber
    assert "auto needs the casadi twin, but a scenario is coupled both ways" in res.message
    assert res.model_check is None
