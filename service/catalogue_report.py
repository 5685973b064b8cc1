"""The outputs of a batch run: ``results.jsonl``, ``summary.csv`` and ``report.html``.

``report.html`` is one self-contained file (images inline as PNG data URIs): a table of every
problem with its reduction, status and change against the previous run in the same directory
(worsenings beyond `service.catalogue.WORSE` flagged), then one section per problem with its
design, its response histories (no absorber, Den Hartog, optimum), its convergence and its
Pareto front when it has one, or its error.
"""

from __future__ import annotations

import base64
import csv
import os
from datetime import UTC, datetime
from pathlib import Path

import jinja2

from service import text
from service.catalogue import WORSE, Record, change, worsened

COLUMNS = [
    "name",
    "state",
    "reused",
    "objective",
    "no_absorber",
    "den_hartog",
    "reduction",
    "absorber_mass",
    "absorber_stiffness",
    "absorber_damping",
    "absorber_stroke",
    "feasible",
    "status",
    "evaluations",
    "wall_time",
    "previous_objective",
    "change",
    "worse",
    "error",
    "job_id",
    "digest",
]


def _atomic(path: Path, content: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(content)
    os.replace(tmp, path)


def row(rec: Record, before: Record | None) -> dict[str, object]:
    """The summary row of one record against its previous run's record."""
    out: dict[str, object] = {c: "" for c in COLUMNS}
    out.update(name=rec.name, state=rec.state, reused=rec.reused, job_id=rec.job_id or "")
    out.update(digest=rec.digest, error=rec.error or "", wall_time=f"{rec.wall_time:.3f}")
    res = rec.result
    if res is not None:
        out.update(
            objective=repr(res.objective),
            no_absorber=repr(res.baselines.no_absorber),
            den_hartog=repr(res.baselines.den_hartog),
            reduction=repr(res.reduction),
            absorber_mass=repr(res.absorber.mass),
            absorber_stiffness=repr(res.absorber.stiffness),
            absorber_damping=repr(res.absorber.damping),
            absorber_stroke=repr(res.absorber_stroke),
            feasible=res.feasible,
            status=res.status.value,
            evaluations=res.evaluations,
        )
    if before is not None and before.result is not None:
        out["previous_objective"] = repr(before.result.objective)
    d = change(rec, before)
    if d is not None:
        out.update(change=repr(d), worse=d > WORSE)
    return out


_TEMPLATE = jinja2.Environment(autoescape=True, undefined=jinja2.StrictUndefined).from_string(
    """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>dvatune batch report</title>
<style>
body { font-family: system-ui, sans-serif; margin: 2em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
.failed { background: #fdd; } .worse { background: #fec; font-weight: bold; }
.no_benefit { background: #eef; }
pre { background: #f6f6f6; padding: 0.5em; white-space: pre-wrap; }
img { max-width: 100%; }
</style></head><body>
<h1>dvatune batch report</h1>
<p>{{ when }}: {{ records|length }} problems, {{ succeeded }} succeeded ({{ reused }} reused
from the store), {{ failed }} failed.
{% if has_previous %}Compared with the previous run in this directory: {{ worse|length }}
got worse by more than {{ "%.1f"|format(threshold * 100) }} %.{% else %}No previous run in
this directory to compare with.{% endif %}</p>
{% if worse %}<p class="worse">Worse than the previous run: {{ worse|join(", ") }}</p>{% endif %}
<table id="summary">
<tr><th>problem</th><th>state</th><th>objective: peak of</th><th>optimum</th>
<th>no absorber</th><th>Den Hartog</th><th>reduction (%)</th><th>previous</th>
<th>change (%)</th><th>status</th></tr>
{% for r in rows %}<tr class="{{ r.css }}">
<td><a href="#p-{{ loop.index }}">{{ r.name }}</a></td><td>{{ r.state }}</td>
<td>{{ r.quantity }}</td><td>{{ r.objective }}</td><td>{{ r.no_absorber }}</td>
<td>{{ r.den_hartog }}</td>
<td>{{ r.reduction }}</td><td>{{ r.previous }}</td><td>{{ r.change }}</td><td>{{ r.status }}</td>
</tr>{% endfor %}
</table>
{% for r in rows %}<section id="p-{{ loop.index }}">
<h2>{{ r.name }}</h2>
{% if r.error %}<p>Failed:</p><pre>{{ r.error }}</pre>{% else %}
<table>{% for k, v in r.design %}<tr><td>{{ k }}</td><td>{{ v }}</td></tr>{% endfor %}</table>
<p>{{ r.message }}</p>
{% for title, uri in r.images %}<figure><img alt="{{ r.name }}: {{ title }}" src="{{ uri }}">
<figcaption>{{ title }}</figcaption></figure>{% endfor %}{% endif %}
</section>{% endfor %}
</body></html>
"""
)

_CAPTIONS = {
    "histories": "Response history: no absorber, Den Hartog (same mass), optimum",
    "convergence": "Best objective against evaluations",
    "detuning": "Objective with the absorber's or the subsystem's stiffness off by 5 and 10 %",
    "front": "Pareto front: objective against absorber mass",
}


def _view(rec: Record, before: Record | None, images: dict[str, bytes]) -> dict[str, object]:
    d = change(rec, before)
    u = text.unit(rec.quantity) if rec.quantity else ""
    res = rec.result
    view: dict[str, object] = {
        "name": rec.name,
        "state": rec.state + (" (reused)" if rec.reused else ""),
        "css": "failed"
        if rec.state == "failed"
        else "worse"
        if worsened(rec, before)
        else "no_benefit"
        if res is not None and res.status.value == "no_benefit"
        else "",
        "quantity": rec.quantity.replace("_", " "),
        "previous": ""
        if before is None or before.result is None
        else f"{before.result.objective:.6g} {u}",
        "change": "" if d is None else f"{100 * d:+.2f}",
        "error": rec.error,
        "objective": "",
        "no_absorber": "",
        "den_hartog": "",
        "reduction": "",
        "status": "",
        "message": "",
        "design": [],
        "images": [
            (_CAPTIONS[k], "data:image/png;base64," + base64.b64encode(v).decode())
            for k, v in images.items()
        ],
    }
    if res is not None:
        ab = res.absorber
        view.update(
            objective=f"{res.objective:.6g} {u}",
            no_absorber=f"{res.baselines.no_absorber:.6g} {u}",
            den_hartog=f"{res.baselines.den_hartog:.6g} {u}",
            reduction=f"{100 * res.reduction:.1f}",
            status=res.status.value,
            message=res.message,
            design=[
                ("absorber mass", f"{ab.mass:.6g} kg"),
                ("absorber stiffness", f"{ab.stiffness:.6g} N/m"),
                ("absorber damping", f"{ab.damping:.6g} N s/m"),
                ("worst absorber stroke", f"{res.absorber_stroke:.6g} m"),
                ("feasible", str(res.feasible)),
                ("method", res.method),
                ("evaluations", str(res.evaluations)),
                ("wall time", f"{res.wall_time:.2f} s"),
            ],
        )
    return view


def write(
    out: Path,
    records: list[Record],
    previous: dict[str, Record],
    images: dict[str, dict[str, bytes]],
) -> None:
    """Write the three outputs of a run into `out` (each replaced atomically)."""
    out.mkdir(parents=True, exist_ok=True)
    _atomic(out / "results.jsonl", "".join(r.model_dump_json() + "\n" for r in records))
    tmp = out / ".summary.csv.tmp"
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for r in records:
            w.writerow(row(r, previous.get(r.name)))
    os.replace(tmp, out / "summary.csv")
    views = [_view(r, previous.get(r.name), images.get(r.name, {})) for r in records]
    worse = [r.name for r in records if worsened(r, previous.get(r.name))]
    html = _TEMPLATE.render(
        when=datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        records=records,
        succeeded=sum(r.state == "succeeded" for r in records),
        reused=sum(r.reused for r in records),
        failed=sum(r.state == "failed" for r in records),
        has_previous=bool(previous),
        worse=worse,
        threshold=WORSE,
        rows=views,
    )
    _atomic(out / "report.html", html)


def summary_table(records: list[Record], previous: dict[str, Record]) -> str:
    """A text table of the run for the terminal."""
    rows = [["problem", "state", "objective", "reduction", "vs previous", "status / error"]]
    for r in records:
        d = change(r, previous.get(r.name))
        res = r.result
        rows.append(
            [
                r.name,
                r.state + (" (reused)" if r.reused else ""),
                "" if res is None else f"{res.objective:.6g}",
                "" if res is None else f"{res.reduction:.1%}",
                "" if d is None else f"{d:+.2%}" + (" WORSE" if d > WORSE else ""),
                res.status.value if res is not None else (r.error or "").splitlines()[0],
            ]
        )
    return text.table(rows)
