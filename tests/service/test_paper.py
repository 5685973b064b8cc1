"""``dvatune paper``: the paper's table and figures, beside its printed values."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import pytest

from service.cli import main
from service.paper import FIGURES
from tests.service.pages import parse


@pytest.mark.slow
def test_paper_reproduces_printed_values(
    tmp_path: Path, references: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "paper"
    assert main(["paper", "--out", str(out)]) == 0
    assert "Fig. 9, max midspan deflection" in capsys.readouterr().out
    with (out / "values.csv").open() as f:
        rows = {r["value"]: r for r in csv.DictReader(f)}

    table2 = references["table2_natural_frequencies"]
    for m, hz in enumerate(table2["hz"]):
        ours = float(rows[f"Table 2, mode {m + 1}, analytical (Dymola)"]["dvatune"])
        assert round(ours, table2["decimals"]) == hz
    fig9 = references["fig9_midspan_peak"]
    row = rows["Fig. 9, max midspan deflection"]
    assert float(row["paper"]) == fig9["value"]
    assert abs(float(row["relative_difference"])) <= fig9["rtol"]

    # beyond the paper: the three load models and both couplings are all there, and differ
    models = [
        float(rows[f"Load model {m}: max midspan deflection (5 modes)"]["dvatune"])
        for m in ("moving_force", "linear_inertia", "moving_mass")
    ]
    assert len(set(models)) == 3 and all(0.011 < v < 0.013 for v in models)
    one = float(
        rows["Coupling one_way, crane cab, 15 m: max subsystem relative displacement"]["dvatune"]
    )
    two = float(
        rows["Coupling two_way, crane cab, 15 m: max subsystem relative displacement"]["dvatune"]
    )
    assert two < 0.5 * one  # the cab is tuned near the girder: two-way coupling matters there

    # the crane cab tuned under each load model: each design is best under its own model,
    # and the design tuned to the approximation is far from it under the full model
    def cross(tuned: str, evaluated: str) -> float:
        return float(rows[f"Crane cab tuned under {tuned}, evaluated under {evaluated}"]["dvatune"])

    models = ("moving_force", "linear_inertia", "moving_mass")
    for m in models:
        assert cross(m, m) == min(cross(t, m) for t in models), m
    assert cross("linear_inertia", "moving_mass") > 1.2 * cross("moving_mass", "moving_mass")
    for beam in ("Table 1 test beam", "parametric beam", "Table 3 crane girder"):
        ratio = float(
            rows[f"{beam}: load mass ratio beyond which linear inertia is off by > 5 %"]["dvatune"]
        )
        assert 1e-3 <= ratio <= 10.0, beam

    # beyond one pinned span: exact frequencies; 20 corrected modes converged
    for what in ("crane runway, two 20 m spans", "clamped 6 m portal"):
        assert abs(float(rows[f"{what}: first natural frequency"]["relative_difference"])) < 1e-9
        rd = f"{what}, no absorber: subsystem relative displacement, 20 modes"
        corrected = abs(float(rows[f"{rd}, static correction"]["relative_difference"]))
        plain = abs(float(rows[rd]["relative_difference"]))
        assert corrected < 1e-6 and corrected < 0.1 * plain  # (8.5e-8 vs 1.7e-3; 7e-12 vs 9e-7)

    for name in FIGURES:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    page = parse((out / "paper.html").read_text())
    assert page.images == FIGURES
    assert "Table 2, mode 3, FEM (Esen 2011)" in " ".join(page.text)
