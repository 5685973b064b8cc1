"""The moving-mass path (`solver.collocation`) against independent references."""

from __future__ import annotations

import copy
import json
from typing import Any

import numpy as np
import pytest

from solver import QUANTITIES, Scenario, simulate
from solver.collocation import forget_beams
from solver.integrate import StoppedError, TimeLimitError, deadline, stop_when
from tests.conftest import ROOT
from tests.solver.moving_mass_cases import moving_mass_scenario

#: Relative agreement of every peak with the time integration (DOP853, rtol 1e-10).
RTOL = 1e-6
#: Absolute floor: channels that are zero up to rounding (a subsystem on a support), and
#: that floor relative to the largest peak of the same unit.
ATOL = 1e-15
FLOOR = 1e-9


def _by_unit(res: Any) -> dict[str, list[float]]:
    """Every peak of a result grouped by unit: metres, metres per second, per second squared."""
    out: dict[str, list[float]] = {"m": [res.beam.midspan_deflection.value], "m/s": [], "m/s2": []}
    unit = {"velocity": "m/s", "acceleration": "m/s2"}
    for sub in res.subsystems:
        for q in QUANTITIES:
            if getattr(sub.peaks, q) is not None:
                out[unit.get(q, "m")].append(getattr(sub.peaks, q).value)
    return out


def _crane() -> dict[str, Any]:
    """The crane cab's scenario (examples/crane_cab.json) as a JSON body."""
    body: dict[str, Any] = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
    return copy.deepcopy(body["scenarios"][0])


def _peaks(res: Any) -> list[float]:
    out = [res.beam.midspan_deflection.value]
    for sub in res.subsystems:
        out += [getattr(sub.peaks, q).value for q in QUANTITIES if getattr(sub.peaks, q)]
    return out


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(30))
def test_random_moving_mass_scenarios_against_time_integration(seed: int) -> None:
    """Mass ratios 0.01 to 10, fixed and riding subsystems, one- and two-way coupling, several
    loads with entry times, zero and non-zero damping: every peak to 1e-6."""
    scn = moving_mass_scenario(seed)
    fast = simulate(scn)
    ref = simulate(scn, method="time_integration")
    assert fast.solver.method == "collocation"
    got, want = _by_unit(fast), _by_unit(ref)
    for unit in want:  # a subsystem on a support moves by rounding: 1e-9 of the unit's largest
        floor = max(ATOL, FLOOR * max(want[unit]))
        assert got[unit] == pytest.approx(want[unit], rel=RTOL, abs=floor), unit


def _retuned(scn: Scenario) -> Scenario:
    """`scn` with every absorber detuned: another design on the same beam."""
    subs = [
        s.model_copy(
            update={
                "absorber": s.absorber.model_copy(
                    update={
                        "mass": 1.3 * s.absorber.mass,
                        "stiffness": 1.7 * s.absorber.stiffness,
                        "damping": 0.5 * s.absorber.damping + 1.0,
                    }
                )
            }
        )
        if s.absorber is not None
        else s
        for s in scn.subsystems
    ]
    return scn.model_copy(update={"subsystems": subs})


def _on_traces(scn: Scenario) -> bool:
    """Whether `simulate` takes the kept beam's traces for `scn`."""
    from solver import collocation

    return collocation._on_traces(scn) is not None


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 3, 10, 14, 19, 21, 25, 26])
def test_designs_on_a_kept_beam_against_time_integration(seed: int) -> None:
    """One-way, fixed and riding subsystems: once a beam is collocated, another absorber on
    it is solved on the kept base motion only, and every peak still agrees with the time
    integration to 1e-6."""
    scn = moving_mass_scenario(seed)
    simulate(scn)  # collocates the beam, and keeps it
    other = _retuned(scn)
    assert _on_traces(other)
    got, want = _by_unit(simulate(other)), _by_unit(simulate(other, method="time_integration"))
    for unit in want:
        floor = max(ATOL, FLOOR * max(want[unit]))
        assert got[unit] == pytest.approx(want[unit], rel=RTOL, abs=floor), unit


def test_designs_on_a_kept_beam_match_the_whole_collocation() -> None:
    """The crane cab: a second design on the kept beam agrees with collocating the whole
    scenario (`method="collocation"`) to 1e-6, peak times included to a step."""
    from solver import Absorber

    body = _crane()
    body.update(load_model="moving_mass", modes=8)
    scn = Scenario.model_validate(body).with_absorber(
        0, Absorber(mass=30.0, stiffness=4270.86, damping=8.4575)
    )
    simulate(scn)
    other = _retuned(scn)
    assert _on_traces(other)
    fast, whole = simulate(other), simulate(other, method="collocation")
    assert _by_unit(fast)["m"] == pytest.approx(_by_unit(whole)["m"], rel=RTOL)
    for q in QUANTITIES:
        a, b = getattr(fast.subsystems[0].peaks, q), getattr(whole.subsystems[0].peaks, q)
        assert a.value == pytest.approx(b.value, rel=RTOL), q
        assert a.time == pytest.approx(b.time, abs=2e-3), q


@pytest.mark.parametrize("model", ["moving_force", "linear_inertia"])
@pytest.mark.parametrize("coupling", ["one_way", "two_way"])
def test_collocation_reproduces_the_closed_form(model: str, coupling: str) -> None:
    """The collocation is the general path: where the closed form applies they agree."""
    body = _crane()
    body.update(load_model=model, coupling=coupling, modes=6, duration=16.0)
    body["subsystems"][0]["absorber"] = {"mass": 30.0, "stiffness": 4270.86, "damping": 8.4575}
    scn = Scenario.model_validate(body)
    exact = simulate(scn, method="closed_form")
    col = simulate(scn, method="collocation")
    assert _peaks(col) == pytest.approx(_peaks(exact), rel=1e-7, abs=ATOL)


def test_crane_cab_under_moving_mass(references: dict[str, Any]) -> None:
    """The crane cab's bare subsystem under the full model, against the stored reference."""
    ref = references["crane_cab_moving_mass"]
    body = json.loads((ROOT / ref["scenario"]).read_text())["scenarios"][0]
    body["load_model"] = "moving_mass"
    res = simulate(Scenario.model_validate(body))
    assert res.solver.method == "collocation"
    peaks = res.subsystems[0].peaks
    assert peaks.relative_displacement.value == pytest.approx(
        ref["relative_displacement"], rel=1e-7
    )
    assert res.beam.midspan_deflection.value == pytest.approx(ref["midspan_deflection"], rel=1e-7)


def test_series_follow_the_peaks() -> None:
    """Series come from the same steps: their largest sample is at most the refined peak, and
    within the sampling's reach of it."""
    scn = moving_mass_scenario(3)
    res = simulate(scn, samples=4001)
    assert res.series is not None
    for sub, ser in zip(res.subsystems, res.series.subsystems, strict=True):
        top = max(abs(x) for x in ser.relative_displacement)
        assert top <= sub.peaks.relative_displacement.value * (1 + 1e-12)
        assert top >= 0.99 * sub.peaks.relative_displacement.value


def test_a_simulation_asked_to_stop_stops() -> None:
    """`stop_when`: the collocation and the time integration poll it with their clock."""
    body = _crane()
    body.update(load_model="moving_mass")
    scn = Scenario.model_validate(body)
    forget_beams()
    for method in ("collocation", "time_integration"):
        with stop_when(lambda: True), pytest.raises(StoppedError, match="stopped"):
            simulate(scn, method=method)  # type: ignore[arg-type]
    with stop_when(lambda: False):
        assert simulate(scn, method="collocation").solver.method == "collocation"


def test_collocation_keeps_its_bounds() -> None:
    """A time limit, an enclosing deadline and the work bound are refused as ValueErrors that
    name a field; time integration stays available with its own limits."""
    body = _crane()
    body.update(load_model="moving_mass", modes=60)
    scn = Scenario.model_validate(body)
    with pytest.raises(TimeLimitError, match="`modes`: the collocation"):
        simulate(scn, time_limit=1e-4)
    with deadline(1e-4), pytest.raises(TimeLimitError):
        simulate(scn)
    body = _crane()
    body.update(load_model="moving_mass", modes=100, duration=900.0)
    body["subsystems"][0].update(mass=1.0, stiffness=1e10)  # 16 kHz: a step of microseconds
    with pytest.raises(ValueError, match="`duration`: the collocation would take"):
        simulate(Scenario.model_validate(body))


def test_stiff_heavy_load_stays_bounded() -> None:
    """A load ten times the beam's mass on many modes: no overflow, peaks finite and close to
    the static deflection at a crawl."""
    body = _crane()
    beam = body["beam"]
    mass = 10 * beam["density"] * beam["cross_section_area"] * beam["length"]
    body.update(load_model="moving_mass", modes=40, duration=None)
    body["loads"] = [{"mass": mass, "speed": 0.5, "entry_time": 0.0}]
    res = simulate(Scenario.model_validate(body))
    static = (
        mass
        * 9.81
        * beam["length"] ** 3
        / (48 * beam["youngs_modulus"] * beam["second_moment_of_area"])
    )
    assert np.isfinite(res.beam.midspan_deflection.value)
    assert res.beam.midspan_deflection.value == pytest.approx(static, rel=2e-2)


@pytest.mark.parametrize("riding", [False, True])
def test_batch_peaks_under_moving_mass_match_simulate(riding: bool) -> None:
    """`batch_peaks` on the moving-mass trace: every quantity within 1e-6 of `simulate` for
    designs across the bounds (stiff and soft, undamped and heavily damped absorbers)."""
    from solver import Absorber, batch_peaks

    body = _crane()
    body.update(load_model="moving_mass", modes=8)
    if riding:
        body["subsystems"][0].update(position=None, on_load=0)
    scn = Scenario.model_validate(body)
    rng = np.random.default_rng(7)
    n = 24
    designs = np.column_stack(
        [rng.uniform(3, 30, n), 10 ** rng.uniform(2, 5, n), rng.choice([0.0, 5.0, 2000.0], n)]
    )
    got = batch_peaks(scn, designs)
    for i, (m, k, c) in enumerate(designs):
        design = scn.with_absorber(0, Absorber(mass=m, stiffness=k, damping=c))
        res = simulate(design, method="collocation")  # the whole scenario, not the kept beam
        for q in QUANTITIES:
            want = getattr(res.subsystems[0].peaks, q).value
            assert got[q][i] == pytest.approx(want, rel=RTOL), (q, m, k, c)
