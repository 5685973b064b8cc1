"""Imported by the solver pool's fork server (`service.api.pool.PRELOAD`): one small
simulation down each path, then `settle`, so that every solver process forked from it starts
ready: the solver's compiled kernels loaded, BLAS on one thread, the start-up objects frozen
out of the collector's way.

A process that replaces one killed for an abandoned call is then ready as soon as it is
forked, instead of about 0.3 s later (`settle` alone) while the next client waits.
"""

from __future__ import annotations

from service.jobs.workers import settle
from solver import Scenario, simulate
from solver.collocation import forget_beams
from solver.system import modal_model_of

#: A 10 m steel beam crossed by a trolley at 5 m/s, one subsystem with an absorber.
SCENARIO = {
    "beam": {
        "length": 10.0,
        "youngs_modulus": 2.1e11,
        "second_moment_of_area": 1e-4,
        "cross_section_area": 0.01,
        "density": 7850.0,
        "damping_ratio": 0.01,
    },
    "loads": [{"mass": 1000.0, "speed": 5.0, "entry_time": 0.0}],
    "subsystems": [
        {
            "mass": 10.0,
            "stiffness": 4e4,
            "damping": 5.0,
            "position": 5.0,
            "absorber": {"mass": 1.0, "stiffness": 3.6e3, "damping": 10.0},
        }
    ],
    "modes": 4,
}


def warm() -> None:
    """Simulate `SCENARIO` under each load model, with series, and on its modes imported (the
    closed form's kernels for powers of time)."""
    for model in ("linear_inertia", "moving_mass"):
        scn = Scenario.model_validate({**SCENARIO, "load_model": model})
        simulate(scn, samples=16)
        simulate(scn.with_absorber(0, None))
    simulate(
        scn.model_copy(
            update={"load_model": "linear_inertia", "modal_model": modal_model_of(scn, 5)}
        )
    )
    forget_beams()


warm()
settle()
