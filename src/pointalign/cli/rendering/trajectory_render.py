"""The human summary of a trajectory alignment on stderr (the JSON document is the machine view)."""

from __future__ import annotations

from typing import Any

from rich.table import Table


def _number(value: float | None) -> str:
    return "null" if value is None else f"{value:.6g}"


def _stats(block: dict[str, Any], unit: str) -> str:
    names = ("rmse", "mean", "median", "std", "min", "max")
    text = "  ".join(f"{k} {_number(block[k])}" for k in names)
    return f"{text}  {unit}".rstrip() + f"  (sse {_number(block['sse'])}, over {block['count']})"


def print_trajectory_summary(result: Any, document: dict[str, Any], verbose: int = 0) -> None:
    block = document["trajectory"]
    table = Table(
        title="pointalign: estimate → ground truth", show_header=False, title_justify="left", box=None, padding=(0, 2)
    )
    table.add_column(style="bold cyan", no_wrap=True)
    table.add_column()
    est, ref = result.estimate, result.groundtruth
    table.add_row("estimate", f"{est.path} ({est.count} poses, {est.format.upper()})")
    table.add_row("ground truth", f"{ref.path} ({ref.count} poses, {ref.format.upper()})")
    a = block["association"]
    if a["method"] == "timestamp":
        how = (
            f"by timestamp within {a['t_max_diff']:g} s, offset {a['t_offset']:g} s; "
            f"largest difference {_number(a['max_time_difference'])} s"
        )
    else:
        how = "by line (KITTI)"
    table.add_row(
        "matched",
        f"{a['matched']} poses {how}; dropped {a['dropped_estimate']} estimate, "
        f"{a['dropped_groundtruth']} ground truth" + _shared(a),
    )
    if result.base.dropped_rows:
        table.add_row("dropped rows", f"{result.base.dropped_rows} (NaN/Inf, --nan drop)")
    al = block["alignment"]
    t = result.transform
    fit = al["model"] + (f" on the first {al['poses_used']} poses" if al["align_first"] else "")
    if al["model"] not in ("none", "origin"):
        fit += f" ({al['poses_used']} poses)"
    table.add_row("alignment", fit)
    table.add_row(
        "transform",
        f"rotation {t.rotation_angle_deg:.6f}°, translation ("
        + ", ".join(f"{v:.9g}" for v in t.translation)
        + ")"
        + (f", scale {t.scale:.9g}" if al["model"] == "similarity" else ""),
    )
    ape = block["ape"]
    table.add_row(f"APE {ape['part']}", _stats(ape, ape["unit"]))
    rpe = block["rpe"]
    label = f"RPE Δ{rpe['delta']:g} {rpe['unit']}"
    table.add_row(f"{label} transl.", _stats(rpe["translation"], "m"))
    table.add_row(f"{label} rot.", _stats(rpe["rotation"], "deg"))
    for warning in result.warnings:
        table.add_row("[yellow]warning[/]", warning)
    if verbose:
        c = result.base.conditioning
        table.add_row("conditioning", f"ratio {c.ratio:.3g}")
    for gate in result.gates:
        verdict = "[green]passed[/]" if gate.passed else "[bold red]FAILED[/]"
        reason = f" ({gate.reason})" if gate.reason else ""
        table.add_row(f"gate {gate.name}", f"{_number(gate.value)} (limit {_number(gate.limit)}) {verdict}{reason}")
    timing = document["timing_s"]
    table.add_row(
        "time", f"read {timing['read']:.3f} s, estimate {timing['estimate']:.3f} s, total {timing['total']:.3f} s"
    )
    from .console import print_renderables  # one line per row off a terminal, as the other summaries

    print_renderables(table)


def _shared(association: dict) -> str:  # type: ignore[type-arg]
    """Pairs that share a pose: kept under evo's association, dropped under one-to-one."""
    if not association["duplicates"]:
        return ""
    done = "dropped (one-to-one)" if association.get("policy") == "one-to-one" else "paired twice, as evo does"
    return f", {association['duplicates']} sharing a pose {done}"
