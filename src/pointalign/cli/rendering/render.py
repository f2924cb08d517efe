"""The human summary on stderr: one rich table per result (the JSON document is the machine view)."""

from __future__ import annotations

from typing import Any

from rich.markup import escape
from rich.table import Table

from ...pipeline.result import AlignResult


def _number(value: float | None) -> str:
    return "null" if value is None else f"{value:.6g}"


def _matrix_text(rows: list[list[float]]) -> str:
    """The matrix, each column right-aligned to its own width, indented under the labels: a row of a
    UTM transform is under 80 columns, and it is printed as one line however narrow the terminal."""
    cells = [[f"{v:.12g}" for v in row] for row in rows]
    widths = [max(len(row[k]) for row in cells) for k in range(len(cells[0]))]
    return "\n".join("    " + "  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)) for row in cells)


def _out_of_core(detail: dict[str, Any]) -> str:
    parts = []
    for side in ("source", "target"):
        kept = detail[side]
        how = {"all": "all", "grid": f"grid of {_number(kept['reading_voxel'] or 0.0)}", "copc_levels": "COPC levels"}
        parts.append(f"{side} {kept['kept']} of {kept['points']} ({how.get(kept['kept_as'], kept['kept_as'])})")
    return f"{'; '.join(parts)}; chunks of {detail['chunk_points']}; residuals against {detail['residuals_against']}"


def print_summary(result: AlignResult, document: dict[str, Any], verbose: int = 0) -> None:
    # Not a terminal (a log, CI): rich would assume 80 columns and fold the matrix.
    t = result.transform
    table = Table(
        title="pointalign: source → target", show_header=False, title_justify="left", box=None, padding=(0, 2)
    )
    table.add_column(style="bold cyan", no_wrap=True)
    table.add_column()
    inputs = escape(", ".join(f"{i.path} ({i.points} {i.format})" for i in result.inputs))  # paths are not markup
    table.add_row("inputs", inputs)
    pairing = result.pairing
    detail = result.pairing_detail
    if result.pairing == "id":
        pairing += (
            f" (matched {detail['matched']}; unmatched {detail['unmatched_source']} source, "
            f"{detail['unmatched_target']} target)"
        )
    elif "voxel" in detail:
        pairing += f" (voxel {_number(detail['voxel'])}, point spacing {_number(detail['spacing'])}"
        if "matches" in detail:
            pairing += f"; {detail['matches']} {detail['matching']} FPFH matches, {detail['match_inliers']} consistent"
        pairing += ")"
    table.add_row("pairing", pairing)
    if result.pairing_rule is not None:
        from ...pipeline.pairs.pairing import PAIRING_RULES

        table.add_row("pairing rule", f"{result.pairing_rule}: {PAIRING_RULES[result.pairing_rule]}")
    if result.dropped_rows:
        table.add_row("dropped rows", f"{result.dropped_rows} (NaN/Inf or empty, --nan drop)")
    if "out_of_core" in detail:  # pipeline.out_of_core.registration: what the registration held of each cloud
        table.add_row("out of core", _out_of_core(detail["out_of_core"]))
    table.add_row("model", f"{result.model}, {result.dimension}-D, method {result.method}")
    head, table = table, _continued(table)  # the matrix goes between the two halves, unfolded
    axis = t.rotation_axis
    rotation = f"{t.rotation_angle_deg:.6f}°"
    if axis is not None:
        rotation += f" about ({', '.join(f'{a:.4f}' for a in axis)})"
    table.add_row("rotation", rotation)
    table.add_row("translation", "(" + ", ".join(f"{v:.12g}" for v in t.translation) + ")")
    if result.model == "similarity":
        table.add_row("scale", f"{t.scale:.9g}")
    s = result.stats
    what = "inlier points" if result.icp is not None or result.pairing == "features" else "pairs"
    if result.method == "phase":  # two images: correlated whole, there are no points to measure
        detail = result.pairing_detail
        table.add_row(
            "phase correlation",
            f"pulse {detail['phase_peak']:.4f} (chance reaches {detail['phase_chance_peak']:.4f}); "
            "images have no points, so no residual statistics",
        )
    elif s.count == 0:
        table.add_row("residuals", "no overlap: no inlier points, so no residual statistics")
    else:
        table.add_row(
            "residuals",
            f"rmse {_number(s.rmse)}  mean {_number(s.mean)}  median {_number(s.median)}  "
            f"p95 {_number(s.p95)}  max {_number(s.max)}  "
            f"(over {s.count} {what})",
        )
    inl = document["inliers"]
    if inl["threshold"] is not None:
        table.add_row(
            "inliers", f"{inl['count']} of {inl['total']} ({inl['ratio']:.1%}) within {_number(inl['threshold'])}"
        )
    if result.ransac is not None:
        r = result.ransac
        table.add_row(
            "ransac",
            f"{r.iterations} samples, stopped by {r.stopped}, threshold {_number(r.threshold)}, "
            f"confidence {r.confidence}, seed {r.seed}",
        )
    if result.icp is not None:
        icp = result.icp
        state = "converged" if icp.converged else "[bold yellow]NOT converged[/]"
        table.add_row(
            "icp",
            f"point-to-{icp.method}, {icp.iterations} iterations, {state}; fitness {icp.fitness:.3f}, "
            f"inlier rmse {_number(icp.rmse)} within {_number(icp.max_distance)}",
        )
    if result.verification is not None:
        table.add_row("verification", verification_text(document["verification"]))
    for warning in result.warnings:
        table.add_row("[yellow]warning[/]", escape(warning))
    c = result.conditioning
    condition = f"ratio {c.ratio:.3g}"
    if verbose:
        condition += "  source σ " + ", ".join(_number(v) for v in c.source_singular_values)
        condition += "  target σ " + ", ".join(_number(v) for v in c.target_singular_values)
    table.add_row("conditioning", condition)
    for gate in result.gates:
        verdict = "[green]passed[/]" if gate.passed else "[bold red]FAILED[/]"
        reason = escape(f" ({gate.reason})") if gate.reason else ""
        table.add_row(f"gate {gate.name}", f"{_number(gate.value)} (limit {_number(gate.limit)}) {verdict}{reason}")
    timing = result.timing
    table.add_row(
        "time", f"read {timing['read']:.3f} s, estimate {timing['estimate']:.3f} s, total {timing['total']:.3f} s"
    )
    from rich.text import Text

    from .console import print_renderables

    _align_labels(head, table)
    label = Text("  ") + Text("matrix (source → target)", style="bold cyan")
    matrix = label + Text("\n" + _matrix_text(t.matrix.tolist()))
    print_renderables(head, matrix, table, soft_wrap=(False, True, False))


def _continued(table: Table) -> Table:
    """A second table laid out as ``table`` (no title), for the rows after the matrix."""
    rest = Table(show_header=False, box=None, padding=(0, 2))
    rest.add_column(style="bold cyan", no_wrap=True)
    rest.add_column()
    return rest


def _align_labels(*tables: Table) -> None:
    """One width for the label column of every table, so that the halves line up."""
    from rich.text import Text

    width = max((Text.from_markup(str(cell)).cell_len for t in tables for cell in t.columns[0].cells), default=0)
    for t in tables:
        t.columns[0].min_width = width


def verification_text(block: dict[str, Any]) -> str:
    """The verdict and each measured signal against its threshold, one line."""
    verdict = block["verdict"]
    colour = "green" if verdict == "confident" else "bold red"
    parts = [
        f"{name} {signal['value']:.3g}{'' if signal['passed'] else ' [red]FAILED[/]'}"
        for name, signal in block["signals"].items()
        if signal["value"] is not None
    ]
    return f"[{colour}]{verdict}[/]: " + ", ".join(parts)


def print_check_summary(document: dict[str, Any]) -> None:
    table = Table(title="pointalign check", show_header=False, title_justify="left", box=None, padding=(0, 2))
    table.add_column(style="bold cyan", no_wrap=True)
    table.add_column()
    table.add_row("inputs", escape(", ".join(f"{i['path']} ({i['points']} {i['format']})" for i in document["inputs"])))
    t = document["transform"]
    table.add_row(
        "transform",
        f"rotation {t['rotation_angle_deg']:.6f}°, translation "
        + "("
        + ", ".join(f"{v:.12g}" for v in t["translation"])
        + ")",
    )
    r, inl = document["residuals"], document["inliers"]
    if r["count"] == 0:
        table.add_row("residuals", "no overlap: no source point lies within the inlier distance")
    else:
        to = "the mesh's surface (cloud-to-mesh)" if document.get("measured_to") == "surface" else "the nearest points"
        table.add_row(
            "residuals",
            f"rmse {_number(r['rmse'])}  median {_number(r['median'])}  p95 {_number(r['p95'])}  "
            f"max {_number(r['max'])}  (over {r['count']} inlier points, to {to})",
        )
    table.add_row(
        "fitness",
        f"{inl['count']} of {inl['total']} source points ({inl['ratio']:.1%}) within {_number(inl['threshold'])}",
    )
    for warning in document.get("warnings", []):
        table.add_row("[yellow]warning[/]", escape(warning))
    if document.get("verification") is not None:
        table.add_row("verification", verification_text(document["verification"]))
    for gate in document["gates"]:
        verdict = "[green]passed[/]" if gate["passed"] else "[bold red]FAILED[/]"
        reason = escape(f" ({gate['reason']})") if gate.get("reason") else ""
        table.add_row(
            f"gate {gate['name']}", f"{_number(gate['value'])} (limit {_number(gate['limit'])}) {verdict}{reason}"
        )
    from .console import print_renderables

    print_renderables(table)
