"""The report page of a trajectory alignment: top views before and after, APE and RPE over time, the numbers."""

from __future__ import annotations

import json
from html import escape
from typing import Any

import numpy as np

from .charts import Layer, Series, line_chart, scatter, viridis
from .page import _MOVED, _SOURCE, _TARGET, _html, _matrix, _numbers, _rows

# Consecutive matched poses further apart in time than this many times the median step are a gap (a tracking
# loss, a dropped bag): the error line is broken there, not drawn across it.
GAP_STEPS = 5.0


def _stat_rows(name: str, block: dict[str, Any], counted: str = "poses") -> tuple[str, str]:
    keys = ("rmse", "mean", "median", "std", "min", "max", "sse")
    cells = " · ".join(f"{k} {'–' if block[k] is None else f'{block[k]:.6g}'}" for k in keys)
    return name, f"{cells} {escape(block.get('unit') or '')} (over {block['count']} {counted})"


def _with_gaps(when: np.ndarray, values: np.ndarray) -> tuple[list[float], list[float]]:
    """(x, y) with a NaN between two poses a gap apart, so that the chart breaks its line there."""
    if when.size < 3:
        return when.tolist(), values.tolist()
    steps = np.diff(when)
    typical = float(np.median(steps))
    gaps = np.flatnonzero(steps > GAP_STEPS * typical) if typical > 0 else np.zeros(0, dtype=int)
    x, y = when.astype(float), values.astype(float)
    x, y = np.insert(x, gaps + 1, x[gaps]), np.insert(y, gaps + 1, np.nan)
    return x.tolist(), y.tolist()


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
        _stat_rows(f"RPE translation (Δ {rpe['delta']} {rpe['unit']})", rpe["translation"], "pose pairs"),
        _stat_rows(f"RPE rotation (Δ {rpe['delta']} {rpe['unit']})", rpe["rotation"], "pose pairs"),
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
    parts.append(_coloured_by_error(result, truth, block["ape"]))
    parts.append("</div><h2>Error over time</h2><div class='views'>")
    if ref.timestamps is not None and first.size:
        when = ref.timestamps[first] - ref.timestamps[first[0]]
        x_label = "time since the first matched pose (s)"
    else:
        when = np.arange(first.size, dtype=float)
        x_label = "pose (KITTI line)"
    unit = block["ape"]["unit"] or "—"
    ape = block["ape"]
    shown_x, shown_y = _with_gaps(np.asarray(when, dtype=float), np.asarray(result.ape, dtype=float))
    levels = [(ape[k], c, k) for k, c in (("rmse", "#222222"), ("mean", "#54a24b"), ("median", "#b279a2"))]
    band = None
    if ape["mean"] is not None and ape["std"] is not None:
        band = (ape["mean"] - ape["std"], ape["mean"] + ape["std"], "#54a24b", "mean ± std")
    parts.append(
        line_chart(
            [Series(shown_x, shown_y, "#e45756", f"APE {ape['part']}")],
            "APE per matched pose (as evo_ape plots it)",
            x_label,
            unit,
            levels=[level for level in levels if level[0] is not None],
            band=band,
        )
    )
    if result.rpe_pairs.shape[0]:
        from ..core.trajectories.trajectory_metrics import rpe_part_errors

        p, r = result.aligned_positions[second], result.aligned_rotations[second]
        errors = rpe_part_errors(ref.rotations[first], ref.positions[first], r, p, result.rpe_pairs)
        at = np.asarray(when[result.rpe_pairs[:, 1]], dtype=float)
        x, moved = _with_gaps(at, errors["translation"])
        _, turned = _with_gaps(at, errors["rotation"])
        parts.append(
            line_chart(
                [
                    Series(x, moved, "#4c78a8", "RPE translation (m)"),
                    Series(x, turned, "#f58518", "RPE rotation (deg)", axis="right"),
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


def _coloured_by_error(result: Any, truth: Layer, ape: dict[str, Any]) -> str:
    """The aligned estimate's matched poses coloured by their APE, over the ground truth (evo's
    ``--plot_colormap_max``-style view)."""
    errors = np.asarray(result.ape, dtype=float)
    if not errors.size:
        return ""
    positions = result.aligned_positions[result.association.second]
    low, high = float(errors.min()), float(errors.max())
    colours = viridis((errors - low) / (high - low) if high > low else np.zeros_like(errors))
    layer = Layer(positions, "#440154", "aligned estimate, by APE", colours=colours, opacity=0.9)
    faint = Layer(truth.points, truth.colour, truth.label, opacity=0.25)
    key = (low, high, f"APE ({ape['unit'] or '—'})")
    return scatter([faint, layer], (0, 1), "aligned, coloured by APE", colour_bar=key)
