"""The casadi twin against the numpy closed form: values and derivatives."""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np
import pytest

from optim.evaluate import with_absorber
from optim.twin import CHANNELS, LEVELS, Twin
from solver import closed_form
from solver.peaks import sample
from solver.system import modal_model_of
from tests.optim.problems import crane_cab

#: Output channel of `solver.closed_form.Segment` for each twin channel.
INDEX = {name: 1 + i for i, name in enumerate(CHANNELS[:4])} | {"absorber_stroke": 5}
DESIGN = np.array([15.0, 2500.0, 60.0])


def _numpy(problem: object, design: np.ndarray, times: np.ndarray) -> np.ndarray:
    scn = with_absorber(problem.scenarios[0], 0, tuple(design))  # type: ignore[attr-defined]
    return sample(closed_form.segments(scn), times)


@pytest.fixture(scope="module")
def setup() -> tuple[object, Twin, ca.Function, np.ndarray]:
    p = crane_cab()
    tw = Twin(p)
    smp = [tw.grid(0, extra=[3.3, 11.7])]
    return p, tw, tw.function(list(CHANNELS), smp), smp[0].global_times()


def test_values_match_numpy(setup: tuple[object, Twin, ca.Function, np.ndarray]) -> None:
    p, _, fun, times = setup
    got = [np.array(v).ravel() for v in fun(np.log(DESIGN))]
    ref = _numpy(p, DESIGN, times)
    for name, g in zip(CHANNELS, got, strict=True):
        r = ref[INDEX[name]]
        np.testing.assert_allclose(g, r, rtol=0, atol=1e-9 * np.abs(r).max(), err_msg=name)


def _assert_jacobian(
    fun: ca.Function, values: Callable[[np.ndarray], list[np.ndarray]], h: float, rtol: float
) -> None:
    """The twin's AD Jacobian at log(DESIGN) against central differences of `values`
    (per channel, in `CHANNELS` order) with step h, to `rtol` of each column's largest."""
    z = ca.MX.sym("z", 3)
    jac = ca.Function("J", [z], [ca.jacobian(o, z) for o in fun(z)])
    z0 = np.log(DESIGN)
    J = [np.array(j) for j in jac(z0)]
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        up, down = values(z0 + e), values(z0 - e)
        for name, jk, u, d in zip(CHANNELS, J, up, down, strict=True):
            fd = (u - d) / (2 * h)
            np.testing.assert_allclose(
                jk[:, k], fd, rtol=0, atol=rtol * np.abs(fd).max(), err_msg=name
            )


def test_gradients_match_finite_differences(
    setup: tuple[object, Twin, ca.Function, np.ndarray],
) -> None:
    p, _, fun, times = setup

    def numpy_values(z: np.ndarray) -> list[np.ndarray]:
        ref = _numpy(p, np.exp(z), times)
        return [ref[INDEX[name]] for name in CHANNELS]

    _assert_jacobian(fun, numpy_values, 1e-5, 1e-6)


def test_twin_rejects_two_way() -> None:
    p = crane_cab()
    scn = p.scenarios[0].model_copy(update={"coupling": "two_way"})
    with pytest.raises(ValueError, match="coupled both ways"):
        Twin(p.model_copy(update={"scenarios": [scn]}))


def test_parametric_slots_hold_any_samples(
    setup: tuple[object, Twin, ca.Function, np.ndarray],
) -> None:
    """One parametric Function serves other sample times; empty slots give exactly 0."""
    p, tw, _, _ = setup
    smp = [tw.at(0, [0.0, 1.25, 7.5, 7.5 + 1e-9, 14.0, 21.333])]
    need = tw.layout(smp)
    layout = tuple(tuple(n + 3 for n in slots) for slots in need)
    fun = tw.parametric(list(CHANNELS), layout)
    got = [np.array(v).ravel() for v in fun.call([np.log(DESIGN), tw.parameters(smp, layout)])]
    used = np.concatenate([np.arange(c) < n for n, c in zip(need[0], layout[0], strict=True)])
    ref = _numpy(p, DESIGN, smp[0].global_times())
    for name, g in zip(CHANNELS, got, strict=True):
        r = ref[INDEX[name]]
        np.testing.assert_allclose(g[used], r, rtol=0, atol=1e-9 * np.abs(r).max(), err_msg=name)
        assert (g[~used] == 0).all(), name
    with pytest.raises(ValueError, match="slots"):
        tw.parameters(smp, tuple(tuple(max(0, n - 1) for n in slots) for slots in need))


def test_samples_are_quantised_and_placed_once() -> None:
    """A time on a segment boundary belongs to the later segment; times round to the quantum."""
    tw = Twin(crane_cab())
    (start, _, _), (start2, _, _) = tw.bases[0][:2]
    smp = tw.at(0, [start2, start2, start + 0.3])
    assert [t.size for t in smp.ticks] == [1, 1]
    assert smp.start[1] == start2 and smp.ticks[1][0] == 0
    assert abs(smp.global_times()[0] - (start + 0.3)) <= smp.quantum[0]
    assert smp.quantum == [max(x for _, x, _ in tw.bases[0]) / 2**LEVELS] * 2


def test_scenarios_sharing_a_subsystem_share_one_ladder() -> None:
    """Two load speeds: one ladder (the slower transit's quantum) serves both scenarios."""
    p = crane_cab()
    scn = p.scenarios[0]
    fast = scn.model_copy(
        update={"loads": [scn.loads[0].model_copy(update={"speed": 4.0})], "duration": 18.0}
    )
    p = p.model_copy(update={"scenarios": [scn, fast]})
    tw = Twin(p)
    assert tw.group == [0, 0] and tw.quantum[0] == tw.quantum[1]
    smp = [tw.grid(i, extra=[2.2, 9.9]) for i in range(2)]
    got = [np.array(v).ravel() for v in tw.function(list(CHANNELS), smp).call([np.log(DESIGN)])]
    sizes = [s.global_times().size for s in smp]
    for i, s in enumerate(smp):
        one = p.model_copy(update={"scenarios": [p.scenarios[i]]})
        ref = _numpy(one, DESIGN, s.global_times())
        rows = slice(sum(sizes[:i]), sum(sizes[: i + 1]))
        for name, g in zip(CHANNELS, got, strict=True):
            r = ref[INDEX[name]]
            np.testing.assert_allclose(
                g[rows], r, rtol=0, atol=1e-9 * np.abs(r).max(), err_msg=f"{i} {name}"
            )


@pytest.fixture(scope="module")
def moving_mass() -> tuple[object, Twin, ca.Function, np.ndarray]:
    """The crane cab under moving_mass: the twin on the fitted base motion."""
    p = crane_cab()
    p = p.model_copy(
        update={"scenarios": [p.scenarios[0].model_copy(update={"load_model": "moving_mass"})]}
    )
    tw = Twin(p)
    smp = [tw.grid(0, extra=[3.3, 11.7])]
    return p, tw, tw.function(list(CHANNELS), smp), smp[0].global_times()


def test_moving_mass_twin_matches_the_collocation(
    moving_mass: tuple[object, Twin, ca.Function, np.ndarray],
) -> None:
    """On the fitted base motion the twin's histories are the full model's within its
    promise: the fit's 1e-6 of the base motion's peak, on the collocation's series."""
    from solver import Absorber, simulate

    p, tw, fun, times = moving_mass
    scn = p.scenarios[0].with_absorber(0, Absorber(mass=15.0, stiffness=2500.0, damping=60.0))  # type: ignore[attr-defined]
    res = simulate(scn, samples=2001)
    assert res.series is not None
    got = np.array(fun(np.log(DESIGN))[3]).ravel()  # relative displacement
    ref = np.interp(times, res.series.time, res.series.subsystems[0].relative_displacement)
    y_peak = res.subsystems[0].peaks.beam_deflection.value
    # the series are sampled (2001 points): compare where both are, to the fit's promise
    on = np.isin(np.round(times, 9), np.round(res.series.time, 9))
    assert on.sum() >= 2
    np.testing.assert_allclose(got[on], ref[on], rtol=0, atol=4e-6 * y_peak)
    assert tw.agreement > 0


def test_moving_mass_twin_gradients_match_finite_differences(
    moving_mass: tuple[object, Twin, ca.Function, np.ndarray],
) -> None:
    _, _, fun, _ = moving_mass
    _assert_jacobian(fun, lambda z: [np.array(v).ravel() for v in fun(z)], 1e-6, 1e-5)


@pytest.mark.parametrize("riding", [False, True])
def test_values_match_numpy_on_an_imported_model(riding: bool) -> None:
    """An imported modal model's base motion holds powers of time (a cubic per element;
    riding, times the beam's poles): the twin's particular response takes the transfer
    function's derivatives, ``binom(q, j) H^(j)(s)``, and meets the closed form."""
    p = crane_cab()
    scn = p.scenarios[0].model_copy(update={"load_model": "linear_inertia", "modes": 6})
    scn = scn.model_copy(update={"modal_model": modal_model_of(scn, 13)})
    if riding:
        sub = scn.subsystems[0].model_copy(update={"position": None, "on_load": 0})
        scn = scn.model_copy(update={"subsystems": [sub]})
    p = p.model_copy(update={"scenarios": [scn]})
    tw = Twin(p)
    smp = [tw.grid(0, extra=[3.3, 11.7])]
    got = [np.array(v).ravel() for v in tw.function(list(CHANNELS), smp)(np.log(DESIGN))]
    times = smp[0].global_times()
    ref = _numpy(p, DESIGN, times)
    # where the riding cab steps off the beam its acceleration jumps (the damper sees Y' drop
    # to 0): a sample there belongs to either side, so the comparison leaves it out
    ends = np.array([start + length for start, length, _ in tw.bases[0]])
    keep = np.abs(times[:, None] - ends[None, :]).min(axis=1) > 2 * tw.quantum[0]
    keep |= not riding
    for name, g in zip(CHANNELS, got, strict=True):
        r = ref[INDEX[name]]
        np.testing.assert_allclose(
            g[keep], r[keep], rtol=0, atol=1e-9 * np.abs(r).max(), err_msg=name
        )
    assert keep.sum() >= times.size - 2 * len(ends)  # (a sample either side of each end)
