"""The tables of benchmarks/bench_verification.py: right and wrong poses side by side, per signal and for the
verdict's rule (pipeline/verify/verification.py's ``SIGNAL_RULES`` and ``pose_margin``)."""

from __future__ import annotations

from collections import Counter

import numpy as np

from pointalign.pipeline.verify.verification import RELATIONAL, SIGNAL_RULES, pose_margin


def _spread(values: list[float]) -> str:
    if not values:
        return "- | - | - | - | -"
    q = np.percentile(values, [0, 5, 50, 95, 100])
    return " | ".join(f"{v:.3g}" for v in q)


def _labelled(rows: list[dict]) -> tuple[list[dict], list[dict]]:
    kept = [r for r in rows if r["group"] != "symmetric"]
    return [r for r in kept if r["label"] == "right"], [r for r in kept if r["label"] == "wrong"]


def print_tables(rows: list[dict]) -> None:
    right, wrong = _labelled(rows)
    between = Counter(r["group"] for r in rows if r["label"] == "between" and r["group"] != "symmetric")
    cases = len({r["case"] for r in rows})
    print(
        f"{len(rows)} poses of {cases} cases: {len(right)} right (<= 2 deg and 2 voxels), {len(wrong)} wrong "
        f"(> 10 deg or 5 voxels), {sum(between.values())} between (left out), "
        f"{sum(r['group'] == 'symmetric' for r in rows)} on the symmetric scenes (apart)\n"
    )
    print(
        "| signal | right: min | 5 % | median | 95 % | max | wrong: min | 5 % | median | 95 % | max | threshold "
        "| smallest margin, right side | wrong poses it refuses |"
    )
    print("|" + "---|" * 14)
    for name, (threshold, larger_is_better, _) in SIGNAL_RULES.items():
        if name in RELATIONAL:
            continue
        r = [row["signals"][name] for row in right if row["signals"].get(name) is not None]
        w = [row["signals"][name] for row in wrong if row["signals"].get(name) is not None]
        sign = 1.0 if larger_is_better else -1.0
        margin = min((sign * (v - threshold) for v in r), default=float("nan"))
        refused = sum(sign * (v - threshold) < 0 for v in w)
        print(f"| {name} | {_spread(r)} | {_spread(w)} | {threshold:g} | {margin:+.3g} | {refused} of {len(w)} |")
    print()
    _verdict_table(right, wrong)
    _worst(right, wrong)
    _symmetric(rows)
    _finals(rows)


def _verdict_table(right: list[dict], wrong: list[dict]) -> None:
    """The rule's margin: for a pose, the smallest normalised margin of its per-pose signals (positive: every
    signal passes). A right pose needs it above 0, a wrong one below."""
    r = [pose_margin(row["signals"]) for row in right]
    w = [pose_margin(row["signals"]) for row in wrong]
    r = [v for v in r if v is not None]
    w = [v for v in w if v is not None]
    print(
        "| verdict rule (pose margin) | right: min | 5 % | median | 95 % | max | wrong: min | 5 % | median | 95 % "
        "| max | threshold | smallest margin, right side | smallest margin, wrong side |"
    )
    print("|" + "---|" * 14)
    print(
        f"| min over signals | {_spread(r)} | {_spread(w)} | 0 | {min(r, default=float('nan')):+.3g} | "
        f"{-max(w, default=float('nan')):+.3g} |\n"
    )
    print(
        f"right poses refused by the rule: {sum(v <= 0 for v in r)} of {len(r)}; wrong poses it passes: "
        f"{sum(v > 0 for v in w)} of {len(w)}\n"
    )


def _worst(right: list[dict], wrong: list[dict]) -> None:
    print("closest to the line (pose margin, weakest signal):")
    for title, rows, key in (("right", right, 1.0), ("wrong", wrong, -1.0)):
        ranked = sorted(rows, key=lambda row: key * (pose_margin(row["signals"]) or 0.0))[:6]
        for row in ranked:
            print(
                f"  {title}: {row['case']} [{row['stage']}] {pose_margin(row['signals']):+.3f} "
                f"{_weakest(row['signals'])} ({row['degrees']:.1f} deg, {row['voxels']:.1f} voxels)"
            )
    print()


def _weakest(signals: dict) -> str:
    from pointalign.pipeline.verify.verification import signal_margins

    margins = signal_margins(signals)
    name = min(margins, key=margins.get) if margins else "-"
    return f"{name} {signals.get(name)}" if margins else "-"


def _symmetric(rows: list[dict]) -> None:
    finals = [r for r in rows if r["group"] == "symmetric" and r["stage"] == "final"]
    if not finals:
        return
    print("symmetric scenes (final poses; refused by the symmetric rival):")
    for row in finals:
        print(f"  {row['case']}: {row['verdict']}, rival fitness ratio {row['signals'].get('symmetric_rival')}")
    print()


def _finals(rows: list[dict]) -> None:
    finals = [r for r in rows if r["stage"] == "final"]
    wrong = [r for r in finals if r["verdict"] == "confident" and (r["label"] == "wrong" or r["refuse"])]
    lost = [r for r in finals if r["verdict"] != "confident" and r["label"] == "right" and not r["refuse"]]
    print(
        f"final poses: {len(finals)}; confident: {sum(r['verdict'] == 'confident' for r in finals)}; confident and "
        f"wrong (or a control to refuse): {len(wrong)} {[r['case'] for r in wrong]}; right but refused: "
        f"{len(lost)} {[r['case'] for r in lost]}"
    )
