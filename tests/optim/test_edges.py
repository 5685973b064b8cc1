"""Right answers at every edge: every way a search ends, extreme bounds, honest verdicts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from optim import DesignProblem, Status, optimize
from optim.evaluate import Evaluator, evaluate
from tests.optim.problems import crane_cab

METHODS = ["auto", "ipopt", "optuna", "slp", "pareto"]


def _stop_after(calls: int):  # type: ignore[no-untyped-def]
    seen = {"n": 0}

    def progress(evaluations: int, best: float) -> bool:
        seen["n"] += 1
        return seen["n"] > calls

    return progress


@pytest.fixture
def failing_count(monkeypatch: pytest.MonkeyPatch) -> None:
    """The evaluator raises at its fourth count (a screen, a verification or IPOPT's
    evaluations): an exception from inside a method, after it has evaluated designs."""
    real = Evaluator._count
    calls = {"n": 0}

    def count(self: Evaluator, n: int, best: object = None) -> None:
        calls["n"] += 1
        if calls["n"] >= 4:
            raise RuntimeError("injected failure")
        real(self, n, best)  # type: ignore[arg-type]

    monkeypatch.setattr(Evaluator, "_count", count)


ENDS = {
    "budget": ({"max_evaluations": 40}, None),
    "time": ({"time_limit": 0.05}, None),
    "cancel": ({}, 3),
}


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("end", [*ENDS, "exception"])
def test_every_end_reports_the_best_design_it_saw(
    method: str, end: str, request: pytest.FixtureRequest
) -> None:
    update, stop = ENDS.get(end, ({}, None))
    if end == "exception":
        request.getfixturevalue("failing_count")
    problem = crane_cab(method=method, **update)
    res = optimize(problem, progress=None if stop is None else _stop_after(stop))
    assert res.history, "a search that evaluated designs has a history"
    assert res.objective <= min(h.objective for h in res.history)
    ab = res.absorber
    again = evaluate(problem, (ab.mass, ab.stiffness, ab.damping))
    assert res.objective == again.objective  # the design reported is the one evaluated
    if end == "exception":
        assert res.status is Status.failed and "injected failure" in res.message
    elif end in ("time", "cancel"):
        assert res.status is Status.budget_exhausted


def test_time_limited_optuna_reports_its_best_not_the_centre() -> None:
    """The issue's case: 1 s of optuna on the crane cab used to return the box's centre."""
    res = optimize(crane_cab(method="optuna", time_limit=1.0))
    assert res.objective == pytest.approx(min(h.objective for h in res.history), rel=0, abs=0)
    assert res.reduction > 0.5


def _extreme_bounds(seed: int) -> dict[str, list[float]]:
    """Seeded bounds from 1e-3 to 1e9 on every axis, zero damping bounds, masses down to
    1e-6 of the subsystem's (300 kg)."""
    rng = np.random.default_rng(seed)
    out = {}
    for axis in ("mass", "stiffness", "damping"):
        lo = 10 ** rng.uniform(-3, 9)
        out[axis] = [lo, lo * 10 ** rng.uniform(0, 2)]
    if seed % 3 == 0:
        out["damping"][0] = 0.0
    if seed % 4 == 1:
        out["mass"] = [300e-6, 3e-3]
    return out


EXTREME = [
    {"mass": [0.01, 0.02], "stiffness": [1e6, 1e7], "damping": [0.0, 2000.0]},  # the issue's
    {"mass": [1e-3, 1e-3], "stiffness": [1e9, 1e9], "damping": [0.0, 0.0]},
    {"mass": [1e9, 1e9], "stiffness": [1e-3, 1e-3], "damping": [1e9, 1e9]},
    *[_extreme_bounds(seed) for seed in range(4)],
]


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("bounds", EXTREME, ids=[f"bounds{i}" for i in range(len(EXTREME))])
def test_extreme_bounds_give_a_result_or_a_clear_failure(
    method: str, bounds: dict[str, list[float]]
) -> None:
    problem = crane_cab(method=method, bounds=bounds, max_evaluations=40, time_limit=5.0)
    res = optimize(problem)
    if res.status is Status.failed:
        assert res.message and "Traceback" not in res.message
        return
    assert math.isfinite(res.objective) and res.objective >= 0
    for lo_hi, value in zip(
        (bounds["mass"], bounds["stiffness"], bounds["damping"]),
        (res.absorber.mass, res.absorber.stiffness, res.absorber.damping),
        strict=True,
    ):
        assert lo_hi[0] * (1 - 1e-12) <= value <= lo_hi[1] * (1 + 1e-12)


def test_no_benefit_says_why_quasi_static() -> None:
    """The paper's own problem: a stiff subsystem (14.2 Hz) under a slow load, absorber mass
    fixed at 4 kg: nothing within the bounds helps, and the message says why."""
    from tests.conftest import ROOT

    problem = DesignProblem.model_validate_json(
        (ROOT / "examples" / "parametric_problem.json").read_text()
    )
    res = optimize(problem)
    assert res.status is Status.no_benefit
    assert res.reduction < 1e-3
    assert "14.2 Hz" in res.message and "quasi-static" in res.message
    assert "Den Hartog's tuning for 4 kg" in res.message and "within the bounds" in res.message


def test_no_benefit_names_the_bounds_that_keep_den_hartog_out() -> None:
    bounds = {"mass": [3.0, 30.0], "stiffness": [1e6, 1e7], "damping": [0.0, 2000.0]}
    res = optimize(crane_cab(bounds=bounds))
    assert res.status is Status.no_benefit and res.feasible
    assert "2.15 Hz" in res.message and "mode 1" in res.message
    assert "stiffness below the bounds [1e+06, 1e+07] N/m" in res.message


def test_a_helpful_absorber_is_not_no_benefit() -> None:
    res = optimize(crane_cab(method="optuna", max_evaluations=200))
    assert res.status is not Status.no_benefit and res.reduction > 0.5
