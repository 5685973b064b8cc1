"""Batch benchmark: one catalogue re-tuned with 1 and then 2 local worker processes.

Run: ``python bench/batch.py [--problems N]``. The catalogue is the crane cab of
``examples/crane_cab.json`` over payloads, speeds and cab positions (method ``auto``, 400
evaluations each). Each run starts from an empty job store and counts from the executor's
start (worker processes spawned and warmed inside the timing) to the last result stored.
Prints wall time, problems per minute and the speed-up of 2 workers over 1 (target >= 1.7x
on 2 cores).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from service import catalogue
from service.jobs.store import JobStore

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def cabs(n: int) -> list[catalogue.Entry]:
    """`n` named crane-cab problems (payload x speed x cab position)."""
    base = json.loads((EXAMPLES / "crane_cab.json").read_text())
    grid = itertools.product((10_000.0, 15_000.0), (2.0, 3.0, 4.0), (10.0, 15.0, 20.0))
    out = []
    for payload, speed, position in itertools.islice(grid, n):
        body = json.loads(json.dumps(base))
        scn = body["scenarios"][0]
        scn["loads"][0].update(mass=payload, speed=speed)
        scn["subsystems"][0]["position"] = position
        scn["duration"] = scn["beam"]["length"] / speed + 8.0
        body.update(method="auto", max_evaluations=400)
        out.append(catalogue._entry(f"cab_{payload / 1e3:g}t_{speed:g}mps_{position:g}m", body))
    return out


def timed(entries: list[catalogue.Entry], workers: int) -> tuple[float, list[catalogue.Record]]:
    """Wall time (s) and records of one batch run on `workers` fresh processes."""
    with tempfile.TemporaryDirectory() as tmp:
        store = JobStore(f"sqlite:///{tmp}/jobs.db")
        t0 = time.perf_counter()
        with catalogue.local_executor(workers) as ex:
            records = catalogue.run(entries, ex, store)
        wall = time.perf_counter() - t0
        store.close()
    return wall, records


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--problems", type=int, default=12)
    args = ap.parse_args()
    entries = cabs(args.problems)
    print(f"catalogue: {len(entries)} crane-cab problems (auto, 400 evaluations each)")
    walls = {}
    results = {}
    for workers in (1, 2):
        wall, records = timed(entries, workers)
        failed = [r.name for r in records if r.state != "succeeded"]
        assert not failed, f"failed: {failed}"
        walls[workers] = wall
        results[workers] = {r.name: r.result.objective for r in records if r.result}
        print(
            f"  {workers} worker(s): {wall:7.2f} s   {60 * len(entries) / wall:6.1f} problems/min"
        )
    assert results[1] == results[2], "the same catalogue gave other results"
    speedup = walls[1] / walls[2]
    verdict = "met" if speedup >= 1.7 else "MISSED"
    print(f"  speed-up 2 vs 1 workers: {speedup:.2f}x (target >= 1.7x) {verdict}")
    print("  results identical with 1 and 2 workers: yes")


if __name__ == "__main__":
    main()
