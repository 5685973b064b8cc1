"""Optimiser benchmark on examples/crane_cab.json: each method against the dense-grid optimum.

Run: ``python bench/optim.py``. Cases (issue 3): mass fixed at 30 kg; mass free in [3, 30] kg
with a 0.03 m stroke limit; robust (max) over loads of 10 t and 15 t at 2, 3 and 4 m/s, each
window the transit plus 8 s. Prints objective, ratio to the grid optimum, evaluations, wall time.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from optim import DesignProblem, optimize
from optim.reference import grid_optimum

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
METHODS = ["auto", "ipopt", "optuna", "slp"]


def cases() -> dict[str, tuple[DesignProblem, int]]:
    """Problem and grid points per axis for each case."""
    base = DesignProblem.model_validate_json((EXAMPLES / "crane_cab.json").read_text())
    fixed = base.model_copy(
        update={"bounds": base.bounds_of(0).model_copy(update={"mass": (30.0, 30.0)})}
    )
    stroke = base.model_copy(update={"max_absorber_stroke": 0.03})
    scn = base.scenarios[0]
    length = scn.beam.length
    robust_scns = [
        scn.model_copy(
            update={
                "loads": [scn.loads[0].model_copy(update={"mass": m, "speed": v})],
                "duration": length / v + 8.0,
            }
        )
        for m in (10_000.0, 15_000.0)
        for v in (2.0, 3.0, 4.0)
    ]
    robust = base.model_copy(update={"scenarios": robust_scns})
    return {
        "mass fixed 30 kg (2 free)": (fixed, 100),
        "mass free, stroke <= 0.03 m (3 free)": (stroke, 30),
        "robust, 6 scenarios (3 free)": (robust, 24),
    }


def main() -> None:
    for label, (problem, points) in cases().items():
        t = time.perf_counter()
        ref = grid_optimum(problem, points=points)
        print(
            f"\n{label}: dense-grid optimum {ref:.6g} "
            f"({points}/axis, {time.perf_counter() - t:.0f} s)"
        )
        print(
            f"  {'method':8s} {'objective':>12s} {'ratio':>9s} {'evals':>7s} {'wall s':>8s}  status"
        )
        for m in METHODS:
            res = optimize(problem.model_copy(update={"method": m}))
            print(
                f"  {m:8s} {res.objective:12.6g} {res.objective / ref:9.5f} "
                f"{res.evaluations:7d} {res.wall_time:8.2f}  {res.status.value}"
            )


if __name__ == "__main__":
    main()
