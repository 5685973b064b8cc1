"""Why an absorber cannot help: the physical reading behind the ``no_benefit`` status.

An absorber acts near its own frequency, which Den Hartog's tuning places just below the
subsystem's natural frequency. It can only lower a peak that the subsystem's resonance
makes: when the base motion at the mount carries its amplitude far from that frequency, the
subsystem either follows its base quasi-statically (a stiff mount under a slow load) or
stays nearly still above resonance (a soft mount), and no tuning within reach changes the
peak. The message names the frequencies that decide it and where Den Hartog's tuning lies
against the bounds.
"""

from __future__ import annotations

import math

import numpy as np

from optim.baselines import den_hartog
from optim.problem import DesignProblem
from solver.front import base_motions
from solver.system import modes_of

#: A design must lower the bare subsystem's objective by at least this fraction to count as
#: a benefit (a tenth of a percent: less than a built absorber's tolerances change).
MIN_BENEFIT = 1e-3
#: A frequency ratio beyond this factor (either way) puts the subsystem off resonance.
OFF_RESONANCE = 2.0


def benefits(objective: float, bare: float) -> bool:
    """Whether `objective` beats the bare subsystem's `bare` by at least `MIN_BENEFIT`."""
    return objective < bare * (1.0 - MIN_BENEFIT)


def dominant_frequency(problem: DesignProblem) -> tuple[float, str]:
    """Frequency (Hz) of the base-motion term that drives the largest part of the bare
    subsystem's objective quantity in `problem`'s first scenario (each term of the base motion
    at its mount weighted by the subsystem's transfer function to that quantity), and what it
    is: a beam mode or the load's passage. Coupled both ways: the slowest load's passage.
    """
    scn = problem.scenarios[0]
    sub = scn.subsystems[problem.subsystem]
    passage = min(ld.speed for ld in scn.axles) / (2.0 * scn.beam.length)  # sin(pi v t / l)
    if scn.coupling.value != "one_way":
        return passage, "the load's passage"
    m1, k1, c1 = sub.mass, sub.stiffness, sub.damping
    best, w_best = -1.0, 2.0 * math.pi * passage
    for _, _, y in base_motions(scn, problem.subsystem):
        if y.s.size == 0:
            continue
        s = y.s
        follow = (c1 * s + k1) / (m1 * s**2 + c1 * s + k1)  # X / Y on a moving base
        gain = {
            "displacement": follow,
            "velocity": s * follow,
            "acceleration": s**2 * follow,
            "relative_displacement": follow - 1.0,
        }[problem.quantity]
        weight = np.abs(y.a[0] * gain)
        k = int(np.argmax(weight))
        if weight[k] > best:
            best, w_best = float(weight[k]), float(abs(s[k].imag))
    return w_best / (2.0 * math.pi), _name(problem, w_best / (2.0 * math.pi))


def _name(problem: DesignProblem, f: float) -> str:
    """What the frequency `f` (Hz) of the base motion is: the nearest of the beam's modes,
    unloaded or under the loads' smeared inertia, and the loads' forcing ``m v / (2 l)``."""
    scn = problem.scenarios[0]
    beam = modes_of(scn)
    modes = beam.omega / (2.0 * math.pi)
    smeared = sum(ld.mass for ld in scn.axles) * beam.mean_square / beam.mass
    loaded = modes / np.sqrt(1.0 + smeared)
    named = [(fm, f"the beam's mode {m + 1}, unloaded") for m, fm in enumerate(modes)]
    named += [(fm, f"the beam's mode {m + 1}, loaded") for m, fm in enumerate(loaded)]
    for ld in scn.axles:
        for m in range(1, min(scn.mode_count, 3) + 1):
            named.append((m * ld.speed / (2.0 * scn.beam.length), f"the load's passage, order {m}"))
    fm, name = min(named, key=lambda c: abs(math.log(max(f, 1e-300) / c[0])))
    return name if abs(fm / max(f, 1e-300) - 1.0) <= 0.05 else f"nearest: {name}, {fm:.3g} Hz"


def explain(problem: DesignProblem, objective: float, bare: float, mass: float) -> str:
    """Why no design within the bounds of `problem` beats the bare subsystem: `objective` is
    the best design's, `bare` the bare subsystem's, `mass` (kg) the best design's mass."""
    scn = problem.scenarios[0]
    sub = scn.subsystems[problem.subsystem]
    f_s = math.sqrt(sub.stiffness / sub.mass) / (2.0 * math.pi)
    f_d, what = dominant_frequency(problem)
    ratio = f_s / f_d if f_d > 0 else math.inf
    parts = [
        f"no absorber within the bounds lowers the peak {problem.quantity.replace('_', ' ')} "
        f"by {100 * MIN_BENEFIT:g} % or more (best {objective:.6g}, bare subsystem "
        f"{bare:.6g})."
    ]
    base = (
        f"The subsystem's natural frequency is {f_s:.3g} Hz; its response is driven by the "
        f"base motion at {f_d:.3g} Hz ({what})"
    )
    source = "load" if what.startswith("the load's") else "base motion"
    if ratio >= OFF_RESONANCE:
        parts.append(
            f"{base}, {ratio:.3g} times lower: the {source} is quasi-static for this subsystem, "
            "which follows its base without resonating, so an absorber, which acts near the "
            "subsystem's frequency, has nothing to cancel."
        )
    elif ratio <= 1.0 / OFF_RESONANCE:
        parts.append(
            f"{base}, {1 / ratio:.3g} times higher: the subsystem is isolated above its "
            "resonance, so an absorber, which acts near the subsystem's frequency, has "
            "nothing to cancel."
        )
    else:
        parts.append(f"{base}, near it, yet no tuning within the bounds lowers the peak.")
    dh = den_hartog(sub, mass)
    (k_lo, k_hi), (c_lo, c_hi) = problem.bounds_of(0).stiffness, problem.bounds_of(0).damping
    where = []
    if not k_lo <= dh.stiffness <= k_hi:
        side = "below" if dh.stiffness < k_lo else "above"
        where.append(f"its stiffness {side} the bounds [{k_lo:.4g}, {k_hi:.4g}] N/m")
    if not c_lo <= dh.damping <= c_hi:
        side = "below" if dh.damping < c_lo else "above"
        where.append(f"its damping {side} the bounds [{c_lo:.4g}, {c_hi:.4g}] N s/m")
    parts.append(
        f"Den Hartog's tuning for {mass:.4g} kg (mass ratio {mass / sub.mass:.3g}) has "
        f"{dh.stiffness:.4g} N/m and {dh.damping:.4g} N s/m: "
        + ("; ".join(where) if where else "within the bounds")
        + "."
    )
    return " ".join(parts)
