"""Imported modal models (`Scenario.modal_model`): shapes at stations, cubic Hermite between.

Three references: the built-in analytic modes exported at 201 stations reproduce the built-in
results to 1e-6; the closed form on an imported model is exact for the interpolated model, so
it meets the time integration of the same model to 1e-6 (with modal masses and damping that
differ mode by mode); and a model exported from a cubic Hermite finite-element model of a
clamped-pinned beam (whose modes are exactly cubic Hermite between its nodes) meets the exact
analytic beam to its discretisation's error.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
import scipy.linalg
from pydantic import ValidationError

from solver import Scenario, simulate
from solver.models import MAX_CROSSINGS
from solver.system import modal_model_of
from tests.solver.scenarios import case
from tests.solver.test_random_scenarios import assert_same_peaks


def exported(scn: Scenario, stations: int, slopes: bool = True) -> Scenario:
    """`scn` with its beam's analytic modes given as a modal model at evenly spaced
    `stations` (with their slopes, or leaving them to the spline)."""
    model = modal_model_of(scn, stations).model_dump()
    if not slopes:
        model["slopes"] = None
    body = scn.model_dump(mode="json")
    body["beam"].update(spans=None, supports=["pinned", "pinned"])
    return Scenario.model_validate({**body, "modal_model": model})


def assert_same_stations(a: Any, b: Any, rel: float) -> None:
    for sa, sb in zip(a.beam.stations, b.beam.stations, strict=True):
        assert sa.deflection.value == pytest.approx(sb.deflection.value, rel=rel)
        assert sa.acceleration.value == pytest.approx(sb.acceleration.value, rel=rel)


@pytest.mark.parametrize("slopes", [True, False])
@pytest.mark.parametrize(
    ("load_model", "loads", "mount", "coupling"),
    [
        ("linear_inertia", 1, "fixed", "one_way"),
        ("moving_force", 3, "riding", "one_way"),
        ("linear_inertia", 3, "fixed", "two_way"),
    ],
)
def test_analytic_modes_at_201_stations_reproduce_the_built_in_beam(
    load_model: str, loads: int, mount: str, coupling: str, slopes: bool
) -> None:
    scn = case(load_model, 0.02, loads, mount, True, coupling, modes=8)
    scn = scn.model_copy(update={"stations": [2.5, 7.0]})
    built_in, imported = simulate(scn), simulate(exported(scn, 201, slopes))
    assert imported.solver.method == "closed_form"
    assert_same_peaks(imported, built_in, 0.0)
    assert_same_stations(imported, built_in, 1e-6)
    np.testing.assert_allclose(
        imported.beam.natural_frequencies, built_in.beam.natural_frequencies, rtol=1e-15
    )


def test_a_continuous_beam_exported_reproduces_it() -> None:
    """The exported shapes of two spans, clamped and pinned (a station on the support); the
    midspan deflection is the beam's middle for an imported model, so a station compares the
    longest span's."""
    body = case("linear_inertia", 0.02, 1, "fixed", True, "two_way", modes=6).model_dump()
    body["beam"].update(spans=[4.0, 6.0], supports=["clamped", "pinned"])
    scn = Scenario.model_validate({**body, "stations": [7.0]})
    a, ref = simulate(exported(scn, 201)), simulate(scn)
    assert a.beam.stations[0].deflection.value == pytest.approx(
        ref.beam.midspan_deflection.value, rel=1e-6
    )
    assert_same_stations(a, ref, 1e-6)
    assert_same_peaks_rel(a, ref, 1e-6)


def random_model(seed: int) -> Scenario:
    """A coarse imported model (9 to 15 stations, 3 to 5 modes) with random smooth shapes,
    modal masses and damping ratios, loads and subsystems."""
    rng = np.random.default_rng(3000 + seed)
    length = float(rng.uniform(6.0, 20.0))
    x = np.linspace(0.0, length, int(rng.integers(9, 16)))
    n = int(rng.integers(3, 6))
    k = np.arange(1, n + 1)[:, None]
    shapes = np.sin(k * np.pi * x / length) + 0.2 * rng.standard_normal((n, x.size))
    shapes[:, [0, -1]] = 0.0  # supported ends
    model = {
        "stations": x.tolist(),
        "frequencies": np.sort(rng.uniform(1.0, 12.0, n)).tolist(),
        "modal_masses": rng.uniform(50.0, 500.0, n).tolist(),
        "damping_ratios": rng.uniform(0.0, 0.05, n).tolist(),
        "shapes": shapes.tolist(),
    }
    two_way = seed % 2 == 1
    subs: list[dict[str, Any]] = [
        {"mass": 3.0, "stiffness": 3000.0, "damping": 4.0, "position": float(x[3]),
         "absorber": {"mass": 0.3, "stiffness": 95.0, "damping": 1.2}},
        {"mass": 5.0, "stiffness": 2e4, "damping": 10.0, "position": float(rng.uniform(0, length))},
    ]  # fmt: skip
    if not two_way:
        subs.append({"mass": 2.0, "stiffness": 800.0, "damping": 3.0, "on_load": 0})
    loads = [{"mass": float(rng.uniform(50, 300)), "speed": float(rng.uniform(6, 12)),
              "entry_time": float(e)} for e in (0.0, rng.uniform(0.2, 0.6))]  # fmt: skip
    return Scenario.model_validate(
        {
            "beam": {"length": length, "youngs_modulus": 1.0, "second_moment_of_area": 1.0,
                     "cross_section_area": 1.0, "density": 1.0},
            "modal_model": model,
            "loads": loads,
            "load_model": "linear_inertia" if seed % 3 else "moving_force",
            "coupling": "two_way" if two_way else "one_way",
            "subsystems": subs,
            "stations": [float(rng.uniform(0, length)), float(x[2])],
            "duration": float(length / loads[0]["speed"] + 0.5),
        }
    )  # fmt: skip


@pytest.mark.parametrize("seed", range(4))
def test_an_imported_model_against_its_time_integration(seed: int) -> None:
    scn = random_model(seed)
    fast, ref = simulate(scn), simulate(scn, method="time_integration")
    assert fast.solver.method == "closed_form"
    assert fast.solver.modes == len(scn.modal_model.frequencies)  # (the default 20: all there are)
    assert_same_peaks(fast, ref, 1e-15)
    assert_same_stations(fast, ref, 1e-6)


def test_moving_mass_on_an_imported_model_takes_the_time_integration() -> None:
    scn = random_model(1)
    light = scn.model_copy(
        update={
            "load_model": "moving_mass",
            "loads": [scn.loads[0].model_copy(update={"mass": 1e-6})],
            "stations": [],
        }
    )
    res = simulate(light)
    assert res.solver.method == "time_integration"
    force = simulate(light.model_copy(update={"load_model": "moving_force"}))
    assert res.beam.midspan_deflection.value == pytest.approx(
        force.beam.midspan_deflection.value, rel=1e-6
    )


def _finite_element_export(
    length: float, ei: float, rho_a: float, elements: int, modes: int
) -> dict[str, Any]:
    """A clamped-pinned beam's first `modes` modes from a cubic Hermite finite-element model
    of `elements` elements, as a finite-element program exports them: frequencies, modal
    masses ``phi^T M phi``, deflections and rotations at the nodes."""
    x = np.linspace(0.0, length, elements + 1)
    h = length / elements
    k = ei / h**3 * np.array(
        [[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
         [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]]
    )  # fmt: skip
    m = rho_a * h / 420 * np.array(
        [[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
         [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]]
    )  # fmt: skip
    n = 2 * x.size
    K, M = np.zeros((n, n)), np.zeros((n, n))
    for e in range(elements):
        K[2 * e : 2 * e + 4, 2 * e : 2 * e + 4] += k
        M[2 * e : 2 * e + 4, 2 * e : 2 * e + 4] += m
    keep = [i for i in range(n) if i not in (0, 1, n - 2)]  # clamped left, pinned right
    lam, vec = scipy.linalg.eigh(K[np.ix_(keep, keep)], M[np.ix_(keep, keep)])
    full = np.zeros((n, modes))
    full[keep] = vec[:, :modes] * 1e-2  # (any scaling: the modal masses follow it)
    full *= np.sign(full[2])  # first lobe positive, as the built-in shapes
    return {
        "stations": x.tolist(),
        "frequencies": (np.sqrt(lam[:modes]) / (2 * np.pi)).tolist(),
        "modal_masses": np.einsum("im,ij,jm->m", full, M, full).tolist(),
        "damping_ratios": [0.02] * modes,
        "shapes": full[0::2].T.tolist(),
        "slopes": full[1::2].T.tolist(),
    }


def test_a_finite_element_export_meets_the_exact_beam() -> None:
    """100 elements: frequencies within 2e-6 of the exact clamped-pinned beam's and every
    peak within 1e-5 (the elements' error, growing as ``(beta h)^4``: 1e-6 at the sixth
    mode)."""
    base = case("linear_inertia", 0.02, 1, "fixed", True, "two_way", modes=6).model_dump()
    base["beam"]["supports"] = ["clamped", "pinned"]
    exact = Scenario.model_validate(base)
    b = exact.beam
    model = _finite_element_export(
        b.length, b.youngs_modulus * b.second_moment_of_area, b.mass_per_length, 100, 6
    )
    body = exact.model_dump(mode="json")
    body["beam"]["supports"] = ["pinned", "pinned"]
    imported = Scenario.model_validate({**body, "modal_model": model})
    a, ref = simulate(imported), simulate(exact)
    np.testing.assert_allclose(a.beam.natural_frequencies, ref.beam.natural_frequencies, rtol=2e-6)
    assert_same_peaks_rel(a, ref, 1e-5)


def assert_same_peaks_rel(a: Any, b: Any, rel: float) -> None:
    """Every subsystem peak of `a` within `rel` of `b`'s."""
    for pa, pb in zip(a.subsystems, b.subsystems, strict=True):
        for q in ("displacement", "acceleration", "relative_displacement", "absorber_stroke"):
            assert getattr(pa.peaks, q).value == pytest.approx(getattr(pb.peaks, q).value, rel=rel)


def _body() -> dict[str, Any]:
    return exported(case("moving_force", 0.0, 1, "fixed", False, "one_way"), 5).model_dump(
        mode="json"
    )


@pytest.mark.parametrize(
    ("change", "loc", "words"),
    [
        (lambda m: m["shapes"][2].pop(), ("modal_model", "shapes"), "shapes[2] has 4 values"),
        (lambda m: m["shapes"].pop(), ("modal_model", "shapes"), "give one per mode"),
        (lambda m: m["slopes"][1].append(0.0), ("modal_model", "slopes"), "slopes[1] has 6"),
        (lambda m: m["modal_masses"].pop(), ("modal_model", "modal_masses"), "one per mode"),
        (lambda m: m["damping_ratios"].append(0.1), ("modal_model", "damping_ratios"), "one per"),
        (lambda m: m["stations"].__setitem__(2, 1.0), ("modal_model", "stations"), "stations[2]"),
        (lambda m: m["stations"].__setitem__(0, 0.5), ("modal_model", "stations"), "at 0 m"),
        (lambda m: m["frequencies"].reverse(), ("modal_model", "frequencies"), "ascending"),
        (lambda m: m["shapes"][0].__setitem__(1, "nan"), ("modal_model", "shapes", 0, 1), ""),
        (lambda m: m["modal_masses"].__setitem__(0, -1.0), ("modal_model", "modal_masses", 0), ""),
        (lambda m: m["stations"].__setitem__(4, 9.0), ("modal_model",), "`beam.length`"),
    ],
)
def test_bad_modal_models_name_the_field(change: Any, loc: tuple[Any, ...], words: str) -> None:
    body = _body()
    change(body["modal_model"])
    with pytest.raises(ValidationError) as err:
        Scenario.model_validate(body)
    first = err.value.errors()[0]
    assert first["loc"][: len(loc)] == loc
    assert words in first["msg"]


def test_a_modal_model_replaces_spans_supports_and_caps_the_modes() -> None:
    body = _body()
    body["beam"]["supports"] = ["clamped", "pinned"]
    with pytest.raises(ValidationError, match=r"leave out `beam\.spans`"):
        Scenario.model_validate(body)
    body = _body()
    body["modes"] = 6  # the model has 4
    with pytest.raises(ValidationError, match="6 modes asked, but the modal model has 4") as err:
        Scenario.model_validate(body)
    assert err.value.errors()[0]["loc"] == ("modes",)
    del body["modes"]
    assert Scenario.model_validate(body).mode_count == 4
    body["modes"] = "auto"
    assert Scenario.model_validate(body).mode_cap == 4


def test_element_crossings_are_bounded() -> None:
    body = _body()
    stations = MAX_CROSSINGS // 10 + 1
    x = np.linspace(0.0, body["beam"]["length"], stations)
    model = body["modal_model"]
    model.update(stations=x.tolist(), shapes=[np.sin(x).tolist()] * 4, slopes=None)
    body["loads"] = body["loads"] * 10
    with pytest.raises(ValidationError, match="element crossings") as err:
        Scenario.model_validate(body)
    assert err.value.errors()[0]["loc"] == ("loads",)
