"""The report pages: one result (align, check) or a batch, as one self-contained HTML file."""

from __future__ import annotations

import json
from html import escape
from typing import Any

import numpy as np

from .svg import histogram, line_chart, scatter

_STYLE = """
body{font:14px/1.45 system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:24px;color:#222;max-width:1180px}
h1{font-size:20px;margin:0 0 4px} h2{font-size:16px;margin:22px 0 8px;border-bottom:1px solid #ddd}
.status{display:inline-block;padding:2px 10px;border-radius:10px;color:#fff;font-weight:600}
.ok{background:#2e7d32}.gate_failed{background:#c62828}.error{background:#6a1b9a}.skipped{background:#757575}
.views{display:grid;grid-template-columns:repeat(2,max-content);gap:10px} table{border-collapse:collapse;margin:6px 0}
td,th{border:1px solid #ddd;padding:3px 8px;text-align:left;vertical-align:top} th{background:#f3f3f6}
code,pre{font:12px ui-monospace,Menlo,Consolas,monospace} pre{background:#f6f6f9;padding:8px;overflow:auto}
"""
_SOURCE, _TARGET, _MOVED = "#e45756", "#4c78a8", "#54a24b"


def _html(title: str, body: str) -> str:
    return (
        f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{escape(title)}</title>'
        f"<style>{_STYLE}</style></head><body>{body}</body></html>\n"
    )


def _number(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return escape(str(value))


def _rows(pairs: list[tuple[str, Any]]) -> str:
    return "<table>" + "".join(f"<tr><th>{escape(k)}</th><td>{v}</td></tr>" for k, v in pairs) + "</table>"


def _matrix(rows: list[list[float]]) -> str:
    return "<pre>" + "\n".join("  ".join(f"{v: .9f}" for v in row) for row in rows) + "</pre>"


def _numbers(doc: dict[str, Any]) -> str:
    t = doc.get("transform") or {}
    res = doc.get("residuals") or {}
    inl = doc.get("inliers") or {}
    pairs: list[tuple[str, Any]] = [
        ("status", f'<span class="status {escape(doc["status"])}">{escape(doc["status"])}</span>'),
        (
            "model / dimension / pairing",
            f"{_number(doc.get('model'))} / {doc.get('dimension')} / {_number(doc.get('pairing'))}",
        ),
        ("rotation angle (deg)", _number(t.get("rotation_angle_deg"))),
        ("translation", ", ".join(_number(v) for v in t.get("translation", []))),
        ("scale", _number(t.get("scale"))),
        ("residuals", " · ".join(f"{k} {_number(v)}" for k, v in res.items())),
        (
            "inliers",
            f"{inl.get('count')} of {inl.get('total')} ({inl.get('ratio', 0):.1%}) "
            f"within {_number(inl.get('threshold'))}",
        ),
    ]
    if doc.get("ransac"):
        pairs.append(("ransac", " · ".join(f"{k} {_number(v)}" for k, v in doc["ransac"].items())))
    if doc.get("icp"):
        pairs.append(("icp", " · ".join(f"{k} {_number(v)}" for k, v in doc["icp"].items() if k != "history")))
    if doc.get("conditioning"):
        pairs.append(("conditioning ratio", _number(doc["conditioning"].get("ratio"))))
    for gate in doc.get("gates", []):
        verdict = "passed" if gate["passed"] else "<b>FAILED</b>"
        reason = f" ({escape(gate['reason'])})" if gate.get("reason") else ""
        pairs.append(
            (f"gate {gate['name']}", f"{_number(gate['value'])} (limit {_number(gate['limit'])}) {verdict}{reason}")
        )
    for item in doc.get("inputs", []):
        pairs.append(
            (
                "input",
                f"{escape(item['path'])} ({item['points']} points, {escape(item['format'])}, "
                f"sha256 <code>{escape(item['sha256'][:16])}…</code>)",
            )
        )
    pairs.append(("time (s)", " · ".join(f"{k} {v:.3f}" for k, v in (doc.get("timing_s") or {}).items())))
    return _rows(pairs) + "<h2>Transform (source → target, row-major)</h2>" + _matrix(t.get("matrix", []))


def result_report(
    doc: dict[str, Any], source: np.ndarray | None, target: np.ndarray | None, residuals: np.ndarray | None, title: str
) -> str:
    """The page for one alignment or check: views before and after, residuals, ICP, the numbers."""
    parts = [f"<h1>{escape(title)}</h1>", _numbers(doc)]
    if doc.get("uncertainty"):
        from .survey_section import survey_section

        parts.append(survey_section(doc))
    if source is not None and target is not None and source.shape[1] in (2, 3):
        matrix = np.array(doc["transform"]["matrix"])
        d = source.shape[1]
        moved = source @ matrix[:d, :d].T + matrix[:d, d]
        views = [(0, 1, "top (x, y)")] + ([(0, 2, "side (x, z)")] if d == 3 else [])
        parts.append("<h2>Before and after</h2><div class='views'>")
        for a, b, name in views:
            parts.append(
                scatter([(target, _TARGET, "target"), (source, _SOURCE, "source")], (a, b), f"before · {name}")
            )
        for a, b, name in views:
            parts.append(
                scatter([(target, _TARGET, "target"), (moved, _MOVED, "moved source")], (a, b), f"after · {name}")
            )
        parts.append("</div>")
    parts.append("<h2>Residuals and convergence</h2><div class='views'>")
    if residuals is not None:
        parts.append(
            histogram(
                residuals, "residuals (distance to target)", threshold=(doc.get("inliers") or {}).get("threshold")
            )
        )
    icp = doc.get("icp")
    if icp and icp.get("history"):
        steps = icp["history"]
        parts.append(
            line_chart(
                [
                    ([s["rmse"] for s in steps], "#e45756", "rmse"),
                    ([s["fitness"] for s in steps], "#4c78a8", "fitness"),
                ],
                "ICP convergence",
            )
        )
    parts.append("</div><h2>Result document</h2><pre>" + escape(json.dumps(doc, indent=2)[:200_000]) + "</pre>")
    return _html(title, "".join(parts))


def batch_report(rows: list[dict[str, Any]], title: str) -> str:
    """The page for a batch: one table row per manifest row, with its status and key numbers."""
    counts: dict[str, int] = {}
    for row in rows:
        counts[row["status"]] = counts.get(row["status"], 0) + 1
    columns = ("#", "name", "status", "rmse", "inlier ratio", "rotation (deg)", "message")
    header = "<tr>" + "".join(f"<th>{c}</th>" for c in columns) + "</tr>"
    lines = []
    for i, row in enumerate(rows, start=1):
        doc = row.get("result") or {}
        res, inl, t = doc.get("residuals") or {}, doc.get("inliers") or {}, doc.get("transform") or {}
        message = (doc.get("error") or {}).get("message", "") or "; ".join(
            f"{g['name']} {g['value']:.4g} vs {g['limit']:.4g}" for g in doc.get("gates", []) if not g["passed"]
        )
        lines.append(
            f"<tr><td>{i}</td><td>{escape(row['name'])}</td><td><span class='status {escape(row['status'])}'>"
            f"{escape(row['status'])}</span></td><td>{_number(res.get('rmse', ''))}</td>"
            f"<td>{_number(inl.get('ratio', ''))}</td><td>{_number(t.get('rotation_angle_deg', ''))}</td>"
            f"<td>{escape(message)}</td></tr>"
        )
    summary = " · ".join(f"{k}: {v}" for k, v in sorted(counts.items()))
    body = f"<h1>{escape(title)}</h1><p>{len(rows)} rows · {escape(summary)}</p><table>{header}{''.join(lines)}</table>"
    return _html(title, body)
