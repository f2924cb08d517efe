"""The report page of a trajectory alignment: top views before and after, APE and RPE over time, the numbers."""

from __future__ import annotations

import json
from html import escape
from typing import Any

import numpy as np

from .charts import Layer, Series, line_chart, scatter
from .page import _MOVED, _SOURCE, _TARGET, _html, _matrix, _numbers, _rows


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
    status = str(document.get("status"))
    parts = [f"<h1>{escape(title)} <span class='status {escape(status)}'>{escape(status)}</span></h1>"]
    rpe = block["rpe"]
    rows = [
        ("formats", f"estimate {escape(est.format)} · ground truth {escape(ref.format)}"),
        (
            "association",
            f"{escape(a['method'])}: {a['matched']} matched, {a['dropped_estimate']} estimate and "
            f"{a['dropped_groundtruth']} ground-truth poses dropped, {a['duplicates']} duplicates",
        ),
        ("alignment", escape(_alignment(block["alignment"]))),
        _stat_rows(f"APE {block['ape']['part']}", block["ape"]),
        _stat_rows(f"RPE translation (Δ {rpe['delta']} {rpe['unit']})", rpe["translation"]),
        _stat_rows(f"RPE rotation (Δ {rpe['delta']} {rpe['unit']})", rpe["rotation"]),
    ]
    parts.append("<h2>Trajectory</h2>" + _rows(rows))
    parts.append("<h2>Alignment</h2>" + _rows(_numbers(document)))
    t = document.get("transform") or {}
    parts.append(_matrix(t.get("matrix", []), "matrix, estimate → ground truth (row-major, full precision)"))
    first, second = result.association.first, result.association.second
    parts.append("<h2>Top view (x, y)</h2><div class='views'>")
    truth = Layer(ref.positions, _TARGET, "ground truth")
    parts.append(scatter([truth, Layer(est.positions, _SOURCE, "estimate")], (0, 1), "before alignment"))
    parts.append(scatter([truth, Layer(result.aligned_positions, _MOVED, "aligned estimate")], (0, 1), "after"))
    parts.append("</div><h2>Error over time</h2><div class='views'>")
    if ref.timestamps is not None and first.size:
        when = ref.timestamps[first] - ref.timestamps[first[0]]
        x_label = "time since the first matched pose (s)"
    else:
        when = np.arange(first.size, dtype=float)
        x_label = "pose (KITTI line)"
    unit = block["ape"]["unit"] or "—"
    parts.append(
        line_chart(
            [Series(when.tolist(), result.ape.tolist(), "#e45756", f"APE {block['ape']['part']}")],
            "APE per matched pose",
            x_label,
            unit,
        )
    )
    if result.rpe_pairs.shape[0]:
        from ..core.trajectory_metrics import rpe_part_errors

        p, r = result.aligned_positions[second], result.aligned_rotations[second]
        errors = rpe_part_errors(ref.rotations[first], ref.positions[first], r, p, result.rpe_pairs)
        x = when[result.rpe_pairs[:, 1]].tolist()
        parts.append(
            line_chart(
                [
                    Series(x, errors["translation"].tolist(), "#4c78a8", "RPE translation (m)"),
                    Series(x, errors["rotation"].tolist(), "#f58518", "RPE rotation (deg)", axis="right"),
                ],
                f"RPE per pose pair (Δ {rpe['delta']} {rpe['unit']})",
                x_label,
                "m",
                right_label="deg",
            )
        )
    parts.append("</div>")
    parts.append("<h2>Result document</h2><pre>" + escape(json.dumps(document, indent=2)[:200_000]) + "</pre>")
    return _html(title, "".join(parts))
