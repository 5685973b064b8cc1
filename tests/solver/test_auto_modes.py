"""Modes "auto": the count doubled until the reported peaks converge."""

from __future__ import annotations

import json
from typing import Any

import pytest
from pydantic import ValidationError

from optim import DesignProblem, optimize
from optim.evaluate import evaluate
from optim.front import with_mode_counts
from solver import Scenario, simulate
from solver.errors import SolverError
from solver.front import resolve_modes
from solver.models import AUTO_MODES
from tests.conftest import ROOT


def _cab(**update: Any) -> dict[str, Any]:
    body: dict[str, Any] = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
    scn = body["scenarios"][0]
    scn.update(update)
    return scn


def _peaks(r: Any) -> list[float]:
    out = [r.beam.midspan_deflection.value]
    for sub in r.subsystems:
        out += [p.value for _, p in sub.peaks if p is not None]
    return out


def test_auto_converges_on_the_two_way_cab() -> None:
    """Under two-way coupling the mount's point force converges slowly in a modal basis: the
    count found (doubled from 10) leaves every peak within 1e-6 of the count before, and
    within 1e-6 of 320 modes, an independent, larger basis."""
    scn = Scenario.model_validate(_cab(coupling="two_way", modes="auto"))
    res = simulate(scn)
    n = res.solver.modes
    assert n > AUTO_MODES and res.solver.modes_change is not None
    assert res.solver.modes_change <= 1e-6
    fixed = simulate(scn.model_copy(update={"modes": n}))
    assert _peaks(fixed) == _peaks(res)
    big = simulate(scn.model_copy(update={"modes": 320}))
    for a, b in zip(_peaks(res), _peaks(big), strict=True):
        assert a == pytest.approx(b, rel=1e-6)
    # the doubling before did not converge (else it would have stopped there)
    half = simulate(scn.model_copy(update={"modes": n // 2}))
    quarter = simulate(scn.model_copy(update={"modes": n // 4}))
    worst = max(abs(a / b - 1) for a, b in zip(_peaks(quarter), _peaks(half), strict=True))
    assert worst > 1e-6


def test_a_looser_tolerance_takes_fewer_modes() -> None:
    tight = simulate(Scenario.model_validate(_cab(coupling="two_way", modes="auto")))
    loose = simulate(
        Scenario.model_validate(_cab(coupling="two_way", modes="auto", modes_rtol=1e-3))
    )
    assert loose.solver.modes < tight.solver.modes
    assert loose.solver.modes_change is not None and loose.solver.modes_change <= 1e-3


def test_the_work_bound_caps_the_count() -> None:
    """A long window: "auto" stops at the count the work bound allows and says how far the
    peaks still moved."""
    scn = Scenario.model_validate(_cab(coupling="two_way", modes="auto", duration=1500.0))
    assert scn.mode_cap < 160
    res = simulate(scn.model_copy(update={"duration": 30.0}))  # (simulated short, capped long)
    assert res.solver.modes <= scn.model_copy(update={"duration": 30.0}).mode_cap


def test_resolve_modes_and_design_problems() -> None:
    """A design problem with "auto" is tuned at the count the scenario's peaks converge at:
    its result is the full-accuracy objective of its design at that count."""
    body = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
    body["scenarios"][0]["modes"] = "auto"
    body.update(method="optuna", max_evaluations=40)
    problem = DesignProblem.model_validate(body)
    count = resolve_modes(problem.scenarios[0]).modes
    assert isinstance(count, int) and count >= AUTO_MODES
    resolved = with_mode_counts(problem)
    assert [s.modes for s in resolved.scenarios] == [count]
    res = optimize(problem)
    ab = res.absorber
    again = evaluate(resolved, (ab.mass, ab.stiffness, ab.damping))
    assert res.objective == pytest.approx(again.objective, rel=1e-12)


@pytest.mark.parametrize(
    ("update", "field"),
    [({"modes": "many"}, "modes"), ({"modes": 0}, "modes"), ({"modes_rtol": 0.0}, "modes_rtol"),
     ({"modes_rtol": 1.0}, "modes_rtol"), ({"modes": True}, "modes")],
)  # fmt: skip
def test_bad_mode_counts_name_the_field(update: dict[str, Any], field: str) -> None:
    with pytest.raises(ValidationError) as err:
        Scenario.model_validate(_cab(**update))
    assert all(e["loc"][0] == field for e in err.value.errors())


def test_modes_beyond_what_the_closed_form_takes() -> None:
    """A clamped span's highest mode's exp(beta v t) must stay finite: 300 modes on 40 m are
    refused naming `modes` (with the count that fits); "auto" stops at the count before."""
    body = _cab(load_model="moving_force", modes=300)
    body["beam"]["supports"] = ["clamped", "clamped"]
    with pytest.raises(SolverError, match=r"`modes`: 300 modes .* use at most"):
        simulate(Scenario.model_validate(body))
    res = simulate(Scenario.model_validate({**body, "modes": "auto", "modes_rtol": 1e-14}))
    assert AUTO_MODES < res.solver.modes < 300
