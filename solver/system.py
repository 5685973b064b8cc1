"""Equations shared by the closed-form and time-integration paths."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from solver import dva
from solver.errors import SolverError
from solver.expsum import DefectiveError, Eigen
from solver.models import Absorber, BeamAbsorber, LoadModel, ModalModel, Scenario, Subsystem
from solver.modes import Modes, ModeSet, beam_modes, hermite_modes

Real = NDArray[np.float64]


#: `modes_of`'s last answers by beam (or modal model) object and count, each with its object
#: (kept alive, so that its id is not reused while it is here): the solver asks several times a
#: segment.
_KNOWN: dict[tuple[int, int], tuple[object, ModeSet]] = {}


def modes_of(scn: Scenario) -> ModeSet:
    """The first ``scn.mode_count`` modes: the beam's analytic ones, or the imported
    `Scenario.modal_model`'s (`solver.modes`, cached)."""
    owner: object = scn.beam if scn.modal_model is None else scn.modal_model
    n = scn.mode_count
    hit = _KNOWN.get((id(owner), n))
    if hit is not None and hit[0] is owner:
        return hit[1]
    modes: ModeSet
    if scn.modal_model is None:
        b = scn.beam
        ratio = b.youngs_modulus * b.second_moment_of_area / b.mass_per_length
        modes = beam_modes(n, b.span_lengths, b.supports, ratio, b.mass_per_length, b.damping_ratio)
    else:
        mm = scn.modal_model
        modes = hermite_modes(
            np.array(mm.stations), np.array(mm.frequencies[:n]), np.array(mm.modal_masses[:n]),
            np.array(mm.damping_ratios[:n]), np.array(mm.shapes[:n]),
            None if mm.slopes is None else np.array(mm.slopes[:n]),
        )  # fmt: skip
    if len(_KNOWN) >= 64:
        _KNOWN.clear()
    _KNOWN[(id(owner), n)] = (owner, modes)
    return modes


def modal_model_of(scn: Scenario, stations: int) -> ModalModel:
    """The scenario's analytic beam modes as an imported `ModalModel` at `stations` evenly
    spaced points, with their slopes (what a finite-element program would export)."""
    m = modes_of(scn)
    x = np.linspace(0.0, scn.beam.length, stations)
    return ModalModel(
        stations=x.tolist(),
        frequencies=(m.omega / (2.0 * np.pi)).tolist(),
        modal_masses=m.mass.tolist(),
        damping_ratios=m.zeta.tolist(),
        shapes=m.shapes(x).tolist(),
        slopes=m.slopes(x).tolist(),
    )


def beam_omegas(scn: Scenario) -> Real:
    """Unloaded natural circular frequencies of the beam modes, rad/s, shape (modes,)."""
    return modes_of(scn).omega


def mode_shapes(scn: Scenario, x: float | Real) -> Real:
    """``phi_m(x)`` (`solver.modes`), shape (modes,) or (modes, len(x)); ``sin(m pi x / l)``
    on one pinned-pinned span."""
    if isinstance(x, float):
        return modes_of(scn).at(x)
    return modes_of(scn).shapes(x)


def wavenumbers(scn: Scenario) -> Real:
    """``beta_m`` of the analytic beam modes, 1/m (``m pi / l`` on one pinned-pinned span)."""
    modes = modes_of(scn)
    if not isinstance(modes, Modes):
        raise SolverError("`modal_model`: imported modes have no wavenumbers")
    return modes.beta


def events(scn: Scenario) -> Real:
    """Sorted times (s) in ``[0, window]`` where a load enters, crosses an intermediate
    support or leaves, with both ends."""
    end = scn.window
    times = [0.0, end]
    marks = [0.0, *modes_of(scn).breaks.tolist(), scn.beam.length]
    for ld in scn.axles:
        times += [ld.entry_time + x / ld.speed for x in marks]
    return np.array(sorted({min(max(t, 0.0), end) for t in times}))  # (a handful: no np.unique)


def on_beam(scn: Scenario, t: float) -> list[int]:
    """Indices of the loads on the beam at time `t` (s)."""
    return [
        i
        for i, ld in enumerate(scn.axles)
        if ld.entry_time <= t <= ld.entry_time + scn.beam.length / ld.speed
    ]


def inertia_ratio(scn: Scenario, active: list[int]) -> Real:
    """``R_m`` of the linear-inertia model per mode, -: the mass of the loads on the beam
    smeared over it, ``sum M_i integral phi_m^2 dx / (L M_m)`` (the loads' mass over the
    beam's for the analytic modes); zeros for the other load models."""
    modes = modes_of(scn)
    if scn.load_model != LoadModel.linear_inertia or not active:
        return np.zeros(modes.count)
    axles = scn.axles
    return sum(axles[i].mass for i in active) * modes.mean_square / modes.mass


@dataclass(frozen=True)
class SubsystemMatrices:
    """``x' = A x + b_y Y + b_v Y'`` with ``x = [X, X', XA_1, XA_1', ...]``.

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
        """State dimension, 2 + 2 per absorber."""
        return int(self.A.shape[0])

    @property
    def force_x(self) -> Real:
        """Weights of the state in the mount force, N per state unit."""
        out = np.zeros(self.size)
        out[:2] = self.stiffness, self.damping
        return out

    @property
    def absorbers(self) -> int:
        """Number of absorbers on the subsystem."""
        return (self.size - 2) // 2

    @property
    def outputs(self) -> Real:
        """Weights of the state for displacement, velocity and each absorber's stroke
        ``XA_i - X`` (a zero row without absorber), shape (2 + max(1, absorbers), size)."""
        w = np.zeros((2 + max(1, self.absorbers), self.size))
        w[0, 0] = w[1, 1] = 1.0
        for i in range(self.absorbers):
            w[2 + i, 2 + 2 * i], w[2 + i, 0] = 1.0, -1.0
        return w


def subsystem_matrices(sub: Subsystem, absorber: Absorber | None = None) -> SubsystemMatrices:
    """State matrices of a subsystem with its absorbers, or with `absorber` alone."""
    return _matrices(
        sub.mass, sub.stiffness, sub.damping, sub.fitted if absorber is None else [absorber]
    )


def beam_absorber_matrices(tmd: BeamAbsorber) -> SubsystemMatrices:
    """State matrices of a beam absorber: its mass ``[Z, Z']`` on its spring and damper,
    as a subsystem without absorber (its stroke is ``Z - Y``)."""
    return _matrices(tmd.mass, tmd.stiffness, tmd.damping, [])


def _matrices(m1: float, k1: float, c1: float, fitted: list[Absorber]) -> SubsystemMatrices:
    wy, wv = dva.base_input(m1, k1, c1)
    A: Real = np.array(
        dva.state_rows(m1, k1, c1, *((a.mass, a.stiffness, a.damping) for a in fitted)), float
    )
    b_y, b_v = np.zeros(A.shape[0]), np.zeros(A.shape[0])
    b_y[1], b_v[1] = wy, wv
    return SubsystemMatrices(A, b_y, b_v, k1, c1)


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
