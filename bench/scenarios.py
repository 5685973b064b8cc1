"""Scenarios shared by the benchmarks."""

from __future__ import annotations

from pathlib import Path

from optim.baselines import den_hartog
from solver import Scenario

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def crane_bench() -> Scenario:
    """Paper Table 3 crane girder with 2 % modal damping, 20 modes, a 20 s window and the crane
    cab of `examples/table3_crane.json` carrying a 15 kg Den Hartog absorber."""
    base = Scenario.model_validate_json((EXAMPLES / "table3_crane.json").read_text())
    sub = base.subsystems[0]
    return base.model_copy(
        update={
            "beam": base.beam.model_copy(update={"damping_ratio": 0.02}),
            "duration": 20.0,
            "modes": 20,
            "subsystems": [sub.model_copy(update={"absorber": den_hartog(sub, 15.0)})],
        }
    )
