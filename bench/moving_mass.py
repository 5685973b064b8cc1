"""Moving-mass benchmark (issue 17): the collocation against the closed form and solve_ivp,
batched designs, and `auto` under the full model.

Run: ``python bench/moving_mass.py [--quick]``. Two scenarios: the crane cab of
`examples/crane_cab.json` (15 t on the 12.6 t girder) with its linear-inertia optimum, and
the same cab with a lightly damped absorber near resonance. Prints medians measured in this
run and their ratios; only ratios measured side by side mean anything here.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from optim import DesignProblem, optimize
from optim.reference import grid_optimum
from solver import QUANTITIES, Absorber, Scenario, simulate
from solver.batch import batch_peaks
from solver.collocation import forget_beams
from solver.integrate import integrate

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _problem() -> DesignProblem:
    return DesignProblem.model_validate_json((EXAMPLES / "crane_cab.json").read_text())


def scenarios() -> dict[str, Scenario]:
    """The crane cab with its linear-inertia optimum, and with a lightly damped absorber
    tuned near the cab's own 2.15 Hz."""
    scn = _problem().scenarios[0]
    return {
        "crane cab, optimum absorber": scn.with_absorber(
            0, Absorber(mass=30.0, stiffness=4270.86, damping=8.4575)
        ),
        "crane cab, lightly damped absorber near resonance": scn.with_absorber(
            0, Absorber(mass=30.0, stiffness=5300.0, damping=0.5)
        ),
    }


def median(fn, repeat: int) -> float:  # type: ignore[no-untyped-def]
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return statistics.median(out)


def _peaks(res) -> list[float]:  # type: ignore[no-untyped-def]
    vals = [res.beam.midspan_deflection.value]
    for sub in res.subsystems:
        vals += [getattr(sub.peaks, q).value for q in QUANTITIES]
    return vals


def simulate_targets(quick: bool) -> None:
    print("simulate under moving_mass against linear_inertia (closed form) and solve_ivp")
    for label, scn in scenarios().items():
        for coupling in ("one_way", "two_way"):
            s = scn.model_copy(update={"coupling": coupling})
            li = s.model_copy(update={"load_model": "linear_inertia"})
            mm = s.model_copy(update={"load_model": "moving_mass"})
            simulate(li), simulate(mm)

            def first(s: Scenario = mm) -> None:  # a beam no simulation has collocated yet
                forget_beams()
                simulate(s)

            t_li, t_mm = median(lambda: simulate(li), 15), median(first, 7)  # noqa: B023
            target = 20 if coupling == "one_way" else 50
            print(f"  {label}, {coupling}:")
            print(
                f"    linear_inertia {t_li * 1e3:8.2f} ms, moving_mass {t_mm * 1e3:8.2f} ms, "
                f"ratio {t_mm / t_li:6.1f} x (target <= {target} x)"
            )
            if coupling == "one_way":  # another absorber on the beam just collocated
                other = mm.with_absorber(0, Absorber(mass=25.0, stiffness=3900.0, damping=20.0))
                t_kept = median(lambda: simulate(other), 15)  # noqa: B023
                print(
                    f"    another design on the kept beam {t_kept * 1e3:8.2f} ms, "
                    f"ratio {t_kept / t_li:6.1f} x"
                )
            if quick:
                continue
            t = time.perf_counter()
            ref = integrate(mm, method="DOP853", rtol=1e-10)
            t_ref = time.perf_counter() - t
            got = _peaks(simulate(mm, method="collocation"))
            worst = max(abs(a / b - 1) for a, b in zip(got, ref.values, strict=False) if b > 1e-15)
            print(
                f"    solve_ivp DOP853 rtol 1e-10: {t_ref:6.1f} s ({t_ref / t_mm:5.0f} x the "
                f"collocation); worst peak difference {worst:.2e} (target <= 1e-6)"
            )


def batch_targets(quick: bool) -> None:
    print("\nbatch_peaks under moving_mass against linear_inertia, one-way")
    scn = next(iter(scenarios().values()))
    rng = np.random.default_rng(0)
    n = 4000
    lo, hi = np.log([3.0, 100.0, 1.0]), np.log([30.0, 1e5, 2000.0])
    designs = np.exp(rng.uniform(lo, hi, size=(n, 3)))
    rates = {}
    for model in ("linear_inertia", "moving_mass"):
        s = scn.model_copy(update={"load_model": model})
        batch_peaks(s, designs[:2])
        rates[model] = n / median(lambda: batch_peaks(s, designs), 3)  # noqa: B023
        print(f"  {model:15s} {rates[model]:9.0f} designs/s (median of 3)")
    ratio = rates["moving_mass"] / rates["linear_inertia"]
    print(f"  ratio {ratio:.2f} (target >= 0.25)")
    checked = 100 if quick else 2000
    mm = scn.model_copy(update={"load_model": "moving_mass"})
    out = batch_peaks(mm, designs[:checked])
    worst = 0.0
    for i, (m, k, c) in enumerate(designs[:checked]):  # each collocated whole
        design = mm.with_absorber(0, Absorber(mass=m, stiffness=k, damping=c))
        res = simulate(design, method="collocation")
        for q in QUANTITIES:
            want = getattr(res.subsystems[0].peaks, q).value
            worst = max(worst, abs(out[q][i] / want - 1))
    print(f"  worst difference from simulate on {checked} designs: {worst:.2e} (target <= 1e-6)")


def optim_targets(quick: bool) -> None:
    print("\nauto, crane cab, mass fixed at 30 kg (2 free)")
    base = _problem()
    fixed = base.model_copy(
        update={"bounds": base.bounds_of(0).model_copy(update={"mass": (30.0, 30.0)})}
    )
    walls = {}
    for model in ("linear_inertia", "moving_mass"):
        p = fixed.model_copy(
            update={"scenarios": [fixed.scenarios[0].model_copy(update={"load_model": model})]}
        )
        res = optimize(p)
        walls[model] = res.wall_time
        line = f"  {model:15s} {res.objective:.8g} in {res.wall_time:6.2f} s, {res.status.value}"
        if not quick:
            ref = grid_optimum(p, points=60)
            line += f"; dense-grid optimum {ref:.8g}, ratio {res.objective / ref:.6f}"
        print(line + " (target within 0.1 %)")
    ratio = walls["moving_mass"] / walls["linear_inertia"]
    print(f"  time ratio {ratio:.2f} x (target <= 2 x)")


def main() -> None:
    threadpool_limits(1)
    quick = "--quick" in sys.argv
    simulate_targets(quick)
    batch_targets(quick)
    optim_targets(quick)


if __name__ == "__main__":
    main()
