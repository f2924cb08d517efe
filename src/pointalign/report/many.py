"""The report of a ``register`` run: the pose graph (scans as nodes, edges coloured by residual), a top
view of the merged cloud coloured by scan, and the tables of scans, edges and skipped pairs."""

from __future__ import annotations

import json
from html import escape
from typing import Any

import numpy as np

from ..io.clouds.cloud import Cloud
from .charts import Layer, scatter
from .page import _html
from .page import short as _number
from .svg import _frame

_PALETTE = (
    "#4c78a8",
    "#f58518",
    "#54a24b",
    "#e45756",
    "#72b7b2",
    "#b279a2",
    "#eeca3b",
    "#9d755d",
    "#ff9da6",
    "#bab0ac",
)


def _colour(scan: int) -> str:
    return _PALETTE[scan % len(_PALETTE)]


def _fitness_colour(fitness: float | None) -> str:
    """An edge's ICP fitness: red at the least an edge may have (0.25, --min-overlap's default), through
    yellow, to green at 1."""
    if fitness is None:
        return "#999999"
    r = float(np.clip((fitness - 0.25) / 0.75, 0.0, 1.0))
    red, green = (int(255 * min(1.0, 2 * (1 - r))), int(200 * min(1.0, 2 * r)))
    return f"#{red:02x}{green:02x}30"


def _node_places(doc: dict[str, Any], merged: Cloud | None, width: int, height: int) -> dict[str, tuple[float, float]]:
    """Each posed scan at its centroid in the reference frame, seen along the centroids' least principal
    axis (a turntable's or a walk's plane face on), fitted to the frame; scans without a pose in a column
    on the right, where their refused pairs reach across to the others. Without the merged cloud (or fewer
    than three posed scans), every scan on a circle in scan order."""
    scans = doc["scans"]
    posed = [s for s in scans if s["connected"]]
    places: dict[str, tuple[float, float]] = {}
    right = width - 70
    if merged is not None and merged.count and len(posed) >= 3:
        index = merged.attributes["scan"]
        centres = np.array([merged.points[index == s["index"]].mean(axis=0) for s in posed])
        centred = centres - centres.mean(axis=0)
        axes = np.linalg.svd(centred, full_matrices=False)[2][:2]  # the plane the centroids spread most in
        flat = centred @ axes.T
        span = np.maximum(flat.max(axis=0) - flat.min(axis=0), 1e-12)
        box = (right - 90 - 40, height - 110)
        scale = min(box[0] / span[0], box[1] / span[1])
        middle = (flat.max(axis=0) + flat.min(axis=0)) / 2
        for s, (x, y) in zip(posed, flat - middle, strict=True):
            places[s["name"]] = (40 + box[0] / 2 + scale * x, 40 + box[1] / 2 - scale * y)
        others = [s for s in scans if not s["connected"]]
        for k, s in enumerate(others):
            places[s["name"]] = (right, 50 + (height - 120) * (k + 0.5) / max(len(others), 1))
        return places
    cx, cy, radius = width / 2, height / 2 + 8, min(width, height) / 2 - 60
    for k, s in enumerate(scans):
        a = -np.pi / 2 + 2 * np.pi * k / max(len(scans), 1)
        places[s["name"]] = (cx + radius * np.cos(a), cy + radius * np.sin(a))
    return places


def _graph_svg(doc: dict[str, Any], merged: Cloud | None = None, width: int = 620, height: int = 460) -> str:
    """The pose graph: scans placed by their poses; an edge's colour is its ICP fitness, tree edges
    thicker, pruned edges dotted grey; the pairs registered and refused (no edge) dashed, with their
    reason as the tooltip, so a scan left out shows every pair that was tried for it."""
    xy = _node_places(doc, merged, width, height)
    body = []

    def line(a: str, b: str, style: str, tip: str) -> None:
        (x1, y1), (x2, y2) = xy[a], xy[b]
        body.append(
            f'<line x1="{x1:.1f}" y1="{y1:.1f}" x2="{x2:.1f}" y2="{y2:.1f}" {style}><title>{escape(tip)}</title></line>'
        )

    for pair in doc["skipped"]:
        if pair["kind"] == "no_predicted_overlap":  # never registered: the poses ruled it out
            continue
        tip = f"{pair['source']} → {pair['target']}: refused ({pair['kind']}): {pair['reason']}"
        line(
            pair["source"],
            pair["target"],
            'stroke="#c0504d" stroke-dasharray="5,4" stroke-width="1" opacity="0.6"',
            tip,
        )
    for edge in doc["edges"]:
        if edge["pruned"]:
            style = 'stroke="#aaaaaa" stroke-dasharray="1,3" stroke-width="1.6"'
        else:
            w = 3.2 if edge["kind"] == "tree" else 1.6
            style = f'stroke="{_fitness_colour(edge["fitness"])}" stroke-width="{w}"'
        tip = f"{edge['source']} → {edge['target']} ({edge['kind']}): fitness {_number(edge['fitness'])}"
        tip += f", residual {_number(edge['residual']['displacement'])}"
        if edge["pruned"]:
            tip += f"; pruned: {edge['pruned_reason']}"
        line(edge["source"], edge["target"], style, tip)
    for s in doc["scans"]:
        x, y = xy[s["name"]]
        fill = _colour(s["index"]) if s["connected"] else "#ffffff"
        body.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="9" fill="{fill}" stroke="#333" stroke-width="1.2"/>')
        body.append(
            f'<text x="{x + 12:.1f}" y="{y - 8:.1f}" font-size="11" fill="#222">{escape(s["name"])}'
            f"{'' if s['connected'] else ' (not connected)'}</text>"
        )
    key = (  # short lines: the frame is 620 px wide, and a line past it is cut
        "nodes: scans at their centroids under their poses (white, right: no pose)",
        "edges: ICP fitness, red 0.25 to green 1 · thick: spanning tree",
        "dotted grey: pruned · dashed red: tried and refused (hover: why)",
    )
    body.extend(
        f'<text x="8" y="{height - 50 + 14 * i}" font-size="11" fill="#555">{escape(line)}</text>'
        for i, line in enumerate(key)
    )
    return _frame(width, height, "".join(body), "pose graph")


def _table(columns: tuple[str, ...], rows: list[list[str]]) -> str:
    head = "<tr>" + "".join(f"<th>{escape(c)}</th>" for c in columns) + "</tr>"
    return "<table>" + head + "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows) + "</table>"


def register_report(doc: dict[str, Any], merged: Cloud | None) -> str:
    title = f"pointalign register · {len(doc['scans'])} scans · reference {doc['reference']}"
    parts = [f"<h1>{escape(title)}</h1>", f"<p>{escape(doc['pairs']['rule'])}</p><div class='views'>"]
    parts.append(_graph_svg(doc, merged))
    if merged is not None and merged.count:
        index = merged.attributes["scan"]
        layers = [  # the report's common view: axes in data units, ticks, and a colour key of the scans
            Layer(merged.points[index == s["index"]], _colour(s["index"]), s["name"])
            for s in doc["scans"]
            if s["connected"]
        ]
        parts.append(scatter(layers, (0, 1), "merged cloud · top view (x, y) by scan", width=520, height=420))
        parts.append(scatter(layers, (0, 2), "merged cloud · side view (x, z) by scan", width=520, height=420))
    parts.append("</div><h2>Scans</h2>")
    rows = []
    for s in doc["scans"]:
        pose = s["pose"]
        if pose is None:
            rows.append([escape(s["name"]), str(s["points"]), "<b>not connected</b>", "", ""])
            continue
        m = np.array(pose)
        angle = float(np.degrees(np.arccos(np.clip((np.trace(m[:3, :3]) - 1) / 2, -1, 1))))
        rows.append(
            [
                f"<span style='color:{_colour(s['index'])}'>■</span> {escape(s['name'])}",
                str(s["points"]),
                "fixed" if s["fixed"] else "posed",
                f"{angle:.3f}",
                ", ".join(f"{v:.5g}" for v in m[:3, 3]),
            ]
        )
    parts.append(_table(("scan", "points", "pose", "rotation (deg)", "translation"), rows))
    parts.append("<h2>Edges</h2>")
    rows = [
        [
            escape(e["source"]),
            escape(e["target"]),
            e["kind"],
            _number(e["fitness"]),
            _number(e["rmse"]),
            _number(e["residual"]["displacement"]),
            _number(e["residual"]["rotation_deg"]),
            escape(e["pruned_reason"] or ""),
        ]
        for e in doc["edges"]
    ]
    columns = ("source", "target", "kind", "fitness", "rmse", "residual", "residual (deg)", "pruned")
    parts.append(_table(columns, rows))
    if doc["skipped"]:
        parts.append("<h2>Skipped pairs (no edge)</h2>")
        rows = [
            [escape(s["source"]), escape(s["target"]), escape(s["kind"] or ""), escape(s["reason"] or "")]
            for s in doc["skipped"]
        ]
        parts.append(_table(("source", "target", "kind", "reason"), rows))
    parts.append("<h2>Result document</h2><pre>" + escape(json.dumps(doc, indent=2)[:200_000]) + "</pre>")
    return _html(title, "".join(parts))
