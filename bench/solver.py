"""Solver benchmark: closed form against solve_ivp, and batched absorber designs.

Run: ``python bench/solver.py``. Prints medians measured in this run and their ratios; the
machines are noisy, so only ratios measured side by side mean anything.
"""

from __future__ import annotations

import gc
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.scenarios import crane_bench
from solver import QUANTITIES, Absorber, Scenario, simulate
from solver.batch import batch_peaks
from solver.integrate import integrate
from solver.system import modal_model_of

ROOT = Path(__file__).resolve().parent.parent

#: Designs of the batch checked against `simulate`, all six quantities.
CHECKED = 2000


def times(fn, repeat: int) -> list[float]:  # type: ignore[no-untyped-def]
    """Wall times (s) of `repeat` calls of `fn`, the garbage collector off (as `timeit`)."""
    out = []
    gc.collect()
    gc.disable()
    try:
        for _ in range(repeat):
            t = time.perf_counter()
            fn()
            out.append(time.perf_counter() - t)
    finally:
        gc.enable()
    return out


def median_time(fn, repeat: int) -> float:  # type: ignore[no-untyped-def]
    return statistics.median(times(fn, repeat))


def main() -> None:
    threadpool_limits(1)  # one core, as the targets say (and as the service's solver processes)
    scn = crane_bench()
    print("scenario: paper Table 3 crane, zeta 2 %, 20 modes, 20 s, cab with absorber")
    run(scn)
    print(
        "\nscenario: the same, its absorber lightly damped near resonance "
        "(15 kg, Den Hartog's stiffness, 0.5 N s/m)"
    )
    sub = scn.subsystems[0]
    assert sub.absorber is not None
    light = sub.absorber.model_copy(update={"damping": 0.5})
    run(scn.with_absorber(0, light))
    structures(scn)
    correction(scn)
    two_absorbers()


def structures(scn: Scenario) -> None:
    """Beyond one pinned span: the closed form's time on a continuous beam and a clamped one,
    against the single span measured in the same run (target: two spans with two absorbers
    within 3 x)."""
    length = scn.beam.length
    sub = scn.subsystems[0]
    second = sub.model_copy(update={"position": 0.75 * length})
    cases = {
        "one pinned span, 1 absorber": scn,
        "one pinned span, 2 absorbers": scn.model_copy(update={"subsystems": [sub, second]}),
        "two spans, 1 absorber": _beam(scn, spans=(length / 2, length / 2)),
        "two spans, 2 absorbers": _beam(
            scn.model_copy(update={"subsystems": [sub, second]}), spans=(length / 2, length / 2)
        ),
        "clamped-clamped, 1 absorber": _beam(scn, supports=("clamped", "clamped")),
        "three spans, free ends, 1": _beam(scn, spans=(0.2 * length, 0.6 * length, 0.2 * length),
                                           supports=("free", "free")),
        "imported, 100 elements, 1": scn.model_copy(
            update={"modal_model": modal_model_of(scn, 101)}
        ),
    }  # fmt: skip
    print("\nstructures: simulate (closed form), median of 30, ratio to one pinned span")
    base = None
    for label, case in cases.items():
        simulate(case)  # the modes are computed once per beam (cached)
        t = median_time(lambda case=case: simulate(case), 30)
        base = base or t
        print(f"  {label:30s} {t * 1e3:8.3f} ms  {t / base:6.2f} x")
    print("  (targets: two spans with two absorbers within 3 x one pinned span's time, an")
    print("   imported model of 100 elements within 10 x: the same beam's modes exported)")


def correction(scn: Scenario) -> None:
    """The static correction: 20 corrected modes against 160 uncorrected (converged), and
    its cost against 20 uncorrected modes, both couplings (target: 1e-5 two-way)."""
    print("\nstatic correction: 20 modes corrected vs 160 uncorrected; time vs 20 uncorrected")
    for coupling in ("one_way", "two_way"):
        case = scn.model_copy(update={"coupling": coupling})
        on = case.model_copy(update={"static_correction": True})
        many = simulate(case.model_copy(update={"modes": 160}))
        worst = {}
        for label, c in (("uncorrected", case), ("corrected", on)):
            got = simulate(c)
            pairs = [(got.beam.midspan_deflection, many.beam.midspan_deflection)]
            pairs += [
                (getattr(got.subsystems[0].peaks, q), getattr(many.subsystems[0].peaks, q))
                for q in QUANTITIES
            ]
            worst[label] = max(abs(a.value / b.value - 1.0) for a, b in pairs)
        t_off, t_on = (
            median_time(lambda c=case: simulate(c), 30),
            median_time(lambda c=on: simulate(c), 30),
        )
        print(
            f"  {coupling:8s} worst peak vs 160 modes: {worst['uncorrected']:.2e} uncorrected, "
            f"{worst['corrected']:.2e} corrected; time {t_on / t_off:5.2f} x"
        )


def _beam(scn: Scenario, **update: object) -> Scenario:
    return scn.model_copy(update={"beam": scn.beam.model_copy(update=update)})


def run(scn: Scenario) -> None:
    """The closed form's targets on `scn`: time against solve_ivp, batch throughput."""
    fast = simulate(scn)
    # the reference: rtol 1e-8 and atol 1e-8 of the static midspan deflection
    ref = integrate(scn, method="DOP853", rtol=1e-8, atol_scale=1e-8)
    # the closed form's runs in bursts between the reference's: the VM's speed drifts over
    # seconds, so both medians take their samples over the same stretch of time
    fasts, refs = [], []
    for _ in range(3):
        fasts += times(lambda: simulate(scn), 100)
        refs += times(lambda: integrate(scn, method="DOP853", rtol=1e-8, atol_scale=1e-8), 1)
    fasts += times(lambda: simulate(scn), 100)
    t_fast, t_ref = statistics.median(fasts), statistics.median(refs)
    print(f"simulate (closed form)      median {t_fast * 1e3:9.3f} ms  (of {len(fasts)} runs)")
    print(f"solve_ivp DOP853 rtol 1e-8  median {t_ref * 1e3:9.1f} ms  ({ref.nfev} rhs calls)")
    print("  (atol 1e-8 x static deflection; velocities x omega_1)")
    print(f"ratio                       {t_ref / t_fast:9.0f} x   (target >= 5000 x)")
    worst = 0.0
    vals = [fast.beam.midspan_deflection.value] + [
        getattr(fast.subsystems[0].peaks, q).value for q in QUANTITIES
    ]
    for i, v in enumerate(vals):
        worst = max(worst, abs(v / ref.values[i] - 1))
    print(f"worst peak difference vs solve_ivp rtol 1e-8: {worst:.2e} (target <= 1e-6)")

    rng = np.random.default_rng(0)
    n = 20_000
    lo, hi = np.log([3.0, 100.0, 1.0]), np.log([30.0, 1e5, 2000.0])
    designs = np.exp(rng.uniform(lo, hi, size=(n, 3)))
    out = batch_peaks(scn, designs)  # all six quantities, checked below
    for names, label in [
        (None, "all six quantities"),
        (["relative_displacement", "absorber_stroke"], "objective + stroke"),
    ]:
        el = median_time(lambda: batch_peaks(scn, designs, quantities=names), 3)  # type: ignore[arg-type]  # noqa: B023
        print(f"batch_peaks, {label:20s} {n / el:9.0f} designs/s  (target >= 20000, median of 3)")
    check = rng.choice(n, CHECKED, replace=False)
    err = 0.0
    sub = scn.subsystems[0]
    for i in check:
        m, k, c = designs[i]
        s2 = scn.model_copy(
            update={
                "subsystems": [
                    sub.model_copy(update={"absorber": Absorber(mass=m, stiffness=k, damping=c)})
                ]
            }
        )
        p = simulate(s2).subsystems[0].peaks
        for q in out:
            err = max(err, abs(out[q][i] / getattr(p, q).value - 1))
    print(
        f"batch worst relative difference vs simulate on {CHECKED} designs: {err:.2e}"
        " (target <= 1e-4)"
    )


def two_absorbers(points: int = 100) -> None:
    """`auto` tuning the cab's absorber and a beam absorber at midspan together (their
    stiffnesses free) against a dense grid of the same problem (`points` per variable, its
    five best points polished by Nelder-Mead)."""
    from optim import DesignProblem, optimize, reference

    body = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
    body["scenarios"][0]["beam_absorbers"] = [
        {"position": 20.0, "mass": 300.0, "stiffness": 1e5, "damping": 800.0}
    ]
    body["tune"] = [{"subsystem": 0}, {"beam_absorber": 0}]
    body["bounds"] = [
        {"mass": [10.0, 10.0], "stiffness": [300.0, 10000.0], "damping": [40.0, 40.0]},
        {"mass": [300.0, 300.0], "stiffness": [1e4, 1e6], "damping": [800.0, 800.0]},
    ]
    problem = DesignProblem.model_validate(body)
    t = time.perf_counter()
    res = optimize(problem)
    t_auto = time.perf_counter() - t
    t = time.perf_counter()
    grid = reference.grid_optimum(problem, points=points)
    t_grid = time.perf_counter() - t
    print("\ntwo absorbers tuned at once (the cab's and a beam absorber, stiffnesses free):")
    print(f"  auto        {res.objective:.9g} m  {t_auto:7.1f} s  ({res.evaluations} evaluations)")
    print(f"  dense grid  {grid:.9g} m  {t_grid:7.1f} s  ({points} x {points}, polished)")
    print(f"  auto / grid - 1 = {res.objective / grid - 1:+.2e}  (target <= 1e-3)")


if __name__ == "__main__":
    main()
