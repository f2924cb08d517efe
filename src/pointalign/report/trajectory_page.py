"""The report page of a trajectory alignment: top views before and after, APE and RPE over time, the numbers."""

from __future__ import annotations

import json
from html import escape
from typing import Any

from .page import _MOVED, _SOURCE, _TARGET, _html, _numbers, _rows
from .svg import line_chart, scatter


def _stat_rows(name: str, block: dict[str, Any]) -> tuple[str, str]:
    keys = ("rmse", "mean", "median", "std", "min", "max", "sse")
    cells = " · ".join(f"{k} {'null' if block[k] is None else f'{block[k]:.6g}'}" for k in keys)
    return name, f"{cells} {escape(block.get('unit') or '')} (over {block['count']})"


def _alignment(block: dict[str, Any]) -> str:
    if block["model"] == "none":
        return "none (the estimate as it is)"
    if block["model"] == "origin":
        return "origin: the first estimated pose made equal to the first ground-truth pose"
    return f"{block['model']}, fitted on {block['poses_used']} matched poses" + (
        f" (the first {block['align_first']})" if block["align_first"] else ""
    )


def trajectory_report(document: dict[str, Any], result: Any, title: str) -> str:
    """One self-contained page: what was matched, the top (x, y) views, the errors along the trajectory."""
    block = document["trajectory"]
    a = block["association"]
    est, ref = result.estimate, result.groundtruth
    parts = [f"<h1>{escape(title)}</h1>"]
    rows = [
        ("formats", f"estimate {escape(est.format)} · ground truth {escape(ref.format)}"),
        (
            "association",
            f"{a['method']}: {a['matched']} matched, {a['dropped_estimate']} estimate and "
            f"{a['dropped_groundtruth']} ground-truth poses dropped, {a['duplicates']} duplicates",
        ),
        ("alignment", escape(_alignment(block["alignment"]))),
        _stat_rows(f"APE {block['ape']['part']}", block["ape"]),
        _stat_rows(f"RPE translation (Δ {block['rpe']['delta']} {block['rpe']['unit']})", block["rpe"]["translation"]),
        _stat_rows(f"RPE rotation (Δ {block['rpe']['delta']} {block['rpe']['unit']})", block["rpe"]["rotation"]),
    ]
    parts.append("<h2>Trajectory</h2>" + _rows(rows))
    parts.append("<h2>Alignment</h2>" + _numbers(document))
    first, second = result.association.first, result.association.second
    before = est.positions
    after = result.aligned_positions
    parts.append("<h2>Top view (x, y)</h2><div class='views'>")
    parts.append(scatter([(ref.positions, _TARGET, "ground truth"), (before, _SOURCE, "estimate")], (0, 1), "before"))
    parts.append(
        scatter([(ref.positions, _TARGET, "ground truth"), (after, _MOVED, "aligned estimate")], (0, 1), "after")
    )
    parts.append("</div><h2>Error over time (APE per matched pose, RPE per pose pair)</h2><div class='views'>")
    if ref.timestamps is not None and first.size:
        t = ref.timestamps[first]
        span = f"0–{t[-1] - t[0]:.1f} s"
    else:
        span = f"poses 0–{max(first.size - 1, 0)}"
    unit = block["ape"]["unit"]
    parts.append(line_chart([(result.ape.tolist(), "#e45756", unit)], f"APE {block['ape']['part']}, {span}"))
    if result.rpe_pairs.shape[0]:
        from ..core.trajectory_metrics import rpe_errors

        p, r = result.aligned_positions[second], result.aligned_rotations[second]
        q_pos, q_rot = ref.positions[first], ref.rotations[first]
        values = rpe_errors(q_rot, q_pos, r, p, result.rpe_pairs, "translation")
        parts.append(line_chart([(values.tolist(), "#4c78a8", "m")], f"RPE translation, {span}"))
    parts.append("</div>")
    parts.append("<h2>Result document</h2><pre>" + escape(json.dumps(document, indent=2)[:200_000]) + "</pre>")
    return _html(title, "".join(parts))
