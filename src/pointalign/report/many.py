"""The report of a ``register`` run: the pose graph (scans as nodes, edges coloured by residual), a top
view of the merged cloud coloured by scan, and the tables of scans, edges and skipped pairs."""

from __future__ import annotations

import json
from html import escape
from typing import Any

import numpy as np

from ..io.clouds.cloud import Cloud
from .page import _html
from .page import short as _number
from .svg import _frame, scatter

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


def _residual_colour(ratio: float | None) -> str:
    """Green at no residual, through yellow, to red at the pruning limit (a ratio of 1) and past it."""
    if ratio is None:
        return "#999999"
    r = float(np.clip(ratio, 0.0, 1.0))
    red, green = (int(255 * min(1.0, 2 * r)), int(200 * min(1.0, 2 * (1 - r))))
    return f"#{red:02x}{green:02x}30"


def _graph_svg(doc: dict[str, Any], width: int = 520, height: int = 420) -> str:
    """Nodes on a circle in scan order; an edge's colour is its residual displacement relative to the
    pruning limit (2 ICP distances), pruned edges dashed grey, tree edges thicker."""
    from ..pipeline.many_scans.pose_graph import AGREEMENT

    scans = doc["scans"]
    n = len(scans)
    cx, cy, radius = width / 2, height / 2 + 8, min(width, height) / 2 - 60
    angle = -np.pi / 2 + 2 * np.pi * np.arange(n) / max(n, 1)
    xy = {s["name"]: (cx + radius * np.cos(a), cy + radius * np.sin(a)) for s, a in zip(scans, angle, strict=True)}
    body = []
    for edge in doc["edges"]:
        (x1, y1), (x2, y2) = xy[edge["source"]], xy[edge["target"]]
        shown = edge["residual"]["displacement"]
        limit = (edge["icp_distance"] or 0.0) * AGREEMENT
        ratio = shown / limit if shown is not None and limit > 0 else None
        if edge["pruned"]:
            style = 'stroke="#aaaaaa" stroke-dasharray="5,4" stroke-width="1.2"'
        else:
            w = 3.2 if edge["kind"] == "tree" else 1.6
            style = f'stroke="{_residual_colour(ratio)}" stroke-width="{w}"'
        tip = f"{edge['source']} → {edge['target']} ({edge['kind']}): residual {_number(shown)}"
        body.append(
            f'<line x1="{x1:.1f}" y1="{y1:.1f}" x2="{x2:.1f}" y2="{y2:.1f}" {style}><title>{escape(tip)}</title></line>'
        )
    for i, s in enumerate(scans):
        x, y = xy[s["name"]]
        fill = _colour(s["index"]) if s["connected"] else "#ffffff"
        body.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="9" fill="{fill}" stroke="#333" stroke-width="1.2"/>')
        dx = 14 if np.cos(angle[i]) >= 0 else -14
        anchor = "start" if dx > 0 else "end"
        body.append(
            f'<text x="{x + dx:.1f}" y="{y + 4:.1f}" font-size="11" text-anchor="{anchor}" fill="#222">'
            f"{escape(s['name'])}</text>"
        )
    body.append(
        f'<text x="8" y="{height - 22}" font-size="11" fill="#555">colour: residual displacement, green 0 to red '
        "at the pruning limit (2 ICP distances)</text>"
        f'<text x="8" y="{height - 8}" font-size="11" fill="#555">thick: spanning tree · dashed: pruned · '
        "white node: not connected</text>"
    )
    return _frame(width, height, "".join(body), "pose graph")


def _table(columns: tuple[str, ...], rows: list[list[str]]) -> str:
    head = "<tr>" + "".join(f"<th>{escape(c)}</th>" for c in columns) + "</tr>"
    return "<table>" + head + "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows) + "</table>"


def register_report(doc: dict[str, Any], merged: Cloud | None) -> str:
    title = f"pointalign register · {len(doc['scans'])} scans · reference {doc['reference']}"
    parts = [f"<h1>{escape(title)}</h1>", f"<p>{escape(doc['pairs']['rule'])}</p><div class='views'>"]
    parts.append(_graph_svg(doc))
    if merged is not None and merged.count:
        index = merged.attributes["scan"]
        layers = [
            (merged.points[index == s["index"]], _colour(s["index"]), s["name"]) for s in doc["scans"] if s["connected"]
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
