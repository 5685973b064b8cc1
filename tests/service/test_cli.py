"""The dvatune command line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from optim import DesignResult
from service.cli import main
from solver import SimulationResult
from tests.conftest import ROOT


def test_simulate_prints_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", str(ROOT / "examples" / "parametric_5m.json")]) == 0
    out = capsys.readouterr().out
    assert "relative_displacement" in out and "closed_form" in out


def test_simulate_json_is_a_result(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", str(ROOT / "examples" / "parametric_10m.json"), "--json"]) == 0
    res = SimulationResult.model_validate_json(capsys.readouterr().out)
    assert res.beam.midspan_deflection.value > 0


def test_simulate_plot(tmp_path: Path) -> None:
    png = tmp_path / "out.png"
    assert main(["simulate", str(ROOT / "examples" / "table3_crane.json"), "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_main_job(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "no absorber" in out and "paper absorber" in out
    assert out.count("reduction vs no absorber") == 2
    for name in ("paper_case", "parametric_problem", "crane_cab"):
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000


def test_optimize_json_and_plot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    body = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
    body["max_evaluations"] = 128
    path = tmp_path / "p.json"
    path.write_text(json.dumps(body))
    png = tmp_path / "p.png"
    assert main(["optimize", str(path), "--method", "optuna", "--json", "--plot", str(png)]) == 0
    res = DesignResult.model_validate_json(capsys.readouterr().out)
    assert res.method == "optuna" and res.objective < res.baselines.no_absorber
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_optimize_bad_problem_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    body = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
    body["bounds"]["mass"] = [30.0, 3.0]
    path = tmp_path / "p.json"
    path.write_text(json.dumps(body))
    assert main(["optimize", str(path)]) == 2
    assert "bounds.mass" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("{not json", "Invalid JSON"),
        (json.dumps({"beam": {}}), "beam.length"),
        (None, "No such file"),
    ],
)
def test_bad_input_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str | None, match: str
) -> None:
    path = tmp_path / "scn.json"
    if content is not None:
        path.write_text(content)
    assert main(["simulate", str(path)]) == 2
    err = capsys.readouterr().err
    assert match in err
    assert "Traceback" not in err


def test_invalid_field_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    body = json.loads((ROOT / "examples" / "parametric_5m.json").read_text())
    body["loads"][0]["speed"] = -4.0
    path = tmp_path / "scn.json"
    path.write_text(json.dumps(body))
    assert main(["simulate", str(path)]) == 2
    assert "loads.0.speed: Input should be greater than 0" in capsys.readouterr().err
