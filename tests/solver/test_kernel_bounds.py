"""The compiled kernels index within their arrays: the same cases run with numba's bounds
checks on (a fresh process, its own cache) and give the same peaks as without them.

numba does not check indices: a write past an array's end corrupts memory silently (a local
array shadowing an output buffer did so once, caught only this way)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import ROOT

#: Prints, per case, every number of the result (peaks and their times): the closed form's
#: runs (plain, powered, resonant, with two-way coupling and the static correction), the
#: peak search with rivals, the batch, the collocation of moving masses.
CASES = """
import json
import numpy as np
from bench.scenarios import crane_bench
from solver import simulate
from solver.batch import batch_peaks
from solver.closed_form import segments
from solver.peaks import peaks_and_contenders
from solver.system import modal_model_of
from tests.solver.test_resonance import beam_resonance, subsystem_resonance

scn = crane_bench()
length = scn.beam.length
sub = scn.subsystems[0]
two = scn.model_copy(update={
    "subsystems": [sub, sub.model_copy(update={"position": 0.75 * length})],
    "beam": scn.beam.model_copy(update={"spans": (length / 2, length / 2)}),
    "stations": [5.0, 30.0],
})
cases = {
    "single": scn,
    "two_spans": two,
    "imported": scn.model_copy(update={"modal_model": modal_model_of(scn, 21)}),
    "corrected": scn.model_copy(update={"coupling": "two_way", "static_correction": True}),
    "beam_resonance": beam_resonance("linear_inertia"),
    "subsystem_resonance": subsystem_resonance(),
    "moving_mass": scn.model_copy(update={"load_model": "moving_mass", "duration": 8.0}),
}
def numbers(x):
    if isinstance(x, dict):
        return [v for k, y in x.items() if k != "solver" for v in numbers(y)]
    if isinstance(x, list):
        return [v for y in x for v in numbers(y)]
    return [float(x)] if isinstance(x, (int, float)) and not isinstance(x, bool) else []
out = {}
for name, case in cases.items():
    out[name] = numbers(simulate(case).model_dump(mode="json"))
for name in ("two_spans", "imported"):
    values, _, rivals = peaks_and_contenders(segments(cases[name]))
    out[name + "_rivals"] = values.tolist() + [float(len(r)) for r in rivals]
designs = np.array([[15.0, 3000.0, 40.0], [10.0, 2500.0, 5.0], [30.0, 6000.0, 300.0]])
out["batch"] = np.concatenate(list(batch_peaks(scn, designs).values())).tolist()
print(json.dumps(out))
"""


def _run(env: dict[str, str]) -> dict[str, list[float]]:
    done = subprocess.run(
        [sys.executable, "-c", CASES], cwd=ROOT, env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.splitlines()[-1])  # type: ignore[no-any-return]


@pytest.mark.slow
def test_the_kernels_stay_within_their_arrays(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    plain = _run(env)
    checked = _run({**env, "NUMBA_BOUNDSCHECK": "1", "NUMBA_CACHE_DIR": str(tmp_path)})
    assert checked.keys() == plain.keys()
    for name, values in plain.items():
        np.testing.assert_allclose(checked[name], values, rtol=1e-12, err_msg=name)
