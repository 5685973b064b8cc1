"""Classical absorber tunings used as baselines, each with its damping convention stated:
Den Hartog's ratio is to ``2 m Omega`` (the subsystem's frequency), the others' to
``2 m omega_A`` (the absorber's own)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize, minimize_scalar

from optim.errors import OptimError
from optim.problem import DesignProblem, SubsystemAbsorberRef, Tuned
from solver.models import Absorber, Scenario, Subsystem
from solver.system import modes_of


def den_hartog(subsystem: Subsystem, mass: float) -> Absorber:
    """Den Hartog's tuning of an absorber of `mass` (kg) on `subsystem` on a rigid base.

    With ``mu = mass / M1`` and ``Omega = sqrt(K1 / M1)`` the subsystem's undamped natural
    frequency (rad/s): frequency ratio ``f = 1 / (1 + mu)``, absorber frequency ``f Omega``,
    and ``c = 2 m Omega zeta`` with ``zeta = sqrt(3 mu / (8 (1 + mu)^3))`` (Den Hartog,
    Mechanical Vibrations, 1956, sec. 3.3: the ratio is to the critical damping ``2 m Omega``
    of the absorber's mass at the *subsystem's* frequency; relative to the absorber's own
    frequency it is ``sqrt(3 mu / (8 (1 + mu)))``).
    """
    mu = _mass_ratio(subsystem, mass)
    natural = math.sqrt(subsystem.stiffness / subsystem.mass)
    omega = natural / (1.0 + mu)
    zeta = math.sqrt(3.0 * mu / (8.0 * (1.0 + mu) ** 3))
    return Absorber(mass=mass, stiffness=mass * omega**2, damping=2.0 * zeta * mass * natural)


def _mass_ratio(subsystem: Subsystem, mass: float) -> float:
    """``mu = mass / M1``; an `OptimError` naming `mass` unless it is finite and positive."""
    if not (math.isfinite(mass) and mass > 0):
        raise OptimError(f"`mass` must be finite and positive, got {mass}")
    return mass / subsystem.mass


def _absorber(subsystem: Subsystem, mass: float, ratio: float, zeta: float) -> Absorber:
    """The absorber of `mass` (kg) at `ratio` times the subsystem's undamped frequency, with
    damping ratio `zeta` taken against its own frequency: ``c = 2 zeta m f Omega``."""
    omega = ratio * math.sqrt(subsystem.stiffness / subsystem.mass)
    return Absorber(mass=mass, stiffness=mass * omega**2, damping=2.0 * zeta * mass * omega)


def warburton_h2(subsystem: Subsystem, mass: float) -> Absorber:
    """Warburton's H2 optimum (Earthquake Eng. Struct. Dyn. 10, 381, 1982, table I): the least
    mean square displacement of an undamped subsystem under a white-noise force. With
    ``mu = mass / M1``: frequency ratio ``f = sqrt(1 + mu / 2) / (1 + mu)``, damping ratio
    against the absorber's own frequency ``sqrt(mu (4 + 3 mu) / (8 (1 + mu) (2 + mu)))``."""
    mu = _mass_ratio(subsystem, mass)
    ratio = math.sqrt(1.0 + mu / 2.0) / (1.0 + mu)
    zeta = math.sqrt(mu * (4.0 + 3.0 * mu) / (8.0 * (1.0 + mu) * (2.0 + mu)))
    return _absorber(subsystem, mass, ratio, zeta)


def nishihara_asami_hinf(subsystem: Subsystem, mass: float) -> Absorber:
    """The exact H-infinity optimum of Nishihara and Asami (J. Vib. Acoust. 124, 576, 2002):
    the least peak of an undamped subsystem's displacement under a harmonic force. With
    ``mu = mass / M1``, ``s = sqrt(4 + 3 mu)``: frequency ratio
    ``f = 2 / (1 + mu) sqrt(2 (16 + 23 mu + 9 mu^2 + 2 (2 + mu) s) / (3 (64 + 80 mu + 27 mu^2)))``,
    damping ratio against the absorber's own frequency
    ``sqrt((8 + 9 mu - 4 s) / (1 + mu)) / 4``."""
    mu = _mass_ratio(subsystem, mass)
    s = math.sqrt(4.0 + 3.0 * mu)
    top = 2.0 * (16.0 + 23.0 * mu + 9.0 * mu**2 + 2.0 * (2.0 + mu) * s)
    ratio = 2.0 / (1.0 + mu) * math.sqrt(top / (3.0 * (64.0 + 80.0 * mu + 27.0 * mu**2)))
    zeta = 0.25 * math.sqrt((8.0 + 9.0 * mu - 4.0 * s) / (1.0 + mu))
    return _absorber(subsystem, mass, ratio, zeta)


def force_response_peak(subsystem: Subsystem, absorber: Absorber) -> float:
    """The peak over frequency of the subsystem's displacement under a harmonic force on it,
    over the static one (``max |K1 X1 / F|``, -), the subsystem damped as it is.

    The local maxima of a dense sampling of ``0.2 .. 2`` times the subsystem's undamped
    frequency are each refined to 1e-12 of the frequency (bounded Brent).
    """
    k1, m1, c1 = subsystem.stiffness, subsystem.mass, subsystem.damping
    ka, ma, ca = absorber.stiffness, absorber.mass, absorber.damping

    def gain(w: NDArray[np.float64]) -> NDArray[np.float64]:
        a = ka + 1j * w * ca  # the absorber's spring and dashpot
        z = k1 - m1 * w**2 + 1j * w * c1 + a - a**2 / (a - ma * w**2)
        return np.asarray(np.abs(k1 / z))

    natural = math.sqrt(k1 / m1)
    w = np.linspace(0.2, 2.0, 4001) * natural
    h = gain(w)
    tops = np.flatnonzero((h[1:-1] >= h[:-2]) & (h[1:-1] >= h[2:])) + 1
    best = float(h.max())
    for i in tops:
        found = minimize_scalar(
            lambda x: -float(gain(np.array([x]))[0]),
            bounds=(w[i - 1], w[i + 1]),
            method="bounded",
            options={"xatol": 1e-12 * natural},
        )
        best = max(best, -float(found.fun))
    return best


def damped_hinf(subsystem: Subsystem, mass: float) -> Absorber:
    """The H-infinity optimum for the subsystem as it is, damped: the frequency ratio and
    damping ratio (against the absorber's own frequency) that minimise
    `force_response_peak`, found by Nelder-Mead from `nishihara_asami_hinf` (which it is when
    the subsystem has no damping). The classical damped-primary tunings (Tsai and Lin 1993)
    are fits of this optimum."""
    start = nishihara_asami_hinf(subsystem, mass)
    natural = math.sqrt(subsystem.stiffness / subsystem.mass)
    ratio0 = math.sqrt(start.stiffness / start.mass) / natural
    zeta0 = start.damping / (2.0 * mass * ratio0 * natural)

    def peak(p: NDArray[np.float64]) -> float:
        if p[0] <= 0.0 or p[1] <= 0.0:
            return math.inf
        return force_response_peak(subsystem, _absorber(subsystem, mass, p[0], p[1]))

    # (the peak is flat to first order along the optimum's ridge of two equal peaks: a
    # relative tolerance of 1e-11 on it, not 1e-13 absolute, ends the search in a few hundred
    # steps instead of crawling along the ridge for thousands, 14 s on a light absorber)
    scale = peak(np.array([ratio0, zeta0]))
    found = minimize(
        peak,
        np.array([ratio0, zeta0]),
        method="Nelder-Mead",
        options={"xatol": 1e-9, "fatol": 1e-11 * scale, "maxiter": MAX_STEPS},
    )
    return _absorber(subsystem, mass, float(found.x[0]), float(found.x[1]))


#: Most Nelder-Mead iterations of `damped_hinf`.
MAX_STEPS = 400
#: Every classical tuning by name: `DesignResult.baselines` evaluates each at the optimum's
#: absorber mass.
TUNINGS = {
    "den_hartog": den_hartog,
    "warburton_h2": warburton_h2,
    "nishihara_asami_hinf": nishihara_asami_hinf,
    "damped_hinf": damped_hinf,
}


def host(scn: Scenario, ref: Tuned) -> Subsystem:
    """What a tuned absorber is tuned against: its subsystem, or the beam mode that moves
    most at a beam absorber (``phi^2 / M`` largest among the first three) as a subsystem."""
    if isinstance(ref, SubsystemAbsorberRef):
        return scn.subsystems[ref.subsystem]
    x = scn.beam_absorbers[ref.beam_absorber].position
    modes = modes_of(scn)
    phi = np.atleast_1d(modes.shapes(x)).ravel()[:3]
    share = phi**2 / modes.mass[:3]
    r = int(np.argmax(share))
    m_eff = float(modes.mass[r] / max(phi[r] ** 2, 1e-300))
    return Subsystem(
        mass=m_eff, stiffness=m_eff * float(modes.omega[r]) ** 2, damping=0.0, position=x
    )


def classical(problem: DesignProblem, design: tuple[float, ...]) -> dict[str, tuple[float, ...]]:
    """Each of `TUNINGS` applied to every tuned absorber of `problem` with the mass it has in
    `design` (against its `host` in the first scenario), as designs by tuning's name."""
    scn = problem.scenarios[0]
    out = {}
    for name, tuning in TUNINGS.items():
        parts: list[float] = []
        for n, ref in enumerate(problem.tuned):
            a = tuning(host(scn, ref), design[3 * n])
            parts += [a.mass, a.stiffness, a.damping]
        out[name] = tuple(parts)
    return out
