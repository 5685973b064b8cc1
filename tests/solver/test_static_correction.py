"""The static correction: influence lines against beam tables, the modes' sum against the
flexibility, and few corrected modes against many uncorrected ones."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pydantic import ValidationError

from solver import Absorber, Scenario, batch_peaks, simulate
from solver.flexibility import flexibility, influence
from solver.models import Beam
from solver.system import modal_model_of, modes_of
from tests.solver.scenarios import CAB, GIRDER

ROOT = Path(__file__).resolve().parents[2]
CRANE = json.loads((ROOT / "examples" / "crane_cab.json").read_text())["scenarios"][0]
TUNED = {"mass": 15.0, "stiffness": 2600.0, "damping": 40.0}


def _beam(supports: list[str], spans: list[float], scale: float) -> Beam:
    return Beam(
        length=scale * sum(spans),
        spans=[scale * s for s in spans],
        supports=tuple(supports),  # type: ignore[arg-type]
        youngs_modulus=2.1e11,
        second_moment_of_area=3e-4,
        cross_section_area=0.02,
        density=7850.0,
    )


def test_influence_lines_match_the_beam_tables(references: dict[str, Any]) -> None:
    """Roark's and the AISC's static deflections, and Maxwell's reciprocity, to 1e-12."""
    for case in references["static_deflections"]["cases"]:
        for scale in (1.0, 7.3):
            b = _beam(case["supports"], case["spans"], scale)
            ei = b.youngs_modulus * b.second_moment_of_area
            load, point = scale * case["load"], scale * case["point"]
            want = case["value"] * scale**3 / ei
            np.testing.assert_allclose(influence(b, load)(point), want, rtol=1e-12)
            np.testing.assert_allclose(influence(b, point)(load), want, rtol=1e-12)


def test_an_influence_line_is_zero_on_the_supports() -> None:
    b = _beam(["clamped", "pinned"], [1.0, 1.5, 0.8], 4.0)
    line = influence(b, 5.0)
    for x in (0.0, 4.0, 10.0, 13.2):
        assert abs(line(x)[0]) < 1e-15 * abs(line(5.0)[0])
    assert not influence(b, 4.0)(np.linspace(0.0, 13.2, 50)).any()  # a load on a support


@pytest.mark.parametrize(
    "supports, spans",
    [
        (["pinned", "pinned"], [1.0]),
        (["clamped", "free"], [1.0]),
        (["pinned", "clamped"], [1.0, 0.6]),
    ],
)
def test_all_the_modes_sum_to_the_flexibility(supports: list[str], spans: list[float]) -> None:
    """``G = sum_m phi_m phi_m / (M_m omega_m^2)`` (the residual of the first n modes falls as
    ``n^-3``): 200 modes leave at most 1e-6 of the largest static deflection, 10 modes more
    than 1e-5 (so that the check can fail)."""
    b = _beam(supports, spans, 9.0)
    x = np.linspace(0.3, b.length - 0.2, 7)
    G = flexibility([influence(b, float(p)) for p in x], x)
    np.testing.assert_allclose(G, G.T, rtol=1e-12, atol=1e-18 * np.abs(G).max())
    scn = Scenario(beam=b, loads=[{"mass": 1.0, "speed": 1.0}], load_model="moving_force")
    for n, bound in ((200, 1e-6), (10, None)):
        m = modes_of(scn.model_copy(update={"modes": n}))
        phi = m.shapes(x)
        left = np.abs(G - phi.T @ (phi / (m.mass * m.omega**2)[:, None])).max() / np.abs(G).max()
        if bound is None:
            assert left > 1e-5
        else:
            assert left < bound


def _crane(modes: int, corrected: bool, **changes: object) -> Scenario:
    sub = {**CRANE["subsystems"][0], "absorber": TUNED}
    body = {**CRANE, "subsystems": [sub], "modes": modes, "static_correction": corrected}
    return Scenario.model_validate({**body, **changes})


def _peaks(scn: Scenario) -> dict[str, float]:
    res = simulate(scn)
    out = {f"sub.{k}": v.value for k, v in res.subsystems[0].peaks if v is not None}
    out["midspan"] = res.beam.midspan_deflection.value
    for k, st in enumerate(res.beam.stations):
        out[f"station{k}"] = st.deflection.value
    for k, ab in enumerate(res.beam_absorbers):
        out[f"tmd{k}"] = ab.stroke.value
    return out


def _worst(got: dict[str, float], want: dict[str, float]) -> float:
    return max(abs(got[k] / want[k] - 1.0) for k in want)


@pytest.mark.parametrize("coupling", ["two_way", "one_way"])
def test_twenty_corrected_modes_give_the_converged_crane_cab(coupling: str) -> None:
    """The issue's target: 20 modes with the correction agree with 160 without (converged:
    session 12 found 160 within 2.4e-9 of 320) to 1e-5 on the crane cab; measured 2.5e-8
    two-way, 8e-9 one-way. Without the correction 20 modes are more than 1e-6 off."""
    want = _peaks(_crane(160, False, coupling=coupling))
    corrected = _peaks(_crane(20, True, coupling=coupling))
    assert _worst(corrected, want) < 1e-6
    assert _worst(_peaks(_crane(20, False, coupling=coupling)), want) > 1e-6


def test_corrected_stations() -> None:
    """Station deflections (their accelerations stay the kept modes'): 20 corrected modes
    against 80 uncorrected (whose own error is below 1e-7 here), to 1e-6; uncorrected 20
    modes are 3.6e-6 off and more."""
    stations = {"coupling": "two_way", "stations": [10.0, 20.0, 33.0]}
    want = _peaks(_crane(80, False, **stations))
    got, plain = _peaks(_crane(20, True, **stations)), _peaks(_crane(20, False, **stations))
    keys = [k for k in want if k.startswith("station")]
    assert len(keys) == 3
    assert max(abs(got[k] / want[k] - 1.0) for k in keys) < 1e-6
    assert min(abs(plain[k] / want[k] - 1.0) for k in keys) > 2e-6


def test_corrected_beam_absorber_and_cab_on_two_spans() -> None:
    """Every point force at once (two loads, a beam absorber and a two-way cab with its
    absorber) on a two-span girder: 12 corrected modes against 160 uncorrected, to 1e-6
    (measured 4.7e-7); uncorrected 12 modes are more than 1e-5 off."""
    beam = {**GIRDER, "length": 36.0, "spans": [20.0, 16.0]}
    body = {
        "beam": beam,
        "loads": [
            {"mass": 8000.0, "speed": 4.0},
            {"mass": 5000.0, "speed": 3.0, "entry_time": 1.5},
        ],
        "load_model": "linear_inertia",
        "coupling": "two_way",
        "subsystems": [
            {**CAB, "position": 27.0, "absorber": {"mass": 6.0, "stiffness": 900.0, "damping": 9.0}}
        ],
        "beam_absorbers": [{"position": 8.0, "mass": 150.0, "stiffness": 6e4, "damping": 400.0}],
    }
    want = _peaks(Scenario.model_validate({**body, "modes": 160}))
    got = _peaks(Scenario.model_validate({**body, "modes": 12, "static_correction": True}))
    assert _worst(got, want) < 1e-6
    plain = _peaks(Scenario.model_validate({**body, "modes": 12}))
    assert _worst(plain, want) > 1e-5


def test_the_batch_takes_the_corrected_base_motion() -> None:
    """The optimisers' batch (one-way: the base motion apart from the absorber) sees the
    corrected base motion: its peaks are simulate's to 1e-8."""
    scn = _crane(20, True)
    designs = np.array([[15.0, 2600.0, 40.0], [8.0, 1500.0, 12.0], [25.0, 4000.0, 200.0]])
    got = batch_peaks(scn, designs, quantities=["relative_displacement", "absorber_stroke"])
    for i, (m, k, c) in enumerate(designs):
        sub = scn.subsystems[0].model_copy(
            update={"absorber": Absorber(mass=m, stiffness=k, damping=c)}
        )
        pk = simulate(scn.model_copy(update={"subsystems": [sub]})).subsystems[0].peaks
        assert got["relative_displacement"][i] == pytest.approx(
            pk.relative_displacement.value, rel=1e-8
        )
        assert pk.absorber_stroke is not None
        assert got["absorber_stroke"][i] == pytest.approx(pk.absorber_stroke.value, rel=1e-8)


@pytest.mark.parametrize(
    "change, says",
    [
        ({"load_model": "moving_mass"}, "moving_force"),
        ({"subsystems": [{**CAB, "position": None, "on_load": 0}]}, "subsystems[0] rides"),
        ("modal", "imported modal model"),
    ],
)
def test_the_correction_refuses_what_it_does_not_cover(change: object, says: str) -> None:
    base = {"beam": GIRDER, "loads": [{"mass": 500.0, "speed": 3.0}], "load_model": "moving_force"}
    if change == "modal":
        scn = Scenario.model_validate(base)
        change = {"modal_model": modal_model_of(scn, 21).model_dump(), "beam": {**GIRDER}}
    assert isinstance(change, dict)
    with pytest.raises(ValidationError) as err:
        Scenario.model_validate({**base, **change, "static_correction": True})
    (e,) = err.value.errors()
    assert e["loc"] == ("static_correction",)
    assert says in e["msg"]
