"""The HTTP API in process: contract, problem+json errors, limits, auth, OpenAPI document."""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from optim import DesignResult
from service.api.factory import create_app
from service.api.tenants import TokensFileError, digest
from service.openapi import PATH, document
from service.settings import Settings
from solver import Scenario, SimulationResult, simulate
from solver.system import modal_model_of
from tests.conftest import ROOT

SCENARIO = json.loads((ROOT / "examples" / "parametric_10m.json").read_text())
PROBLEM_BODY = json.loads((ROOT / "examples" / "crane_cab.json").read_text())


@pytest.fixture
def client() -> Iterator[TestClient]:
    with TestClient(create_app(Settings(workers=1, job_workers=0, max_body_bytes=200_000))) as c:
        yield c


def _problem(r: Any, status: int) -> dict[str, Any]:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith("application/problem+json")
    body = r.json()
    assert {"type", "title", "status", "detail", "instance"} <= set(body)
    assert body["status"] == status
    return body


def test_health(client: TestClient) -> None:
    assert client.get("/health").json() == {
        "status": "ok",
        "checks": {"store": "ok", "solver_pool": "ok", "job_workers": "ok"},
    }


def test_simulate_matches_the_library(client: TestClient) -> None:
    r = client.post("/v1/simulate", json=SCENARIO, params={"samples": 11})
    assert r.status_code == 200, r.text
    got = SimulationResult.model_validate(r.json())
    want = simulate(Scenario.model_validate(SCENARIO), samples=11)
    assert got.subsystems == want.subsystems and got.beam == want.beam
    assert got.series is not None and len(got.series.time) == 11


def test_simulate_reports_each_absorber(client: TestClient) -> None:
    body = json.loads(json.dumps(SCENARIO))
    sub = body["subsystems"][0]
    one = sub.pop("absorber")
    sub["absorbers"] = [one, {**one, "mass": one["mass"] / 2}]
    r = client.post("/v1/simulate", json=body)
    assert r.status_code == 200, r.text
    got = r.json()["subsystems"][0]
    assert len(got["absorbers"]) == 2
    assert got["absorbers"][0]["stroke"] == got["peaks"]["absorber_stroke"]
    assert got["absorbers"][1]["stroke"]["value"] > 0.0
    csv = client.post("/v1/simulate/series", json=body, params={"samples": 5})
    assert csv.status_code == 200, csv.text
    header, *rows = csv.text.splitlines()
    names = header.split(",")
    col = names.index("subsystems[0].absorbers[1].stroke")
    assert names[col - 1] == "subsystems[0].beam_deflection"  # after the subsystem's own
    want = simulate(Scenario.model_validate(body), samples=5).series
    assert want is not None
    assert [float(row.split(",")[col]) for row in rows] == want.subsystems[0].absorbers[1].stroke


@pytest.mark.parametrize(
    ("mutate", "loc"),
    [
        (lambda b: b["loads"][0].update(speed=-1), ["body", "loads", 0, "speed"]),
        (lambda b: b["beam"].pop("length"), ["body", "beam", "length"]),
        (lambda b: b.update(colour="red"), ["body", "colour"]),
        (lambda b: b["subsystems"][0].update(position=99.0), ["body", "subsystems"]),
        (lambda b: b["beam"].update(supports=["free", "free"]), ["body", "beam", "supports"]),
        (lambda b: b["beam"].update(spans=[1.0, 2.0]), ["body", "beam", "spans"]),
        (lambda b: b.update(stations=[-1.0]), ["body", "stations"]),
        (lambda b: b["loads"][0].update(preset="ICE"), ["body", "loads", 0, "preset"]),
        (
            lambda b: b["loads"][0].update(speed={"min": 5.0, "max": 1.0}),
            ["body", "loads", 0, "speed"],
        ),
        (lambda b: b["loads"][0].update(speed={"min": 1.0}), ["body", "loads", 0, "speed", "max"]),
        (
            lambda b: b.update(static_correction=True, load_model="moving_mass"),
            ["body", "static_correction"],
        ),
    ],
)
def test_invalid_scenario_is_a_422_naming_the_field(
    client: TestClient, mutate: Any, loc: list[Any]
) -> None:
    body = json.loads(json.dumps(SCENARIO))
    mutate(body)
    problem = _problem(client.post("/v1/simulate", json=body), 422)
    assert loc in [e["loc"] for e in problem["errors"]]
    assert problem["instance"] == "/v1/simulate"


def test_a_continuous_beam_with_stations_over_http(client: TestClient) -> None:
    """v1.1: spans, supports and stations through the service, as the library computes them."""
    body = json.loads(json.dumps(SCENARIO))
    length = body["beam"]["length"]
    body["beam"].update(spans=[0.4 * length, 0.6 * length], supports=["clamped", "pinned"])
    body.update(stations=[0.2 * length, 0.7 * length], load_model="moving_force")
    r = client.post("/v1/simulate", json=body, params={"samples": 5})
    assert r.status_code == 200, r.text
    got = SimulationResult.model_validate(r.json())
    want = simulate(Scenario.model_validate(body), samples=5)
    assert got.beam == want.beam and [s.position for s in got.beam.stations] == body["stations"]
    assert got.series is not None and got.series.stations == want.series.stations  # type: ignore[union-attr]


def _modal_body(stations: int) -> dict[str, Any]:
    """The example scenario with its beam's first 4 modes given as an imported modal model
    (values only: the slopes left to the spline)."""
    body = json.loads(json.dumps(SCENARIO))
    body.update(modes=4, load_model="linear_inertia")
    model = modal_model_of(Scenario.model_validate(body), stations)
    body["modal_model"] = model.model_copy(update={"slopes": None}).model_dump()
    return body


def test_an_imported_modal_model_over_http() -> None:
    """v1.1: a modal model through the service, as the library computes it; a table of the
    wrong size is a 422 naming the field and the mode. (The time limit leaves room for the
    solver process to compile its kernels for powers of time, on a fresh install and a busy
    machine.)"""
    body = _modal_body(41)
    bad = json.loads(json.dumps(body))
    bad["modal_model"]["shapes"][3].pop()
    cfg = Settings(workers=1, job_workers=0, max_body_bytes=200_000, max_simulate_time=300.0)
    with TestClient(create_app(cfg)) as client:
        r = client.post("/v1/simulate", json=body)
        assert r.status_code == 200, r.text
        problem = _problem(client.post("/v1/simulate", json=bad), 422)
    got = SimulationResult.model_validate(r.json())
    want = simulate(Scenario.model_validate(body))
    assert got.beam == want.beam and got.subsystems == want.subsystems
    err = problem["errors"][0]
    assert err["loc"] == ["body", "modal_model", "shapes"]
    assert "shapes[3] has 40 values; give one per station (41)" in err["msg"]


def test_beam_absorbers_over_http_and_in_the_csv(client: TestClient) -> None:
    """v1.1: tuned mass dampers on the beam: their strokes in the body, as the library
    computes them, and a CSV column each; one off the beam is a 422 naming the field."""
    body = json.loads(json.dumps(SCENARIO))
    length = body["beam"]["length"]
    tmd = {"position": 0.5 * length, "mass": 20.0, "stiffness": 4e4, "damping": 80.0}
    body.update(beam_absorbers=[tmd], load_model="linear_inertia")
    r = client.post("/v1/simulate", json=body)
    assert r.status_code == 200, r.text
    got = SimulationResult.model_validate(r.json())
    want = simulate(Scenario.model_validate(body), samples=5)
    assert got.beam_absorbers == want.beam_absorbers and got.subsystems == want.subsystems
    csv = client.post("/v1/simulate/series", json=body, params={"samples": 5})
    assert csv.status_code == 200, csv.text
    header, *rows = csv.text.splitlines()
    assert header.split(",")[-1] == "beam_absorbers[0].stroke"
    assert want.series is not None
    column = [float(row.split(",")[-1]) for row in rows]
    assert column == want.series.beam_absorbers[0].stroke
    body["beam_absorbers"][0]["position"] = 2 * length
    problem = _problem(client.post("/v1/simulate", json=body), 422)
    assert ["body", "beam_absorbers"] in [e["loc"] for e in problem["errors"]]


def test_an_envelope_over_http(client: TestClient) -> None:
    """A trolley over a speed range: every peak the worst over it, with where, and the
    curves; series cannot be asked with a range."""
    body = json.loads(json.dumps(SCENARIO))
    body["loads"] = [{"wheelbase": 2.0, "mass": 20000.0, "speed": {"min": 2.0, "max": 8.0}}]
    got = SimulationResult.model_validate(client.post("/v1/simulate", json=body).json())
    env = got.envelope
    assert env is not None and env.variable == "loads[0].speed" and env.unit == "m/s"
    acc = got.subsystems[0].peaks.acceleration
    assert acc.at is not None and 2.0 <= acc.at <= 8.0
    assert acc.value == max(env.peaks["subsystems[0].acceleration"])
    p = _problem(client.post("/v1/simulate", json=body, params={"samples": 5}), 422)
    assert ["query", "samples"] in [e["loc"] for e in p["errors"]]


def test_bad_query_and_malformed_json(client: TestClient) -> None:
    p = _problem(client.post("/v1/simulate", json=SCENARIO, params={"samples": 10**9}), 422)
    assert ["query", "samples"] in [e["loc"] for e in p["errors"]]
    bad = client.post(
        "/v1/simulate", content=b"{nope", headers={"content-type": "application/json"}
    )
    _problem(bad, 422)


def test_solver_refusal_is_a_422(client: TestClient) -> None:
    """A subsystem of 16 kHz under moving_mass would need a million collocation steps."""
    body = json.loads(json.dumps(SCENARIO))
    body["load_model"] = "moving_mass"
    body["subsystems"][0].update(mass=1.0, stiffness=1e10)
    detail = _problem(client.post("/v1/simulate", json=body), 422)["detail"]
    assert "`duration`: the collocation would take" in detail


def test_long_simulation_is_cut_short_with_a_422() -> None:
    body = json.loads(json.dumps(SCENARIO))
    body.update(load_model="moving_mass", modes=150)  # about 2 s of collocation
    body["subsystems"][0]["stiffness"] = 6.2e6
    settings = Settings(workers=1, job_workers=0, max_simulate_time=0.5)
    with TestClient(create_app(settings)) as http:
        detail = _problem(http.post("/v1/simulate", json=body), 422)["detail"]
        assert (
            detail.startswith("body.modes: `modes`") and "longer than the 0.5 s allowed" in detail
        )
        assert http.get("/health").status_code == 200  # the pool's worker is free again
        ok = http.post("/v1/simulate", json=SCENARIO)
        assert ok.status_code == 200


def test_not_found_and_wrong_method(client: TestClient) -> None:
    _problem(client.get("/v1/nothing"), 404)
    _problem(client.get("/v1/simulate"), 405)


def test_body_size_limit(client: TestClient) -> None:
    big = json.dumps(SCENARIO) + " " * 300_000
    r = client.post("/v1/simulate", content=big, headers={"content-type": "application/json"})
    _problem(r, 413)


def test_optimize_time_limit_points_to_jobs(client: TestClient) -> None:
    p = _problem(client.post("/v1/optimize", json=PROBLEM_BODY), 422)
    assert ["body", "time_limit"] in [e["loc"] for e in p["errors"]]
    assert "/v1/jobs" in p["detail"]


def test_optimize_small_budget(client: TestClient) -> None:
    body = dict(PROBLEM_BODY, method="optuna", max_evaluations=64, time_limit=5.0)
    r = client.post("/v1/optimize", json=body)
    assert r.status_code == 200, r.text
    res = DesignResult.model_validate(r.json())
    assert res.objective < res.baselines.no_absorber


def test_optimize_tunes_several_absorbers_and_names_a_bad_tune(client: TestClient) -> None:
    """`tune` over HTTP: two absorbers on the cab tuned together (a short budget), each in
    `absorbers`; a `tune` naming a subsystem that is not there is a 422 naming `tune`."""
    body = json.loads(json.dumps(PROBLEM_BODY))
    body["scenarios"][0]["modes"] = 6
    body.update(
        tune=[{"subsystem": 0, "absorber": 0}, {"subsystem": 0, "absorber": 1}],
        method="optuna",
        max_evaluations=64,
        time_limit=10.0,
        max_total_absorber_mass=20.0,
    )
    r = client.post("/v1/optimize", json=body)
    assert r.status_code == 200, r.text
    res = DesignResult.model_validate(r.json())
    assert len(res.absorbers) == 2 and res.absorber == res.absorbers[0]
    assert sum(a.mass for a in res.absorbers) <= 20.0 * (1 + 1e-9)
    assert res.objective < res.baselines.no_absorber
    p = _problem(client.post("/v1/optimize", json=dict(body, tune=[{"subsystem": 4}])), 422)
    assert ["body", "tune"] in [e["loc"] for e in p["errors"]]
    assert "no index 4" in json.dumps(p["errors"])


def test_token_guards_everything_but_health() -> None:
    with TestClient(create_app(Settings(workers=1, job_workers=0, api_token="s3cret"))) as c:
        assert c.get("/health").status_code == 200
        r = c.post("/v1/simulate", json=SCENARIO)
        _problem(r, 401)
        assert r.headers["www-authenticate"] == "Bearer"
        _problem(c.post("/v1/simulate", json=SCENARIO, headers={"authorization": "Bearer no"}), 401)
        ok = c.post("/v1/simulate", json=SCENARIO, headers={"authorization": "Bearer s3cret"})
        assert ok.status_code == 200


def test_tenants_see_and_cancel_only_their_own_jobs_within_their_limits(tmp_path: Path) -> None:
    """A tokens file of digests: each token a tenant with its own jobs and limits; the single
    token keeps working (the default tenant); an unknown token is a 401."""
    tokens = tmp_path / "tokens"
    tokens.write_text(
        f"# tenant, sha256 of its token, limits\nalice {digest('a-tok')}\n\n"
        f"bob {digest('b-tok')} max_queued_jobs=1 max_job_time_limit=100"
        " max_job_evaluations=50  # a small one\n"
    )
    settings = Settings(
        workers=1,
        job_workers=0,
        database_url=f"sqlite:///{tmp_path / 'jobs.db'}",
        api_tokens=tokens,
        api_token="legacy",
    )
    alice, bob = {"authorization": "Bearer a-tok"}, {"authorization": "bearer b-tok"}
    legacy = {"authorization": "BEARER legacy"}
    with TestClient(create_app(settings)) as c:
        a = c.post("/v1/jobs", json=PROBLEM_BODY, headers={**alice, "idempotency-key": "k"})
        assert a.status_code == 202, a.text
        job = a.json()["id"]
        for method in (c.get, c.delete):
            _problem(method(f"/v1/jobs/{job}", headers=bob), 404)  # not even its existence
            _problem(method(f"/v1/jobs/{job}", headers=legacy), 404)
        assert c.get(f"/v1/jobs/{job}", headers=alice).json()["state"] == "queued"
        assert c.get("/v1/jobs", headers=bob).json()["jobs"] == []
        same_key = c.post("/v1/jobs", json=PROBLEM_BODY, headers={**bob, "idempotency-key": "k"})
        assert same_key.status_code == 202 and same_key.json()["id"] != job  # bob's own key
        assert [j["id"] for j in c.get("/v1/jobs", headers=bob).json()["jobs"]] == [
            same_key.json()["id"]
        ]
        full = c.post("/v1/jobs", json=PROBLEM_BODY, headers=bob)
        assert _problem(full, 429)["detail"].endswith("(`max_queued_jobs` = 1)")
        assert full.headers["retry-after"] == "30"
        over = c.post(
            "/v1/jobs",
            json=dict(PROBLEM_BODY, time_limit=86400, max_evaluations=10**7),
            headers=bob,
        )
        errors = _problem(over, 422)["errors"]
        assert [e["loc"] for e in errors] == [["body", "time_limit"], ["body", "max_evaluations"]]
        assert "at most 100 s for tenant 'bob' (its `max_job_time_limit`)" in errors[0]["msg"]
        assert c.delete(f"/v1/jobs/{same_key.json()['id']}", headers=bob).status_code == 200
        assert c.post("/v1/jobs", json=PROBLEM_BODY, headers=bob).status_code == 202  # room again
        assert c.post("/v1/jobs", json=PROBLEM_BODY, headers=legacy).status_code == 202
        assert len(c.get("/v1/jobs", headers=legacy).json()["jobs"]) == 1
        assert c.delete(f"/v1/jobs/{job}", headers=alice).json()["state"] == "cancelled"
        _problem(c.get("/v1/jobs", headers={"authorization": "Bearer a-tok2"}), 401)
        _problem(c.get("/v1/jobs", headers={"authorization": f"Bearer {digest('a-tok')}"}), 401)


@pytest.mark.parametrize(
    ("line", "says"),
    [
        ("alice", "line 1: expected `<tenant> <sha256"),
        ("al ice " + "0" * 64, "line 1: expected"),
        ("alice " + "0" * 64 + " max_queued=3", "unknown limit 'max_queued'"),
        ("alice " + "0" * 64 + " max_queued_jobs=x", "`max_queued_jobs` must be a number"),
        ("alice " + "0" * 64 + " max_job_time_limit=-1", "must be positive"),
        (f"a {'0' * 64}\nb {'0' * 64}", "line 2: this token's digest is listed twice"),
    ],
)
def test_a_tokens_file_it_cannot_use_is_refused_at_start(
    tmp_path: Path, line: str, says: str
) -> None:
    tokens = tmp_path / "tokens"
    tokens.write_text(line + "\n")
    with pytest.raises(TokensFileError, match=re.escape(says)):
        create_app(Settings(api_tokens=tokens))
    with pytest.raises(TokensFileError, match="cannot read"):
        create_app(Settings(api_tokens=tmp_path / "none"))


def test_openapi_file_matches_the_app() -> None:
    assert PATH.read_text() == document(), "run: python -m service.openapi"
    spec = create_app(Settings()).openapi()
    ops = {op["operationId"] for path in spec["paths"].values() for op in path.values()}
    assert ops == {
        "livez",
        "health",
        "simulate",
        "simulate_series",
        "optimize",
        "submit_job",
        "get_job",
        "cancel_job",
        "list_jobs",
    }


def test_openapi_tells_the_truth() -> None:
    spec = create_app(Settings()).openapi()
    assert spec["components"]["securitySchemes"]["HTTPBearer"]["scheme"] == "bearer"
    ops = {(p, m): op for p, path in spec["paths"].items() for m, op in path.items()}
    assert set(ops["/health", "get"]["responses"]) == {"200", "503"}
    assert set(ops["/livez", "get"]["responses"]) == {"200"}
    assert "security" not in ops["/health", "get"] and "security" not in ops["/livez", "get"]
    assert set(ops["/v1/jobs/{job_id}", "get"]["responses"]) == {"200", "401", "404", "500", "503"}
    assert set(ops["/v1/jobs", "post"]["responses"]) == {
        "202",
        "401",
        "409",
        "413",
        "422",
        "429",
        "500",
        "503",
    }
    csv = ops["/v1/simulate/series", "post"]["responses"]["200"]["content"]
    assert csv == {"text/csv": {"schema": {"type": "string"}}}
    for route in ("/v1/simulate", "/v1/simulate/series", "/v1/optimize"):
        assert {"503", "504"} <= set(ops[route, "post"]["responses"])
    located = ops["/v1/jobs", "post"]["responses"]["202"]["headers"]
    assert located["Location"]["schema"] == {"type": "string"}
    health = ops["/health", "get"]["responses"]["503"]["content"]  # readiness: which part
    assert health == {"application/json": {"schema": {"$ref": "#/components/schemas/Health"}}}
    for (path, _), op in ops.items():
        for code, r in op["responses"].items():
            if code[0] in "45" and path != "/health":
                assert r["content"] == {
                    "application/problem+json": {"schema": {"$ref": "#/components/schemas/Problem"}}
                }, (path, code)
    assert "HTTPValidationError" not in spec["components"]["schemas"]


def test_docs_work_offline(client: TestClient) -> None:
    """Every asset /docs and /redoc reference is served by the app itself: no CDN."""
    import re

    for page in ("/docs", "/redoc"):
        html = client.get(page)
        assert html.status_code == 200
        refs = re.findall(r"""(?:src|href)=["']([^"']+)["']""", html.text)
        refs += re.findall(r"""url: ?["']([^"']+)["']""", html.text)
        assert refs, html.text
        for ref in refs:
            assert not ref.startswith(("http:", "https:", "//")), ref
            assert client.get(ref).status_code == 200, ref


def test_small_http_promises(client: TestClient) -> None:
    wrong = client.get("/v1/simulate")
    assert wrong.status_code == 405 and wrong.headers["allow"] == "POST"
    text = json.dumps(SCENARIO, indent=1)
    broken = text[: text.rindex("}")] + ",\n}"  # a trailing comma on the last line
    r = client.post("/v1/simulate", content=broken, headers={"content-type": "application/json"})
    p = _problem(r, 422)
    line = broken.count("\n") + 1
    assert p["errors"][0]["loc"] == ["body"]
    assert f"line {line} column 1" in p["errors"][0]["msg"], p


def test_a_time_integration_cut_names_its_field() -> None:
    body = json.loads(json.dumps(SCENARIO))
    body.update(load_model="moving_mass", modes=120)  # about 1 s of collocation
    settings = Settings(workers=1, job_workers=0, max_simulate_time=0.2)
    with TestClient(create_app(settings)) as http:
        p = _problem(http.post("/v1/simulate", json=body), 422)
        assert [e["loc"] for e in p["errors"]] == [["body", "modes"]]


def test_lower_case_bearer_is_accepted() -> None:
    with TestClient(create_app(Settings(workers=1, job_workers=0, api_token="s3cret"))) as c:
        r = c.post("/v1/simulate", json=SCENARIO, headers={"authorization": "bearer s3cret"})
        assert r.status_code == 200, r.text


def test_extreme_bounds_over_http_are_no_500(client: TestClient) -> None:
    body = dict(
        PROBLEM_BODY,
        bounds={"mass": [0.01, 0.02], "stiffness": [1e6, 1e7], "damping": [0.0, 2000.0]},
        time_limit=5.0,
        max_evaluations=40,
    )
    for method in ("auto", "ipopt", "slp", "optuna", "pareto"):
        r = client.post("/v1/optimize", json=dict(body, method=method))
        assert r.status_code == 200, r.text
        res = DesignResult.model_validate(r.json())
        assert res.status.value in ("no_benefit", "budget_exhausted"), res.message
        assert "Den Hartog's tuning for" in res.message


@pytest.mark.parametrize("error", [RuntimeError, ValueError, KeyError])
def test_an_unexpected_error_is_logged_and_discloses_nothing(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture, error: type[Exception]
) -> None:
    """Only the solver's, the optimisers' and the store's own refusals are 422s: any other
    exception, a ValueError of a library included, is a 500 whose trace is in the log."""
    from service.jobs.store import JobStore

    def broken(self: JobStore, job_id: str, **_: object) -> None:
        raise error("SELECT secret FROM internals")

    monkeypatch.setattr(JobStore, "get", broken)
    app = create_app(Settings(workers=1, job_workers=0))
    with (
        TestClient(app, raise_server_exceptions=False) as http,
        caplog.at_level("ERROR", logger="dvatune.service"),
    ):
        r = http.get("/v1/jobs/abc")
        p = _problem(r, 500)
        assert r.headers["connection"] == "close"  # the next request starts afresh
    assert "secret" not in json.dumps(p)
    assert any("SELECT secret" in (r.exc_text or "") for r in caplog.records), caplog.text


def test_bad_cursors_and_ids_are_client_errors(client: TestClient) -> None:
    p = _problem(client.get("/v1/jobs", params={"cursor": "s99999999999999999999"}), 422)
    assert ["query", "cursor"] in [e["loc"] for e in p["errors"]]
    _problem(client.get("/v1/jobs/a%00b"), 404)
    _problem(client.delete("/v1/jobs/a%00b"), 404)


@pytest.mark.parametrize("value", [True, "10"])
def test_numbers_must_be_json_numbers(client: TestClient, value: object) -> None:
    """No boolean or string stands for a number: a 422 naming the field."""
    p = _problem(client.post("/v1/optimize", json=dict(PROBLEM_BODY, time_limit=value)), 422)
    assert [e["loc"] for e in p["errors"]] == [["body", "time_limit"]]


def test_a_chunked_body_over_the_limit_is_a_413(client: TestClient) -> None:
    def chunks() -> Iterator[bytes]:
        yield b'{"pad": "'
        for _ in range(10):
            yield b"x" * 50_000  # 500 kB in all, no Content-Length: over the 200 kB limit
        yield b'"}'

    r = client.post("/v1/simulate", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413, r.text
    assert r.headers["content-type"] == "application/problem+json"


@pytest.mark.parametrize(
    ("body", "says"),
    [
        (b"[" * 100_000 + b"]" * 100_000, "nests arrays or objects too deeply"),
        (b'{"modes": ' + b"9" * 5000 + b"}", "an integer with too many digits"),
        (b'{"modes": "\xff"}', "not JSON text in UTF-8"),
    ],
    ids=["deep", "digits", "latin-1"],
)
def test_unparsable_bodies_say_why(client: TestClient, body: bytes, says: str) -> None:
    r = client.post("/v1/simulate", content=body, headers={"content-type": "application/json"})
    p = _problem(r, 422)
    assert says in p["errors"][0]["msg"], p


def test_the_token_is_checked_before_the_body_is_read() -> None:
    settings = Settings(workers=1, job_workers=0, api_token="s3cret", max_body_bytes=1_000)
    with TestClient(create_app(settings)) as c:
        big = b"x" * 5_000  # over the body limit: refused for the token first, not read
        r = c.post("/v1/simulate", content=big, headers={"content-type": "application/json"})
        assert r.status_code == 401 and r.headers["WWW-Authenticate"] == "Bearer"
        auth = {"content-type": "application/json", "Authorization": "BEARER s3cret"}
        assert c.post("/v1/simulate", content=big, headers=auth).status_code == 413  # then size
        assert c.post("/v1/simulate", json=SCENARIO, headers=auth).status_code == 200
