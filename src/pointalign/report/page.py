"""The report pages: one result (align, check) or a batch, as one self-contained HTML file.

A page is a pure function of what it is given: the same result document and points give the same bytes
(no clock, no random ids, every number in a fixed format). The result document holds the measured times,
which are the only numbers that change from one run of the same job to the next."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from html import escape
from typing import Any

import numpy as np

from .charts import Layer, Series, histogram, line_chart, scatter, viridis

_STYLE = """
body{font:14px/1.45 system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:24px auto;color:#222;max-width:1320px;
padding:0 16px}
h1{font-size:20px;margin:0 0 6px;overflow-wrap:anywhere} h2{font-size:16px;margin:26px 0 8px;
border-bottom:1px solid #ddd;padding-bottom:2px}
p.note{color:#555;margin:4px 0 8px;max-width:900px}
.status{display:inline-block;padding:2px 10px;border-radius:10px;color:#fff;font-weight:600;white-space:nowrap}
.ok{background:#2e7d32}.gate_failed{background:#c62828}.error{background:#6a1b9a}.skipped{background:#757575}
.unverified{background:#ef6c00}
.views{display:flex;flex-wrap:wrap;gap:12px;align-items:flex-start}
.views svg{flex:0 1 auto;max-width:100%;height:auto;border:1px solid #e3e3ea;border-radius:4px}
.scroll{overflow-x:auto;max-width:100%}
table{border-collapse:collapse;margin:6px 0}
td,th{border:1px solid #ddd;padding:3px 8px;text-align:left;vertical-align:top}
th{background:#f3f3f6;font-weight:600} td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
table.kv th{white-space:nowrap}
code,pre,.mono{font:12px ui-monospace,Menlo,Consolas,monospace}
pre{background:#f6f6f9;padding:8px;overflow:auto;max-height:520px}
tr.outlier td{background:#fff4f4} .bad{color:#c62828;font-weight:600}
details summary{cursor:pointer;color:#334}
"""
_SOURCE, _TARGET, _MOVED, _TARGET_FAINT = "#e45756", "#4c78a8", "#54a24b", "#9aa7b8"
_SEPARATE_FRAMES = 4.0  # a cloud that would fill under 1/4 of a common view is drawn in its own frame
_SIZE_RATIO = 50.0  # ... as is one 50 times smaller than the other
_PAIR_ROWS = 1000  # rows of the per-pair table; the residuals file (--residuals-out) has them all


def _html(title: str, body: str) -> str:
    return (
        f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
        f'<meta name="viewport" content="width=device-width, initial-scale=1"><title>{escape(title)}</title>'
        f"<style>{_STYLE}</style></head><body>{body}</body></html>\n"
    )


def cell(value: Any) -> str:
    """A value for a table cell: full-precision floats (the shortest text that reads back the same number),
    yes/no for booleans, a dash for nothing; never a Python literal (None, True)."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "—" if not np.isfinite(value) else repr(value)
    if isinstance(value, (list, tuple)):
        return ", ".join(cell(v) for v in value) if value else "—"
    if isinstance(value, dict):
        return " · ".join(f"{escape(str(k))} {cell(v)}" for k, v in value.items()) if value else "—"
    return escape(str(value))


def short(value: Any) -> str:
    """A value for reading at a glance (6 significant digits); full precision lives in the matrix and JSON."""
    if isinstance(value, float) and np.isfinite(value):
        return f"{value:.6g}"
    return cell(value)


def _rows(pairs: Sequence[tuple[str, str]]) -> str:
    return (
        "<div class='scroll'><table class='kv'>"
        + "".join(f"<tr><th>{escape(k)}</th><td>{v}</td></tr>" for k, v in pairs)
        + "</table></div>"
    )


def _matrix(rows: list[list[float]], caption: str) -> str:
    """The matrix at full precision, one cell per entry (columns line up, nothing is rounded)."""
    if not rows:
        return ""
    body = "".join(
        "<tr>" + "".join(f"<td class='num mono'>{cell(float(v))}</td>" for v in row) + "</tr>" for row in rows
    )
    return (
        f"<div class='scroll'><table><caption style='text-align:left'>{escape(caption)}</caption>{body}</table></div>"
    )


def _numbers(doc: dict[str, Any]) -> list[tuple[str, str]]:
    t = doc.get("transform") or {}
    res = doc.get("residuals") or {}
    inl = doc.get("inliers") or {}
    status = str(doc.get("status"))
    pairs: list[tuple[str, str]] = [("status", f'<span class="status {escape(status)}">{escape(status)}</span>')]
    for key in ("model", "dimension", "pairing"):  # a check's document has no model: no row, not a dash
        if doc.get(key) is not None:
            pairs.append((key, cell(doc[key])))
    if doc.get("pairing_rule"):
        pairs[-1] = (pairs[-1][0], pairs[-1][1] + f" ({cell(doc['pairing_rule'])})")
    if t:
        pairs += [
            ("rotation angle", f"{cell(t.get('rotation_angle_deg'))}°"),
            ("translation", f"<span class='mono'>({cell(t.get('translation'))})</span>"),
            ("scale", f"<span class='mono'>{cell(t.get('scale'))}</span>"),
        ]
    if res:
        pairs.append(("residuals", " · ".join(f"{escape(k)} {short(v)}" for k, v in res.items())))
    if inl:
        ratio = inl.get("ratio")
        pairs.append(
            (
                "inliers",
                f"{cell(inl.get('count'))} of {cell(inl.get('total'))}"
                + (f" ({ratio:.1%})" if isinstance(ratio, float) else "")
                + (f" within {short(inl.get('threshold'))}" if inl.get("threshold") is not None else ""),
            )
        )
    if doc.get("ransac"):
        pairs.append(("ransac", " · ".join(f"{escape(k)} {short(v)}" for k, v in doc["ransac"].items())))
    if doc.get("icp"):
        icp = {k: v for k, v in doc["icp"].items() if k not in ("history", "levels")}
        pairs.append(("icp", " · ".join(f"{escape(k)} {short(v)}" for k, v in icp.items())))
    verification = doc.get("verification")
    if isinstance(verification, dict) and verification.get("verdict"):
        pairs.append(("verification", cell(verification.get("verdict"))))
    if doc.get("conditioning"):
        pairs.append(("conditioning ratio", short(doc["conditioning"].get("ratio"))))
    for gate in doc.get("gates", []):
        verdict = "passed" if gate.get("passed") else "<span class='bad'>FAILED</span>"
        reason = f" ({escape(str(gate['reason']))})" if gate.get("reason") else ""
        pairs.append(
            (
                f"gate {gate.get('name')}",
                f"{short(gate.get('value'))} (limit {short(gate.get('limit'))}) {verdict}{reason}",
            )
        )
    counted = "poses" if "trajectory" in doc else "points"  # a trajectory's rows are poses
    for item in doc.get("inputs", []):
        sha = str(item.get("sha256") or "")
        pairs.append(
            (
                "input",
                f"{cell(item.get('path'))} ({cell(item.get('points'))} {counted}, {cell(item.get('format'))}"
                + (f", sha256 <code>{escape(sha[:16])}…</code>" if sha else "")
                + ")",
            )
        )
    timing = doc.get("timing_s") or {}
    if timing:
        pairs.append(("time", " · ".join(f"{escape(k)} {v:.3f} s" for k, v in timing.items())))
    return pairs


def _diagonal(points: np.ndarray) -> float:
    return float(np.linalg.norm(points.max(axis=0) - points.min(axis=0))) if points.size else 0.0


def frames_differ(source: np.ndarray, target: np.ndarray) -> bool:
    """Whether a common view would shrink a cloud to a few pixels: far apart (site vs UTM coordinates) or
    of very different sizes."""
    a, b = _diagonal(source), _diagonal(target)
    union = _diagonal(np.vstack([source.min(axis=0), source.max(axis=0), target.min(axis=0), target.max(axis=0)]))
    largest, smallest = max(a, b), min(a, b)
    if largest == 0:
        return union > 0
    return union > _SEPARATE_FRAMES * largest or smallest * _SIZE_RATIO < largest


def _views(doc: dict[str, Any], source: np.ndarray, target: np.ndarray, residuals: np.ndarray | None, unit: str) -> str:
    matrix = np.array(doc["transform"]["matrix"], dtype=float)
    d = source.shape[1]
    moved = source @ matrix[:d, :d].T + matrix[:d, d]
    projections = [(0, 1, "top (x, y)")] + ([(0, 2, "side (x, z)")] if d == 3 else [])
    parts = ["<h2>Before</h2>"]
    separate = frames_differ(source, target)
    if separate:
        parts.append(
            "<p class='note'>The two inputs are in different frames (far apart or of very different sizes): "
            "each is drawn on its own scale, so that both can be seen.</p>"
        )
    for a, b, name in projections:
        parts.append("<div class='views'>")
        if separate:
            parts.append(scatter([Layer(source, _SOURCE, "source (own frame)")], (a, b), f"source · {name}"))
            parts.append(scatter([Layer(target, _TARGET, "target (own frame)")], (a, b), f"target · {name}"))
        else:
            layers = [Layer(target, _TARGET, "target"), Layer(source, _SOURCE, "source")]
            parts.append(scatter(layers, (a, b), f"before · {name}"))
        parts.append("</div>")
    parts.append("<h2>After</h2>")
    colours, top = None, 1.0
    if residuals is not None and residuals.shape[0] == moved.shape[0] and residuals.size:
        threshold = (doc.get("inliers") or {}).get("threshold")
        finite = residuals[np.isfinite(residuals)]
        top = float(threshold) if threshold else float(np.percentile(finite, 95)) if finite.size else 1.0
        top = top if top > 0 else 1.0
        colours = viridis(residuals / top)
    for a, b, name in projections:
        parts.append("<div class='views'>")
        layers = [Layer(target, _TARGET, "target"), Layer(moved, _MOVED, "moved source")]
        parts.append(scatter(layers, (a, b), f"after · {name}"))
        if colours is not None:
            layers = [
                Layer(target, _TARGET_FAINT, "target", opacity=0.35),
                Layer(moved, "#3b518b", "moved source, coloured by residual", colours=colours, opacity=0.85),
            ]
            bar = (0.0, top, f"residual ({unit})")
            parts.append(scatter(layers, (a, b), f"after · residuals · {name}", colour_bar=bar))
        parts.append("</div>")
    return "".join(parts)


def _icp_chart(icp: dict[str, Any], unit: str) -> str:
    steps = icp.get("history") or []
    if not steps:
        return ""
    levels = icp.get("levels") or []
    bounds: list[tuple[str, int, int]] = []
    start = 0
    for level in levels:
        bounds.append((str(level["level"]), start, start + int(level["iterations"])))
        start += int(level["iterations"])
    if not bounds or start != len(steps):
        bounds = [("", 0, len(steps))]
    series: list[Series] = []
    for name, lo, hi in bounds:
        part = steps[lo:hi]
        if not part:
            continue
        x = [float(s["iteration"]) for s in part]
        fine = name == "fine"
        series.append(Series(x, [float(s["rmse"]) for s in part], "#e45756", "inlier rmse", "left", fine))
        series.append(Series(x, [float(s["max_distance"]) for s in part], "#999999", "max distance", "left", fine))
        series.append(Series(x, [float(s["fitness"]) for s in part], "#4c78a8", "fitness (right axis)", "right", fine))
    extra = [("line:#333333", "coarse: voxel grids"), ("dash:#333333", "fine: full clouds")] if len(bounds) > 1 else []
    markers = [
        (float(steps[lo]["iteration"]) - 0.5, "coarse → fine") for name, lo, _ in bounds if name == "fine" and lo
    ]
    note = (
        "<p class='note'>ICP runs coarse to fine: first on the voxel grids, then on the full clouds. The levels are "
        "drawn as separate lines: the jump at the change is the finer data, not a divergence.</p>"
        if len(bounds) > 1
        else ""
    )
    chart = line_chart(
        series,
        "ICP convergence",
        "iteration",
        f"rmse, max distance ({unit})",
        "fitness (inliers / source points)",
        right_range=(0.0, 1.0),
        markers=markers,
        legend_extra=extra,
    )
    return note + chart


def _pair_table(
    doc: dict[str, Any],
    source: np.ndarray,
    target: np.ndarray,
    residuals: np.ndarray,
    inliers: np.ndarray | None,
    ids: Sequence[str] | None,
) -> str:
    """Per pair: id, the residual's components (target − T(source)), its length, inlier or outlier; worst first."""
    matrix = np.array(doc["transform"]["matrix"], dtype=float)
    d = source.shape[1]
    components = target - (source @ matrix[:d, :d].T + matrix[:d, d])
    order = np.argsort(-np.nan_to_num(residuals, nan=np.inf), kind="stable")
    axes = "xyz"[:d]
    header = (
        "<tr><th>#</th><th>row</th>"
        + ("<th>id</th>" if ids is not None else "")
        + "".join(f"<th>d{a}</th>" for a in axes)
        + "<th>residual</th><th>inlier</th></tr>"
    )
    lines = []
    for rank, i in enumerate(order[:_PAIR_ROWS], start=1):
        inlier = True if inliers is None else bool(inliers[i])
        lines.append(
            f"<tr class='{'inlier' if inlier else 'outlier'}'><td class='num'>{rank}</td><td class='num'>{int(i)}</td>"
            + (f"<td>{escape(str(ids[i]))}</td>" if ids is not None else "")
            + "".join(f"<td class='num mono'>{float(c):.6g}</td>" for c in components[i])
            + f"<td class='num mono'>{float(residuals[i]):.6g}</td>"
            + f"<td>{'inlier' if inlier else '<b>outlier</b>'}</td></tr>"
        )
    more = (
        f"<p class='note'>The {len(order) - _PAIR_ROWS} smallest residuals are not listed (--residuals-out writes "
        "every pair).</p>"
        if len(order) > _PAIR_ROWS
        else ""
    )
    note = (
        "<p class='note'>Components of target − T(source) per pair, in data units, largest residual first; "
        "row is the pair's 0-based index in the input (as in --residuals-out).</p>"
    )
    return f"<h2>Pairs, worst first</h2>{note}<div class='scroll'><table>{header}{''.join(lines)}</table></div>{more}"


def result_report(
    doc: dict[str, Any],
    source: np.ndarray | None,
    target: np.ndarray | None,
    residuals: np.ndarray | None,
    title: str,
    *,
    inliers: np.ndarray | None = None,
    ids: Sequence[str] | None = None,
) -> str:
    """The page for one alignment or check: the numbers, the matrix, views before and after (one coloured
    by residual), the residual histogram, ICP's convergence and, for matched pairs, a table of every pair."""
    unit = "data units"
    status = str(doc.get("status"))
    parts = [f"<h1>{escape(title)} <span class='status {escape(status)}'>{escape(status)}</span></h1>"]
    parts.append(_rows(_numbers(doc)))
    if doc.get("uncertainty"):
        from .survey_section import survey_section

        parts.append(survey_section(doc))
    t = doc.get("transform") or {}
    parts.append("<h2>Transform</h2>")
    parts.append(_matrix(t.get("matrix", []), "matrix, source → target (row-major, full precision)"))
    if t.get("inverse"):
        parts.append(_matrix(t["inverse"], "inverse, target → source"))
    has_points = source is not None and target is not None and source.ndim == 2 and source.shape[1] in (2, 3)
    if has_points and t.get("matrix"):
        assert source is not None and target is not None
        parts.append(_views(doc, source, target, residuals, unit))
    parts.append("<h2>Residuals</h2><div class='views'>")
    if residuals is not None:
        threshold = (doc.get("inliers") or {}).get("threshold")
        parts.append(histogram(residuals, "residual distances", f"residual ({unit})", threshold=threshold))
    icp = doc.get("icp")
    if icp:
        parts.append(_icp_chart(icp, unit))
    parts.append("</div>")
    paired = doc.get("pairing") in ("pairs", "index", "id")
    if paired and has_points and residuals is not None and t.get("matrix"):
        assert source is not None and target is not None
        if source.shape == target.shape and residuals.shape[0] == source.shape[0]:
            parts.append(_pair_table(doc, source, target, residuals, inliers, ids))
    parts.append(
        "<h2>Result document</h2><details><summary>the JSON written by --json and -t result.json</summary><pre>"
        + escape(json.dumps(doc, indent=2)[:200_000])
        + "</pre></details>"
    )
    return _html(title, "".join(parts))


def _link(path: str, base: str | None) -> str:
    """A link to ``path``, relative to the report's folder ``base`` when there is one."""
    href = os.path.relpath(path, base) if base else path
    href = href.replace(os.sep, "/")
    return f"<a href='{escape(href, quote=True)}'>{escape(os.path.basename(path))}</a>"


_ROW_OUTPUTS = ("transform_out", "output", "residuals_out")
_ROW_INPUTS = ("pairs", "source", "target")


def batch_report(
    rows: list[dict[str, Any]],
    title: str,
    *,
    manifest: Sequence[Any] | None = None,
    manifest_folder: str | None = None,
    report_folder: str | None = None,
) -> str:
    """The page for a batch: one table row per manifest row with its status, key numbers, time, inputs,
    links to the files it wrote, and its whole result document a click away.

    ``manifest`` (the rows read from it, with ``index`` and ``values``) and ``manifest_folder`` give each
    row's files; links are relative to ``report_folder``."""
    counts: dict[str, int] = {}
    for row in rows:
        counts[row["status"]] = counts.get(row["status"], 0) + 1
    values = {getattr(m, "index", None): dict(getattr(m, "values", {}) or {}) for m in manifest or []}
    columns = ("row", "name", "status", "rmse", "inliers", "rotation (°)", "time (s)", "inputs", "outputs", "message")
    header = "<tr>" + "".join(f"<th>{c}</th>" for c in columns) + "</tr>"
    lines = []
    for row in rows:
        doc = row.get("result") or {}
        res, inl, t = doc.get("residuals") or {}, doc.get("inliers") or {}, doc.get("transform") or {}
        message = (doc.get("error") or {}).get("message", "") or "; ".join(
            f"{g['name']} {short(g.get('value'))} (limit {short(g.get('limit'))})"
            for g in doc.get("gates", [])
            if not g.get("passed")
        )
        given = values.get(row.get("row"), {})

        def resolve(text: Any) -> str:
            text = os.path.expanduser(str(text).strip())
            return text if os.path.isabs(text) or manifest_folder is None else os.path.join(manifest_folder, text)

        inputs = [str(i.get("path")) for i in doc.get("inputs", [])] or [
            resolve(given[k]) for k in _ROW_INPUTS if given.get(k) not in (None, "")
        ]
        written = [resolve(given[k]) for k in _ROW_OUTPUTS if given.get(k) not in (None, "")]
        if doc.get("outputs"):
            written = [str(p) for p in doc["outputs"]]
        links = [_link(p, report_folder) for p in written if row["status"] != "error" and os.path.exists(p)]
        ratio = inl.get("ratio")
        timing = (doc.get("timing_s") or {}).get("total")
        status = str(row["status"])
        lines.append(
            f"<tr><td class='num'>{cell(row.get('row'))}</td><td>{cell(row.get('name'))}</td>"
            f"<td><span class='status {escape(status)}'>{escape(status)}</span></td>"
            f"<td class='num'>{short(res.get('rmse'))}</td>"
            f"<td class='num'>{f'{ratio:.1%}' if isinstance(ratio, float) else '—'}</td>"
            f"<td class='num'>{short(t.get('rotation_angle_deg'))}</td>"
            f"<td class='num'>{f'{timing:.3f}' if isinstance(timing, float) else '—'}</td>"
            f"<td>{'<br>'.join(escape(p) for p in inputs) or '—'}</td>"
            f"<td>{'<br>'.join(links) or '—'}</td>"
            f"<td>{escape(message) or '—'}"
            f"<details><summary>document</summary><pre>{escape(json.dumps(doc, indent=2))}</pre></details></td></tr>"
        )
    summary = " · ".join(f"{escape(k)}: {v}" for k, v in sorted(counts.items()))
    body = (
        f"<h1>{escape(title)}</h1><p>{len(rows)} rows · {summary}</p>"
        f"<div class='scroll'><table>{header}{''.join(lines)}</table></div>"
    )
    return _html(title, body)
