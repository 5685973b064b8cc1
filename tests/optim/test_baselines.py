"""The classical tunings: their formulas, and each against the optimum it claims (the
fixed points, a brute-force H-infinity search, a quadrature H2 minimum)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from optim.baselines import (
    damped_hinf,
    den_hartog,
    force_response_peak,
    nishihara_asami_hinf,
    warburton_h2,
)
from solver import Absorber, Subsystem


def test_den_hartog_formula() -> None:
    sub = Subsystem(mass=300.0, stiffness=54675.0, damping=40.5, position=15.0)
    ab = den_hartog(sub, 15.0)
    mu = 15.0 / 300.0
    omega_a = math.sqrt(ab.stiffness / ab.mass)
    assert omega_a / math.sqrt(54675.0 / 300.0) == pytest.approx(1 / (1 + mu), rel=1e-12)
    natural = math.sqrt(54675.0 / 300.0)
    zeta = ab.damping / (2 * ab.mass * natural)  # Den Hartog's convention: the subsystem's
    assert zeta == pytest.approx(math.sqrt(3 * mu / (8 * (1 + mu) ** 3)), rel=1e-12)
    zeta_a = ab.damping / (2 * ab.mass * omega_a)  # the same, relative to the absorber's own
    assert zeta_a == pytest.approx(math.sqrt(3 * mu / (8 * (1 + mu))), rel=1e-12)


@pytest.mark.parametrize("mu", [0.01, 0.05, 0.1, 0.2])
def test_den_hartog_flattens_the_response_at_the_fixed_points(mu: float) -> None:
    """The fixed-point theory, independently of the formula: on an undamped subsystem every
    absorber of the optimal frequency ratio passes through two fixed points of height
    ``sqrt(1 + 2 / mu)`` (Den Hartog 1956, sec. 3.3), so the response's peak is at least that;
    Den Hartog's damping brings the peak down to it within 0.33 % for mu <= 0.2. (Damping
    taken relative to the absorber's frequency, 1 + mu too low, leaves it 6.2 % above at
    mu = 0.2.)"""
    sub = Subsystem(mass=300.0, stiffness=54675.0, damping=0.0, position=15.0)
    ab = den_hartog(sub, mu * sub.mass)
    natural = math.sqrt(sub.stiffness / sub.mass)
    w = np.linspace(0.5, 1.5, 200_001) * natural
    a = ab.stiffness + 1j * w * ab.damping  # the absorber's spring and dashpot
    z = sub.stiffness - sub.mass * w**2 + a - a**2 / (a - ab.mass * w**2)
    peak = float(np.abs(sub.stiffness / z).max())  # dynamic over static displacement
    fixed = math.sqrt(1 + 2 / mu)
    assert fixed * (1 - 1e-6) <= peak <= fixed * 1.0033


def test_den_hartog_rejects_bad_mass() -> None:
    sub = Subsystem(mass=300.0, stiffness=54675.0, damping=40.5, position=15.0)
    with pytest.raises(ValueError, match="`mass`"):
        den_hartog(sub, 0.0)


def _gain(mu: float, zeta1: float, f: NDArray, zeta: NDArray, w: NDArray) -> NDArray:
    """``|K1 X1 / F|`` of a subsystem (M1 = K1 = 1, damping ratio `zeta1`) with an absorber
    of mass ratio `mu`, frequency ratio `f`, damping ratio `zeta` against its own frequency,
    at frequencies `w` (broadcast), written here from the equations of motion alone."""
    k = mu * f**2
    c = 2.0 * mu * zeta * f
    det = (1 - w**2 + 1j * w * 2 * zeta1 + k + 1j * w * c) * (k + 1j * w * c - mu * w**2) - (
        k + 1j * w * c
    ) ** 2
    return np.abs((k + 1j * w * c - mu * w**2) / det)


def _peak_of(mu: float, zeta1: float, f: float, zeta: float) -> float:
    """The largest gain over frequency: the largest of 20,001 frequencies, each local maximum
    then resampled finely around it (2,001 frequencies over two spacings), twice."""
    w = np.linspace(0.4, 1.6, 20_001)
    g = _gain(mu, zeta1, np.array(f), np.array(zeta), w)
    best = float(g.max())
    for i in np.flatnonzero((g[1:-1] >= g[:-2]) & (g[1:-1] >= g[2:])) + 1:
        lo, hi = w[i - 1], w[i + 1]
        for _ in range(2):
            fine = np.linspace(lo, hi, 2001)
            gf = _gain(mu, zeta1, np.array(f), np.array(zeta), fine)
            k = int(np.argmax(gf))
            best = max(best, float(gf[k]))
            lo, hi = fine[max(k - 1, 0)], fine[min(k + 1, 2000)]
    return best


def _brute_hinf(mu: float, zeta1: float) -> tuple[float, float, float]:
    """The least peak over (frequency ratio, damping ratio): the best of a 41 x 41 grid over
    a wide box, then Nelder-Mead from it on `_peak_of`."""
    from scipy.optimize import minimize

    w = np.linspace(0.4, 1.6, 4001)
    f = np.linspace(0.6, 1.1, 41)[:, None, None]
    z = np.linspace(0.01, 0.6, 41)[None, :, None]
    coarse = np.concatenate([_gain(mu, zeta1, f[i : i + 1], z, w).max(axis=2) for i in range(41)])
    i, j = np.unravel_index(np.argmin(coarse), coarse.shape)
    found = minimize(
        lambda p: _peak_of(mu, zeta1, p[0], p[1]) if min(p) > 0 else np.inf,
        [float(f[i, 0, 0]), float(z[0, j, 0])],
        method="Nelder-Mead",
        options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 4000},
    )
    return float(found.x[0]), float(found.x[1]), float(found.fun)


def _ratios(sub: Subsystem, ab: Absorber) -> tuple[float, float]:
    natural = math.sqrt(sub.stiffness / sub.mass)
    omega_a = math.sqrt(ab.stiffness / ab.mass)
    return omega_a / natural, ab.damping / (2 * ab.mass * omega_a)


@pytest.mark.parametrize("mu", [0.02, 0.1])
def test_nishihara_asami_is_the_undamped_hinf_optimum(mu: float) -> None:
    """Its closed form (Nishihara and Asami 2002) is where a brute-force search of the peak
    finds the optimum: the peaks agree to 1e-6, the ratios to 1e-4 (the optimum is a corner
    of two equal peaks, flat to first order along it)."""
    sub = Subsystem(mass=1.0, stiffness=1.0, damping=0.0, position=0.0)
    f, zeta = _ratios(sub, nishihara_asami_hinf(sub, mu))
    fb, zb, best = _brute_hinf(mu, 0.0)
    assert _peak_of(mu, 0.0, f, zeta) == pytest.approx(best, rel=1e-6)
    assert (f, zeta) == pytest.approx((fb, zb), rel=1e-4)


def test_damped_hinf_against_a_brute_force_optimum() -> None:
    """A damped subsystem (2 % of critical): `damped_hinf`'s peak is the brute-force least
    peak to 1e-6, and below Nishihara-Asami's (tuned for no damping); with no damping it is
    Nishihara-Asami's."""
    mu, zeta1 = 0.05, 0.02
    sub = Subsystem(mass=300.0, stiffness=54675.0, damping=0.0, position=15.0)
    damped = sub.model_copy(update={"damping": 2 * zeta1 * math.sqrt(300.0 * 54675.0)})
    ab = damped_hinf(damped, mu * 300.0)
    _, _, best = _brute_hinf(mu, zeta1)
    assert force_response_peak(damped, ab) == pytest.approx(best, rel=1e-6)
    assert force_response_peak(damped, ab) < force_response_peak(
        damped, nishihara_asami_hinf(damped, mu * 300.0)
    )
    assert _ratios(sub, damped_hinf(sub, 15.0)) == pytest.approx(
        _ratios(sub, nishihara_asami_hinf(sub, 15.0)), rel=1e-6
    )


@pytest.mark.parametrize("mu", [0.02, 0.1])
def test_warburton_is_the_white_noise_h2_optimum(mu: float) -> None:
    """Its closed form (Warburton 1982) minimises the mean square displacement under a
    white-noise force: the integral of the gain squared, by quadrature, minimised by
    Nelder-Mead, lands on it to 1e-6."""
    from scipy.integrate import quad
    from scipy.optimize import minimize

    sub = Subsystem(mass=1.0, stiffness=1.0, damping=0.0, position=0.0)

    def h2(p: NDArray) -> float:
        def g2(w: float) -> float:
            return float(_gain(mu, 0.0, p[0], p[1], np.array(w)) ** 2)

        return quad(g2, 0, 60, limit=4000, points=[0.8, 0.9, 1.0, 1.1], epsabs=1e-14)[0]

    found = minimize(
        h2, [0.9, 0.15], method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-15}
    )
    assert _ratios(sub, warburton_h2(sub, mu)) == pytest.approx(tuple(found.x), rel=1e-6)


def test_classical_tunings_follow_their_stated_conventions() -> None:
    """Each formula as published, its damping ratio against the absorber's own frequency."""
    sub = Subsystem(mass=300.0, stiffness=54675.0, damping=40.5, position=15.0)
    mu = 0.1
    f, zeta = _ratios(sub, warburton_h2(sub, 30.0))
    assert f == pytest.approx(math.sqrt(1 + mu / 2) / (1 + mu), rel=1e-14)
    assert zeta == pytest.approx(
        math.sqrt(mu * (4 + 3 * mu) / (8 * (1 + mu) * (2 + mu))), rel=1e-14
    )
    f, zeta = _ratios(sub, nishihara_asami_hinf(sub, 30.0))
    assert (f, zeta) == pytest.approx((0.9090582929085369, 0.1854698362312394), rel=1e-14)
    with pytest.raises(ValueError, match="`mass`"):
        warburton_h2(sub, -1.0)
