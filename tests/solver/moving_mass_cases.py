"""Seeded random moving-mass scenarios, small enough for the time-integration reference."""

from __future__ import annotations

import numpy as np

from solver import Scenario
from tests.solver.test_random_scenarios import random_subsystems


def moving_mass_scenario(seed: int) -> Scenario:
    """A random scenario under ``moving_mass``: mass ratio (loads over beam) 0.01 to 10,
    fixed and riding subsystems, one- and two-way coupling, 1-3 loads with entry times, zero
    and non-zero damping of beam, subsystem and absorber."""
    rng = np.random.default_rng(1000 + seed)
    length = rng.uniform(5, 30)
    area, density = 2e-3, 7850.0
    beam_mass = area * density * length
    n_loads = int(rng.integers(1, 4))
    ratio = 10 ** rng.uniform(-2, 1)
    shares = rng.dirichlet(np.ones(n_loads))
    loads = [
        {
            "mass": float(ratio * beam_mass * share),
            "speed": rng.uniform(1, 15),
            "entry_time": float(rng.choice([0.0, rng.uniform(0, 1.5)])),
        }
        for share in shares
    ]
    subs = random_subsystems(rng, length, n_loads)
    last = max(ld["entry_time"] + length / ld["speed"] for ld in loads)
    return Scenario.model_validate(
        {
            "beam": {
                "length": length,
                "youngs_modulus": 2.1e11,
                "second_moment_of_area": 10 ** rng.uniform(-7, -5),
                "cross_section_area": area,
                "density": density,
                "damping_ratio": float(rng.choice([0.0, 0.02])),
            },
            "loads": loads,
            "subsystems": subs,
            "load_model": "moving_mass",
            "coupling": str(rng.choice(["one_way", "two_way"])),
            "modes": int(rng.integers(3, 6)),
            "duration": float(last + rng.choice([0.0, rng.uniform(0.5, 2)])),
        }
    )
