"""The tables of benchmarks/bench_verification.py: right and wrong poses side by side, per signal and for the
verdict's rule (pipeline/verify/margins.py's ``SIGNAL_RULES`` and ``pose_margin``)."""

from __future__ import annotations

from collections import Counter

import numpy as np

from pointalign.pipeline.verify.margins import RELATIONAL, SIGNAL_RULES, pose_margin, signal_margins
from pointalign.pipeline.verify.symmetry import (
    BETTER_FITNESS,
    MAX_RESIDUAL_GAP_BETTER,
    MAX_SHARPNESS_GAP,
    MIN_RIVAL_FITNESS,
)
from pointalign.pipeline.verify.verification import MAX_RIVAL


def _spread(values: list[float]) -> str:
    if not values:
        return "- | - | - | - | -"
    q = np.percentile(values, [0, 5, 50, 95, 100])
    return " | ".join(f"{v:.3g}" for v in q)


def _labelled(rows: list[dict]) -> tuple[list[dict], list[dict]]:
    kept = [r for r in rows if r["group"] != "symmetric"]
    return [r for r in kept if r["label"] == "right"], [r for r in kept if r["label"] == "wrong"]


def _backfill(rows: list[dict]) -> None:
    """Signals added after a recording was made, computed from its raw residuals (the same probes)."""
    from pointalign.core.registration.verification_signals import residual_spread

    for row in rows:
        raw = row.get("raw") or {}
        if "residual_spread" not in row["signals"] and raw.get("pair_residuals") is not None:
            row["signals"]["residual_spread"] = residual_spread(raw["pair_residuals"], 1.0)


def print_tables(rows: list[dict]) -> None:
    _backfill(rows)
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
    _best_thresholds(right, wrong)
    _verdict_table(right, wrong)
    _worst(right, wrong)
    _symmetric(rows)
    _finals(rows)


def relational_margin(row: dict) -> float | None:
    """How far the pose is from a tie with a rival (positive: no tie, the pose stands; negative: a rival ties, the
    verdict is ``ambiguous``), in the units of the closest bound: the half-turned rival ties when its fitness ratio
    is >= MIN_RIVAL_FITNESS and its sharpness gap <= MAX_SHARPNESS_GAP (margin: the larger of ln(bound / ratio)
    and the gap's excess over its bound, over the bound), or when it fits more (>= BETTER_FITNESS) with a mean
    residual gap <= MAX_RESIDUAL_GAP_BETTER (the same form); the search's rival at >= MAX_RIVAL (ln(bound / ratio))."""
    margins = []
    if row.get("rival") is not None:
        ratio, gap, mean_gap = (*row["rival"], None)[:3]
        apart = [np.log(MIN_RIVAL_FITNESS / max(ratio, 1e-12))]
        apart.append((gap - MAX_SHARPNESS_GAP) / MAX_SHARPNESS_GAP if gap is not None else np.inf)
        margins.append(max(apart))
        # or it fits more and its points lie about as close (symmetry.py); a recording made before the mean gap
        # holds two values, and was made under the median's rule (within 0.08)
        bound, excess = (MAX_RESIDUAL_GAP_BETTER, mean_gap) if len(row["rival"]) > 2 else (0.08, gap)
        if excess is not None:
            margins.append(max(np.log(BETTER_FITNESS / max(ratio, 1e-12)), (excess - bound) / bound))
    if row["signals"].get("unique_optimum") is not None:
        margins.append(min(np.log(MAX_RIVAL / max(row["signals"]["unique_optimum"], 1e-12)), 10.0))
    return min(margins) if margins else None


def verdict_margin(row: dict) -> float | None:
    """The verdict's margin on a pose: the pose margin (every per-pose signal) and the relational one (no rival
    ties), the smaller; positive: confident."""
    found = [m for m in (pose_margin(row["signals"]), relational_margin(row)) if m is not None]
    return min(found) if found else None


def _best_thresholds(right: list[dict], wrong: list[dict]) -> None:
    """Per signal: the wrong poses that only it refuses (every other signal passes and no rival ties), and the
    threshold that maximises the smallest margin between them and the right poses: the geometric middle of the
    gap between the worst right value and the worst such wrong value (a signal no pose needs keeps its own)."""
    print(
        "| signal | wrong poses only it refuses | worst right | worst of those | threshold now | middle of the gap "
        "| margin now (ln) | margin at the middle (ln) |"
    )
    print("|" + "---|" * 8)
    for name, (threshold, larger_is_better, scale) in SIGNAL_RULES.items():
        if name in RELATIONAL or scale != "ratio":
            continue
        only = []
        for row in wrong:
            margins = signal_margins(row["signals"])
            others = [m for k, m in margins.items() if k != name and k not in RELATIONAL]
            stands = (relational_margin(row) or 1.0) > 0
            if name in margins and margins[name] < 0 and all(m > 0 for m in others) and stands:
                only.append(row["signals"][name])
        values = [row["signals"][name] for row in right if row["signals"].get(name) is not None]
        if not values:
            continue
        worst_right = min(values) if larger_is_better else max(values)
        now = min(signal_margins(row["signals"]).get(name, np.inf) for row in right)
        if only:
            worst_wrong = max(only) if larger_is_better else min(only)
            middle = float(np.sqrt(worst_right * worst_wrong))
            best = abs(float(np.log(worst_right / worst_wrong))) / 2
            print(
                f"| {name} | {len(only)} | {worst_right:.3g} | {worst_wrong:.3g} | {threshold:g} | {middle:.3g} | "
                f"{now:+.3f} | {best:+.3f} |"
            )
        else:
            print(f"| {name} | 0 | {worst_right:.3g} | - | {threshold:g} | - | {now:+.3f} | - |")
    print()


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
        f"right poses refused by the per-pose rule: {sum(v <= 0 for v in r)} of {len(r)}; wrong poses it passes: "
        f"{sum(v > 0 for v in w)} of {len(w)}\n"
    )
    r = [v for v in (verdict_margin(row) for row in right) if v is not None]
    w = [v for v in (verdict_margin(row) for row in wrong) if v is not None]
    print(
        f"| verdict (per-pose and rivals) | {_spread(r)} | {_spread(w)} | 0 | {min(r, default=float('nan')):+.3g} | "
        f"{-max(w, default=float('nan')):+.3g} |\n"
    )
    print(
        f"right poses the verdict refuses: {sum(v <= 0 for v in r)} of {len(r)}; wrong poses it passes: "
        f"{sum(v > 0 for v in w)} of {len(w)}\n"
    )


def _worst(right: list[dict], wrong: list[dict]) -> None:
    print("closest to the line (pose margin, weakest signal):")
    for title, rows, key in (("right", right, 1.0), ("wrong", wrong, -1.0)):
        ranked = sorted(rows, key=lambda row: key * (verdict_margin(row) or 0.0))[:6]
        for row in ranked:
            rival = relational_margin(row)
            rival_text = "-" if rival is None else f"{rival:+.3f}"
            print(
                f"  {title}: {row['case']} [{row['stage']}] verdict {verdict_margin(row):+.3f}, per pose "
                f"{pose_margin(row['signals']):+.3f} ({_weakest(row['signals'])}), rivals {rival_text} "
                f"{row.get('rival')} ({row['degrees']:.1f} deg, {row['voxels']:.1f} voxels)"
            )
    print()


def _weakest(signals: dict) -> str:
    from pointalign.pipeline.verify.margins import signal_margins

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
