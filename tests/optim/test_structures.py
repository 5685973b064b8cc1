"""Tuning on beams beyond one pinned-pinned span."""

from __future__ import annotations

import functools
import json

import pytest
from pydantic import ValidationError

from optim import DesignProblem, optimize, reference
from tests.conftest import ROOT


def runway(supports: list[str], spans: int, position: float, **update: object) -> DesignProblem:
    """The crane cab on a runway of `spans` equal spans with the given end supports, under
    linear inertia, its absorber mass fixed at 30 kg."""
    body = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
    for scn in body["scenarios"]:
        length = scn["beam"]["length"]
        scn["beam"].update(supports=supports, spans=[length / spans] * spans)
        scn["subsystems"][0]["position"] = position
        scn["load_model"] = "linear_inertia"
    body["bounds"]["mass"] = [30.0, 30.0]
    body.update(update)
    return DesignProblem.model_validate(body)


@functools.cache
def _clamped_grid_optimum() -> float:
    return reference.grid_optimum(runway(["clamped", "pinned"], 1, 15.0))


@pytest.mark.parametrize("method", ["ipopt", "auto"])
def test_a_clamped_runway_reaches_the_dense_grid(method: str) -> None:
    """On a clamped-pinned runway (general modes in the casadi twin's exponential sums) IPOPT
    and auto end within 0.1 % of the dense-grid optimum of the same problem."""
    problem = runway(["clamped", "pinned"], 1, 15.0, method=method)
    best = _clamped_grid_optimum()
    res = optimize(problem)
    assert res.status.value == "converged", res.message
    assert res.objective == pytest.approx(best, rel=1e-3)
    assert res.objective < 0.9 * res.baselines.no_absorber
    assert "no moving-mass check" in res.message and res.model_check is None


def test_auto_on_a_two_span_runway_reaches_the_dense_grid() -> None:
    """The cab mid second span of a two-span runway: the optimum is an undamped absorber in
    one of about a hundred stiffness notches 1 % wide; the starts' screen of 2048 designs
    finds the deepest, which 128 did not (auto ended 2.8 % above a 100-point grid)."""
    problem = runway(["pinned", "pinned"], 2, 30.0)
    best = 0.000374330720896466  # reference.grid_optimum(problem, points=400), 12 s
    assert optimize(problem).objective == pytest.approx(best, rel=1e-3)


def test_moving_mass_on_a_continuous_beam_is_refused_naming_the_field() -> None:
    with pytest.raises(ValidationError, match=r"scenarios\[0\]\.load_model: moving_mass"):
        body = runway(["pinned", "pinned"], 2, 30.0).model_dump(mode="json")
        body["scenarios"][0]["load_model"] = "moving_mass"
        DesignProblem.model_validate(body)


def test_a_corrected_runway_is_tuned_on_the_corrected_model() -> None:
    """With `static_correction` the optimisers' paths (the casadi twin and the batch take
    the corrected base motion; the verification the corrected closed form) tune the model
    simulate reports: the returned objective is simulate's peak for the design."""
    from optim.evaluate import with_absorber
    from solver import simulate

    problem = runway(["pinned", "pinned"], 2, 30.0, method="ipopt")
    body = problem.model_dump(mode="json")
    for scn in body["scenarios"]:
        scn["static_correction"] = True
    corrected = DesignProblem.model_validate(body)
    res = optimize(corrected)
    assert res.status.value == "converged", res.message
    design = (res.absorber.mass, res.absorber.stiffness, res.absorber.damping)
    got = simulate(with_absorber(corrected.scenarios[0], 0, design))
    assert got.subsystems[0].peaks.relative_displacement.value == pytest.approx(
        res.objective, rel=1e-9
    )
    plain = simulate(with_absorber(problem.scenarios[0], 0, design))
    assert abs(plain.subsystems[0].peaks.relative_displacement.value / res.objective - 1) > 1e-5
