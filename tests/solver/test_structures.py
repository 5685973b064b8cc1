"""Beams beyond one pinned-pinned span: clamped and free ends, continuous spans.

The modes against the exact frequency equations (Blevins' table in tests/data), against an
independent formulation of continuous beams (slope-deflection with dynamic stiffness) and a
finite-element model; the closed form against the time integration on seeded random
structures, every peak to 1e-6.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest
import scipy.linalg
from pydantic import ValidationError

from solver import Scenario, simulate
from solver.models import Beam
from solver.modes import beam_modes
from tests.solver.test_random_scenarios import assert_same_peaks, random_beam, random_subsystems

#: ``E I / (rho A)`` of the unit test beams, m^4/s^2.
UNIT = 1.0


@pytest.mark.parametrize(
    ("supports", "key"),
    [(("clamped", "clamped"), "clamped_clamped"), (("clamped", "free"), "clamped_free")],
)
def test_single_span_wavenumbers(
    supports: tuple[str, str], key: str, references: dict[str, Any]
) -> None:
    ref = references["beam_wavenumbers"][key]["roots"]
    for length in (1.0, 7.3):
        got = beam_modes(len(ref), (length,), supports, UNIT).beta * length
        np.testing.assert_allclose(got, ref, rtol=1e-12)
    # the mirror image has the same frequencies
    flipped = beam_modes(len(ref), (1.0,), supports[::-1], UNIT).beta
    np.testing.assert_allclose(flipped, ref, rtol=1e-12)


def test_two_equal_spans(references: dict[str, Any]) -> None:
    """Antisymmetric modes are each span's pinned-pinned ones, symmetric ones its
    clamped-pinned ones."""
    pinned = np.pi * np.arange(1, 6)
    clamped_pinned = np.array(references["beam_wavenumbers"]["clamped_pinned"]["roots"])
    want = np.sort(np.concatenate([pinned, clamped_pinned]))
    length = 4.0
    got = beam_modes(10, (length, length), ("pinned", "pinned"), UNIT).beta * length
    np.testing.assert_allclose(got, want, rtol=1e-12)


def _slope_deflection(beta: float, spans: tuple[float, ...]) -> float:
    """Determinant of the joint rotations' dynamic stiffness of a continuous beam pinned at
    every support: member end moments ``(EI / l) (F theta_near + G theta_far)`` (Wittrick and
    Williams' stability functions); zero at the natural frequencies."""
    K = np.zeros((len(spans) + 1, len(spans) + 1))
    for k, h in enumerate(spans):
        x = beta * h
        d = 1.0 - np.cos(x) * np.cosh(x)
        F = x * (np.sin(x) * np.cosh(x) - np.cos(x) * np.sinh(x)) / d
        G = x * (np.sinh(x) - np.sin(x)) / d
        K[k : k + 2, k : k + 2] += np.array([[F, G], [G, F]]) / h
    return float(np.linalg.det(K))


def _finite_elements(spans: tuple[float, ...], supports: tuple[str, str]) -> Any:
    """Wavenumbers (1/m) of a cubic Hermite finite-element model of the beam, elements of
    about 1/150 of its length (finer ones lose to roundoff what they gain: the stiffness
    matrix's condition grows as the inverse fourth power of the element)."""
    counts = [max(10, round(150 * h / sum(spans))) for h in spans]
    nodes = np.concatenate(
        [[0.0]] + [np.cumsum(spans)[k] - h + h * np.arange(1, c + 1) / c
                   for k, (h, c) in enumerate(zip(spans, counts, strict=True))]
    )  # fmt: skip
    n = 2 * nodes.size
    K, M = np.zeros((n, n)), np.zeros((n, n))
    for e in range(nodes.size - 1):
        h = nodes[e + 1] - nodes[e]
        k = np.array(
            [[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
             [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]]
        ) / h**3  # fmt: skip
        m = h / 420 * np.array(
            [[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
             [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]]
        )  # fmt: skip
        dofs = slice(2 * e, 2 * e + 4)
        K[dofs, dofs] += k
        M[dofs, dofs] += m
    fixed = {2 * int(c) for c in np.cumsum(counts)[:-1]}  # deflection at the supports
    for end, node in zip(supports, (0, nodes.size - 1), strict=True):
        fixed |= {"pinned": {2 * node}, "clamped": {2 * node, 2 * node + 1}, "free": set()}[end]
    keep = [i for i in range(n) if i not in fixed]
    lam = scipy.linalg.eigh(K[np.ix_(keep, keep)], M[np.ix_(keep, keep)], eigvals_only=True)
    return np.sqrt(np.sqrt(lam))


@pytest.mark.parametrize("spans", [(1.0, 1.3, 0.7), (3.0, 1.0), (2.0, 2.5, 2.0, 0.5)])
def test_continuous_beams_against_slope_deflection(spans: tuple[float, ...]) -> None:
    """Each wavenumber zeroes the slope-deflection determinant (a sign change within 1e-10 of
    it), and a finite-element model (to 1e-5) finds no mode in between."""
    beta = beam_modes(8, spans, ("pinned", "pinned"), UNIT).beta
    for b in beta:
        lo, hi = (
            _slope_deflection(b * (1 - 1e-10), spans),
            _slope_deflection(b * (1 + 1e-10), spans),
        )
        assert lo * hi < 0.0, b
    fem = _finite_elements(spans, ("pinned", "pinned"))[:8]
    np.testing.assert_allclose(beta, fem, rtol=1e-5)


@pytest.mark.parametrize(
    ("spans", "supports"),
    [((1.0, 1.3, 0.7), ("clamped", "free")), ((2.0, 3.0), ("free", "clamped")),
     ((0.5, 2.0, 0.5), ("free", "free")), ((1.0,), ("clamped", "pinned"))],
)  # fmt: skip
def test_shapes_against_finite_elements(
    spans: tuple[float, ...], supports: tuple[str, str]
) -> None:
    """Frequencies against the finite elements; shapes orthonormal (``integral phi_i phi_j =
    L / 2 delta_ij``), meeting their end conditions, continuous in slope and moment over the
    supports."""
    modes = beam_modes(8, spans, supports, UNIT)
    np.testing.assert_allclose(modes.beta, _finite_elements(spans, supports)[:8], rtol=1e-5)
    length = sum(spans)
    x, w = np.polynomial.legendre.leggauss(400)
    edges = np.concatenate([[0.0], np.cumsum(spans)])
    gram = np.zeros((8, 8))
    for a, b in itertools.pairwise(edges):
        pts = a + (b - a) * (x + 1) / 2
        phi = modes.shapes(pts)
        gram += (phi * (w * (b - a) / 2)) @ phi.T
    np.testing.assert_allclose(gram, np.eye(8) * length / 2, atol=1e-10 * length)
    scale = modes.beta[:, None] ** np.arange(4)  # value, slope, moment, shear over beta^k
    for end, x_end in zip(supports, (0.0, length), strict=True):
        d = np.stack([modes.derivative(x_end, k) for k in range(4)], axis=1) / scale
        zero = {"pinned": [0, 2], "clamped": [0, 1], "free": [2, 3]}[end]
        np.testing.assert_allclose(d[:, zero], 0.0, atol=1e-9)
    for s in modes.breaks:
        np.testing.assert_allclose(modes.shapes(s), 0.0, atol=1e-12)
        for k in (1, 2):
            left, right = modes.derivative(s - 1e-12, k), modes.derivative(s + 1e-12, k)
            np.testing.assert_allclose(left / scale[:, k], right / scale[:, k], atol=1e-9)


@pytest.mark.parametrize("supports", [("free", "free"), ("pinned", "pinned")])
def test_clusters_of_close_modes_are_all_found(supports: tuple[str, str]) -> None:
    """Ten equal spans: clusters of ten modes each, and the two overhangs' modes 1e-4 apart,
    closer than the bracketing grid; the finite elements (to their 1e-4 at 20 modes) find no
    other."""
    spans = (1.0,) * 10
    beta = beam_modes(20, spans, supports, UNIT).beta
    np.testing.assert_allclose(beta, _finite_elements(spans, supports)[:20], rtol=1e-4)
    assert np.all(np.diff(beta) > 0.0)


def test_spans_too_short_to_resolve_are_refused() -> None:
    with pytest.raises(ValidationError, match=r"less than 0\.001 of the length"):
        Beam(
            length=10.0, youngs_modulus=2e11, second_moment_of_area=1e-5,
            cross_section_area=1e-2, density=7850.0, spans=[1e-5, 10.0 - 1e-5],
        )  # fmt: skip


def test_many_modes_keep_their_precision() -> None:
    """500 modes over three spans: still orthonormal (the decaying exponentials stand in for
    cosh and sinh), the wavenumbers strictly increasing."""
    spans = (10.0, 12.0, 8.0)
    modes = beam_modes(500, spans, ("clamped", "free"), UNIT)
    assert np.all(np.diff(modes.beta) > 0.0)
    x, w = np.polynomial.legendre.leggauss(16)
    norms = np.zeros(500)
    for a in np.arange(0.0, 30.0, 0.05):  # panels of a quarter of the shortest wavelength
        phi = modes.shapes(a + 0.025 * (x + 1.0))
        norms += (phi**2) @ (0.025 * w)
        assert np.abs(phi).max() < 3.0
    np.testing.assert_allclose(norms / 15.0, 1.0, rtol=1e-9)


def test_one_pinned_span_is_the_v1_beam() -> None:
    """Given as one span, a pinned-pinned beam keeps the sines, bit for bit."""
    base = random_structure(0).model_dump()
    base["beam"].update(spans=None, supports=("pinned", "pinned"))
    spelled = {**base, "beam": {**base["beam"], "spans": [base["beam"]["length"]]}}
    a, b = simulate(Scenario.model_validate(base)), simulate(Scenario.model_validate(spelled))
    assert a.model_dump(exclude={"solver"}) == b.model_dump(exclude={"solver"})


def random_structure(seed: int) -> Scenario:
    """A random beam of 1-3 spans with random (stable) ends, loads, fixed and riding
    subsystems (some over a support), moving force or linear inertia, one- or two-way."""
    rng = np.random.default_rng(2000 + seed)
    spans = rng.uniform(3.0, 12.0, int(rng.integers(1, 4)))
    ends = ["pinned", "clamped", "free"]
    while True:
        supports = [str(rng.choice(ends)), str(rng.choice(ends))]
        fixed = len(spans) - 1 + sum(s == "pinned" for s in supports)
        if "clamped" in supports or fixed >= 2:
            break
    length = float(spans.sum())
    loads = [
        {"mass": rng.uniform(10, 500), "speed": rng.uniform(2, 15), "entry_time": rng.uniform(0, 1)}
        for _ in range(rng.integers(1, 3))
    ]
    two_way = rng.random() < 0.5
    subs = random_subsystems(rng, length, len(loads))
    if two_way:  # the closed form couples fixed subsystems
        for sub in subs:
            if "on_load" in sub:
                del sub["on_load"]
                sub["position"] = float(rng.choice([spans[0], rng.uniform(0, length)]))
    last = max(ld["entry_time"] + length / ld["speed"] for ld in loads)
    return Scenario.model_validate(
        {
            "beam": {**random_beam(rng, length), "spans": spans.tolist(), "supports": supports},
            "loads": loads,
            "subsystems": subs,
            "load_model": str(rng.choice(["moving_force", "linear_inertia"])),
            "coupling": "two_way" if two_way else "one_way",
            "modes": int(rng.integers(3, 6)),
            "duration": float(last + rng.choice([0.0, rng.uniform(0.5, 2)])),
        }
    )


@pytest.mark.parametrize("seed", [0, 1, 2, 6, 8, 9])
def test_random_structure_against_time_integration(seed: int) -> None:
    scn = random_structure(seed)
    fast, ref = simulate(scn), simulate(scn, method="time_integration")
    assert fast.solver.method == "closed_form"
    np.testing.assert_allclose(
        fast.beam.natural_frequencies, ref.beam.natural_frequencies, rtol=0.0
    )
    # (the floor: a mount over a support moves by roundoff, 1e-14 of the span's motion)
    assert_same_peaks(fast, ref, 1e-12)


def test_moving_mass_on_a_continuous_beam_takes_the_time_integration() -> None:
    scn = random_structure(1).model_copy(update={"load_model": "moving_mass", "modes": 3})
    res = simulate(scn)
    assert res.solver.method == "time_integration"
    light = scn.model_copy(
        update={"loads": [ld.model_copy(update={"mass": 1e-6}) for ld in scn.loads]}
    )
    force = light.model_copy(update={"load_model": "moving_force"})
    a, b = simulate(light), simulate(force)  # a vanishing mass: the moving force's response,
    # over its weight (both scale with it)
    assert a.beam.midspan_deflection.value == pytest.approx(
        b.beam.midspan_deflection.value, rel=1e-6
    )


@pytest.mark.parametrize(
    ("beam", "field", "words"),
    [
        ({"supports": ["free", "free"]}, "supports", "rigid body"),
        ({"supports": ["pinned", "free"]}, "supports", "rigid body"),
        ({"supports": ["free", "free"], "spans": [4.0, 6.0]}, "supports", "rigid body"),
        ({"spans": [4.0, 5.0]}, "spans", "differs from `length`"),
        ({"spans": []}, "spans", "at least 1"),
        ({"spans": [4.0, -6.0]}, "spans", "greater than 0"),
        ({"supports": ["pinned"]}, "supports", "give 2 items"),
        ({"supports": ["pinned", "welded"]}, "supports", "'pinned', 'clamped' or 'free'"),
    ],
)
def test_bad_layouts_name_the_field(beam: dict[str, Any], field: str, words: str) -> None:
    body = random_structure(0).model_dump(mode="json")
    body["beam"].update(length=10.0, spans=None, supports=["pinned", "pinned"])
    body["beam"].update(beam)
    body["subsystems"] = [{"mass": 1.0, "stiffness": 1e3, "damping": 1.0, "position": 1.0}]
    with pytest.raises(ValidationError) as err:
        Scenario.model_validate(body)
    errors = err.value.errors()
    assert errors[0]["loc"][:2] == ("beam", field)
    assert words in errors[0]["msg"]


def test_free_free_over_two_supports_is_stable() -> None:
    """Overhangs at both ends: two support points hold the beam."""
    body = random_structure(0).model_dump(mode="json")
    body["beam"].update(length=10.0, spans=[2.0, 6.0, 2.0], supports=["free", "free"])
    body["subsystems"] = [{"mass": 1.0, "stiffness": 1e3, "damping": 1.0, "position": 0.0}]
    res = simulate(Scenario.model_validate({**body, "load_model": "moving_force"}))
    assert res.subsystems[0].peaks.beam_deflection.value > 0.0
