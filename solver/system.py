"""Equations shared by the closed-form and time-integration paths."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from solver import dva
from solver.expsum import DefectiveError, Eigen
from solver.models import Absorber, Beam, LoadModel, Scenario, Subsystem
from solver.modes import Modes, beam_modes

Real = NDArray[np.float64]


#: `modes_of`'s last answers by beam object and count, each with its beam (kept alive, so
#: that its id is not reused while it is here): the solver asks several times a segment.
_KNOWN: dict[tuple[int, int], tuple[Beam, Modes]] = {}


def modes_of(scn: Scenario) -> Modes:
    """The beam's first ``scn.mode_count`` modes (`solver.modes`, cached)."""
    b, n = scn.beam, scn.mode_count
    hit = _KNOWN.get((id(b), n))
    if hit is not None and hit[0] is b:
        return hit[1]
    ratio = b.youngs_modulus * b.second_moment_of_area / b.mass_per_length
    modes = beam_modes(n, b.span_lengths, b.supports, ratio)
    if len(_KNOWN) >= 64:
        _KNOWN.clear()
    _KNOWN[(id(b), n)] = (b, modes)
    return modes


def beam_omegas(scn: Scenario) -> Real:
    """Unloaded natural circular frequencies of the beam modes, rad/s, shape (modes,)."""
    return modes_of(scn).omega


def mode_shapes(scn: Scenario, x: float | Real) -> Real:
    """``phi_m(x)`` (`solver.modes`), shape (modes,) or (modes, len(x)); ``sin(m pi x / l)``
    on one pinned-pinned span."""
    return modes_of(scn).shapes(x)


def wavenumbers(scn: Scenario) -> Real:
    """``beta_m`` of the beam modes, 1/m (``m pi / l`` on one pinned-pinned span)."""
    return modes_of(scn).beta


def events(scn: Scenario) -> Real:
    """Sorted times (s) in ``[0, window]`` where a load enters, crosses an intermediate
    support or leaves, with both ends."""
    end = scn.window
    times = [0.0, end]
    marks = [0.0, *modes_of(scn).breaks.tolist(), scn.beam.length]
    for ld in scn.loads:
        times += [ld.entry_time + x / ld.speed for x in marks]
    return np.array(sorted({min(max(t, 0.0), end) for t in times}))  # (a handful: no np.unique)


def on_beam(scn: Scenario, t: float) -> list[int]:
    """Indices of the loads on the beam at time `t` (s)."""
    return [
        i
        for i, ld in enumerate(scn.loads)
        if ld.entry_time <= t <= ld.entry_time + scn.beam.length / ld.speed
    ]


def inertia_ratio(scn: Scenario, active: list[int]) -> float:
    """``R`` of the linear-inertia model: mass of the loads on the beam over the beam's, -."""
    if scn.load_model != LoadModel.linear_inertia:
        return 0.0
    return sum(scn.loads[i].mass for i in active) / scn.beam.total_mass


@dataclass(frozen=True)
class SubsystemMatrices:
    """``x' = A x + b_y Y + b_v Y'`` with ``x = [X, X', (XA, XA')]``.

    The mount force on the beam (N, downward) is ``force_x @ x - K1 Y - C1 Y'`` with
    ``force_x = [K1, C1, 0, 0]`` (`stiffness` K1, `damping` C1).
    """

    A: Real
    b_y: Real
    b_v: Real
    stiffness: float
    damping: float

    @cached_property
    def eigen(self) -> Eigen:
        """Decomposition of `A` (computed once); raises `DefectiveError` when defective."""
        return Eigen.of(self.A)

    @property
    def size(self) -> int:
        """State dimension, 2 or 4."""
        return int(self.A.shape[0])

    @property
    def force_x(self) -> Real:
        """Weights of the state in the mount force, N per state unit."""
        out = np.zeros(self.size)
        out[:2] = self.stiffness, self.damping
        return out

    @property
    def outputs(self) -> Real:
        """Weights of the state for displacement, velocity, absorber_stroke, shape (3, size)."""
        w = np.zeros((3, self.size))
        w[0, 0] = w[1, 1] = 1.0
        if self.size == 4:
            w[2, 2], w[2, 0] = 1.0, -1.0
        return w


def subsystem_matrices(sub: Subsystem, absorber: Absorber | None = None) -> SubsystemMatrices:
    """State matrices of a subsystem with `absorber` (default: its own)."""
    ab = sub.absorber if absorber is None else absorber
    m1, k1, c1 = sub.mass, sub.stiffness, sub.damping
    wy, wv = dva.base_input(m1, k1, c1)
    if ab is None:
        A: Real = np.array(dva.state_rows(m1, k1, c1), float)
        return SubsystemMatrices(A, np.array([0.0, wy]), np.array([0.0, wv]), k1, c1)
    A = np.array(dva.state_rows(m1, k1, c1, (ab.mass, ab.stiffness, ab.damping)), float)
    return SubsystemMatrices(
        A, np.array([0.0, wy, 0.0, 0.0]), np.array([0.0, wv, 0.0, 0.0]), k1, c1
    )


def rigid_base_modes(mats: SubsystemMatrices) -> tuple[list[float], list[float]]:
    """Natural frequencies (Hz) and damping ratios of a subsystem on a rigid base, ascending."""
    try:
        lam = mats.eigen.lam
    except DefectiveError:
        lam = np.linalg.eigvals(mats.A).astype(complex)
    pairs: list[tuple[float, float]] = []
    real = sorted(float(x.real) for x in lam if x.imag == 0)
    for x in lam:
        if x.imag > 0:
            w = abs(x)
            pairs.append((w, -x.real / w))
    for lo, hi in zip(real[::2], real[1::2], strict=True):
        w = float(np.sqrt(lo * hi))
        pairs.append((w, -(lo + hi) / (2 * w)))
    pairs.sort()
    return [w / (2 * np.pi) for w, _ in pairs], [z for _, z in pairs]
