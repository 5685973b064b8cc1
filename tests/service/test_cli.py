"""The dvatune command line."""

from __future__ import annotations

import json
from importlib.metadata import version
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


def test_simulate_the_beam_alone_with_stations(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """No subsystem: the table shows the midspan and the stations, the plot the midspan."""
    body = json.loads((ROOT / "examples" / "parametric_10m.json").read_text())
    body.update(subsystems=[], stations=[2.5, 5.0])
    body["beam"].update(supports=["clamped", "pinned"])
    path, png = tmp_path / "beam.json", tmp_path / "beam.png"
    path.write_text(json.dumps(body))
    assert main(["simulate", str(path), "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "stations[1] (5 m) acceleration" in out and "relative_displacement" not in out
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_simulate_tables_every_absorber(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    body = json.loads((ROOT / "examples" / "parametric_10m.json").read_text())
    one = body["subsystems"][0].pop("absorber")
    body["subsystems"][0]["absorbers"] = [one, {**one, "stiffness": 2 * one["stiffness"]}]
    path = tmp_path / "two.json"
    path.write_text(json.dumps(body))
    assert main(["simulate", str(path)]) == 0
    out = capsys.readouterr().out
    assert "absorber_stroke" in out and "absorbers[1] stroke" in out


def test_main_job(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "no absorber" in out and "paper absorber" in out
    assert out.count("reduction vs no absorber") == 4  # paper, crane cab, runway, portal
    # the crane cab tuned under each load model, each design under every model
    table = out[out.index("tuned under \\ evaluated under") :].splitlines()
    assert [r.split()[0] for r in table[1:5]] == [
        "moving_force",
        "linear_inertia",
        "moving_mass",
        "no",
    ]
    assert "linear inertia is within 5 % of the full model on this cab only below" in out
    assert "examples/runway_two_spans.json" in out and "examples/clamped_portal.json" in out
    structures = [
        f"{s}{p}"
        for s in ("runway_two_spans", "clamped_portal")
        for p in ("", "_modes", "_envelope")
    ]
    for name in (
        "paper_case",
        "parametric_problem",
        "crane_cab",
        "crane_cab_load_models",
        *structures,
    ):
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


def test_a_robust_design_prints_and_plots_its_worst_case(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from tests.optim.test_robust import SPEEDS, problem

    body = problem(SPEEDS, method="optuna", max_evaluations=64).model_dump(mode="json")
    body["tolerances"] = {"subsystem_stiffness": 0.1}
    path = tmp_path / "robust.json"
    path.write_text(json.dumps(body))
    png = tmp_path / "robust.png"
    assert main(["optimize", str(path), "--quiet", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    worst = next(line for line in out.splitlines() if line.startswith("worst case"))
    assert "loads[0].speed = " in worst and "subsystem_stiffness = " in worst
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


def test_help_and_version_load_no_solver(capsys) -> None:  # type: ignore[no-untyped-def]
    """`dvatune --help` answers without compiling kernels or loading the optimisers."""
    from tests.service.procs import heavy_modules_after

    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out == f"dvatune {version('dvatune')}\n"
    assert heavy_modules_after("from service.cli import build_parser; build_parser()") == []


def test_simulate_reads_stdin(monkeypatch: pytest.MonkeyPatch, capsys) -> None:  # type: ignore[no-untyped-def]
    import io

    text = (ROOT / "examples" / "parametric_5m.json").read_text()
    monkeypatch.setattr("sys.stdin", io.StringIO(text))
    assert main(["simulate", "-", "--json"]) == 0
    assert SimulationResult.model_validate_json(capsys.readouterr().out).subsystems


def test_plot_into_a_new_folder_and_an_unwritable_one(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    png = tmp_path / "a" / "b" / "out.png"
    assert (
        main(["simulate", str(ROOT / "examples" / "parametric_5m.json"), "--plot", str(png)]) == 0
    )
    assert png.read_bytes()[:4] == b"\x89PNG"
    (tmp_path / "file").write_text("")
    bad = tmp_path / "file" / "out.png"  # a folder that is a file
    assert (
        main(["simulate", str(ROOT / "examples" / "parametric_5m.json"), "--plot", str(bad)]) == 2
    )
    assert "--plot" in capsys.readouterr().err


def test_optimize_options_and_progress(capsys) -> None:  # type: ignore[no-untyped-def]
    args = ["optimize", str(ROOT / "examples" / "crane_cab.json"), "--method", "optuna"]
    assert main([*args, "--max-evaluations", "150", "--seed", "4", "--json"]) == 0
    captured = capsys.readouterr()
    res = DesignResult.model_validate_json(captured.out)
    assert res.seed == 4 and res.evaluations <= 150
    assert "evaluations" in captured.err  # progress, on standard error
    assert main([*args, "--time-limit", "0", "--quiet"]) == 2  # validated like the file
    assert "time_limit" in capsys.readouterr().err


def test_no_benefit_is_shown(capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["optimize", str(ROOT / "examples" / "parametric_problem.json"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "no_benefit" in out and "quasi-static" in out
    assert "peak relative displacement" in out and " m\n" in out  # values carry their unit


def test_unreachable_scheduler_is_bad_input(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    from tests.service.servers import free_port

    code = main(
        [
            "batch",
            str(ROOT / "examples"),
            "--out",
            str(tmp_path / "out"),
            "--scheduler",
            f"tcp://127.0.0.1:{free_port()}",
            "--storage",
            f"sqlite:///{tmp_path / 'j.db'}",
        ]
    )
    assert code == 2 and "--scheduler" in capsys.readouterr().err


def test_extreme_bounds_on_the_command_line(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    """The issue's bounds (a 10-20 g absorber, 1e6-1e7 N/m) crashed the command line."""
    body = json.loads((ROOT / "examples" / "crane_cab.json").read_text())
    body["bounds"] = {"mass": [0.01, 0.02], "stiffness": [1e6, 1e7], "damping": [0.0, 2000.0]}
    path = tmp_path / "extreme.json"
    path.write_text(json.dumps(body))
    assert main(["optimize", str(path), "--quiet", "--max-evaluations", "60"]) == 0
    out = " ".join(capsys.readouterr().out.split())  # the message wraps
    assert "Traceback" not in out and "Den Hartog's tuning for" in out


def test_token_makes_a_tenant_line_a_server_accepts(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    from service.api.tenants import digest, read_tokens
    from service.settings import Settings

    assert main(["token", "alice"]) == 0
    out = capsys.readouterr().out.splitlines()
    token = out[0].rsplit(" ", 1)[1]
    (tokens := tmp_path / "tokens").write_text(out[-1] + "\n")
    assert read_tokens(tokens, Settings().open_tenant())[digest(token)].name == "alice"
    assert token not in tokens.read_text()
    assert main(["token", "al ice"]) == 2
    assert "letters, digits" in capsys.readouterr().err


def test_serve_refuses_a_tokens_file_it_cannot_use(monkeypatch: pytest.MonkeyPatch, capsys) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setenv("DVATUNE_API_TOKENS", "/nonexistent/tokens")
    assert main(["serve", "--port", "1"]) == 2
    assert "DVATUNE_API_TOKENS: cannot read /nonexistent/tokens" in capsys.readouterr().err
