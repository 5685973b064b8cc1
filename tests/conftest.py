"""Shared fixtures and scenario builders.

The tests run on two processes (pytest-xdist) on a machine of two cores: each process, and
every server it starts, keeps BLAS and OpenMP to one thread, as the service's solver
processes do (two processes each spinning two BLAS threads on two cores ran the suite four
times slower).
"""

from __future__ import annotations

import json
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # (before numpy starts its pools, and for subprocesses)

from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import pytest  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from solver import Scenario  # noqa: E402

threadpool_limits(1)  # (numpy may be loaded already by a plugin)

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data"


def pytest_configure(config: pytest.Config) -> None:
    """Compile the solver's kernels into numba's cache once, before the workers start.

    On a fresh clone the cache is empty: without this, each test process, and every server
    and job worker a test starts, compiled the same kernels at once (about 80 s each on one
    core; a test of 1 s took 90 s as its process's first user of the collocation). An xdist
    worker finds the cache filled by the controller."""
    if hasattr(config, "workerinput"):
        return
    import numpy as np

    from solver import simulate
    from solver.batch import batch_peaks

    crane = example("table3_crane")
    for model in ("linear_inertia", "moving_mass"):
        scn = crane.model_copy(update={"load_model": model, "duration": 2.0})
        simulate(scn, samples=11)
        batch_peaks(scn, np.array([[15.0, 3000.0, 40.0]]))


@pytest.fixture(scope="session")
def references() -> dict[str, Any]:
    """Reference values with their sources (tests/data/references.json)."""
    return json.loads((DATA / "references.json").read_text())


@pytest.fixture(autouse=True)
def _job_store_in_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Services built by tests keep their job store in a temporary folder, never in the tree."""
    monkeypatch.setenv("DVATUNE_DATABASE_URL", f"sqlite:///{tmp_path / 'jobs.db'}")
    monkeypatch.delenv("DVATUNE_API_TOKEN", raising=False)


def example(name: str) -> Scenario:
    """A scenario from examples/."""
    return Scenario.model_validate_json((ROOT / "examples" / f"{name}.json").read_text())
