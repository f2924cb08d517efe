"""Low overlap, solved? 10-30 % overlap crops of every real pair with ground truth in ../shared/realdata.

Each pair (the bunny pairs, the dragon pairs, the libpointmatcher rigid pairs, the small_gicp LiDAR pair, the
fast_gicp Velodyne pair) is cut at overlaps of 10, 15, 20, 25 and 30 % (the share of the cropped source within
3 point spacings of the cropped target at the true pose, measured after the crop) by half-spaces across a few
directions: the principal axes of the pair's overlap (the moved source's points within 3 spacings of the
target), the longest one both ways and the second one. Each crop keeps one side of the shared band in each scan,
a plausible partial scan, not a random subsample (tests/negative_controls.overlap_crop does the cut). The crops
are deterministic: the same files on every run.

The CLI runs on each with its defaults (`pointalign align crop_src.ply crop_tgt.ply --json`), and the table
gives, per case: solved (exit 0, confident, within 2 degrees, and the cropped source's points, RMS, within 5 %
of the cropped target's bounding diagonal of where the truth puts them), refused (exit 1), confident wrong
(exit 0 beyond those), and the time; then totals per overlap level.

    python benchmarks/overlap_crops.py [--only NAME] [--overlaps 15,20] [--directions 3] [--keep DIR]
        [--part K/N] [--documents FILE.jsonl]

``--part K/N`` runs every N-th pair from the K-th (runs side by side); ``--documents`` appends each case's
outcome and result document (its verification signals: the calibration of docs/verification.md) as a JSON line.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from common import REPO, pointalign_command

sys.path.insert(0, str(REPO))
from tests import negative_controls as nc
from tests.test_realdata_clouds import BUNNY_PAIRS

REALDATA = nc.REALDATA
OVERLAPS = (0.10, 0.15, 0.20, 0.25, 0.30)
SOLVED_DEG, SOLVED_EXTENT = 2.0, 0.05
DIRECTIONS = ("axis0", "axis0-", "axis1")  # the overlap's longest principal axis both ways, then the second


@dataclass(frozen=True)
class Pair:
    name: str
    source: Path
    target: Path
    truth: np.ndarray


def pairs() -> list[Pair]:
    """Every rigid pair with ground truth (the similarity pair of cases.json is left out: defaults are rigid)."""
    from pointalign.io.transforms import read_transform

    scans = REALDATA / "stanford_bunny_scans"
    found = [Pair(f"{s}_{t}", scans / f"{s}.ply", scans / f"{t}.ply", nc.bunny_truth(s, t)) for s, t in BUNNY_PAIRS]
    for case in json.loads((REALDATA / "cases.json").read_text())["cases"]:
        if case["model"] == "rigid":
            truth = np.array(case["T_target_source"])
            found.append(Pair(case["name"], REALDATA / case["source"], REALDATA / case["target"], truth))
    lidar = REALDATA / "small_gicp"
    truth = read_transform(str(lidar / "T_target_source.txt")).matrix
    found.append(Pair("small_gicp_lidar", lidar / "source.ply", lidar / "target.ply", truth))
    return found


def overlap_axes(source: np.ndarray, target: np.ndarray, truth: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """(principal axes of the pair's overlap, rows longest first; the overlap's centre along the first; the
    overlap's points): the moved source's points within 3 target spacings of the target."""
    from scipy.spatial import cKDTree

    moved = source @ truth[:3, :3].T + truth[:3, 3]
    tree = cKDTree(target)
    spacing = float(np.median(tree.query(target[::20], k=2)[0][:, 1]))
    shared = moved[tree.query(moved, k=1, distance_upper_bound=3.0 * spacing)[0] <= 3.0 * spacing]
    axes = np.linalg.svd(shared - shared.mean(axis=0), full_matrices=False)[2]
    return axes, float(np.median(shared @ axes[0])), shared


def crops(pair: Pair, overlaps: tuple[float, ...], directions: int) -> list[nc.Control]:
    source, target = nc._points(str(pair.source)), nc._points(str(pair.target))
    axes, _, shared = overlap_axes(source, target, pair.truth)
    made = []
    for direction in DIRECTIONS[:directions]:
        axis = {"axis0": axes[0], "axis0-": -axes[0], "axis1": axes[1]}[direction]
        middle = float(np.median(shared @ axis))  # the cut through the middle of the overlap
        for wanted in overlaps:
            made.append(nc.overlap_crop(source, target, pair.truth, wanted, f"{pair.name}_{direction}", axis, middle))
    return made


def judge(code: int, document: dict | None, control: nc.Control) -> tuple[str, float | None, float | None]:
    """(solved | refused | wrong | error, rotation error in degrees, translation error over the crop's extent)."""
    from pointalign.core.geometry.sampling import bounding_diagonal
    from pointalign.core.geometry.transform import Transform, rotation_difference_deg

    if code == 1:
        return "refused", None, None
    if code != 0 or document is None or "transform" not in document:
        return "error", None, None
    found, truth = Transform.from_matrix(document["transform"]["matrix"]), Transform.from_matrix(control.truth)
    rotation = rotation_difference_deg(found, truth)
    # how far the cropped source's points land from where the truth puts them (RMS): unlike the translations'
    # difference, it does not grow with the distance of the data from the origin
    moved = found.apply(control.source) - truth.apply(control.source)
    shift = float(np.sqrt((moved**2).sum(axis=1).mean())) / bounding_diagonal(control.target)
    confident = (document.get("verification") or {}).get("verdict") == "confident"
    solved = confident and rotation <= SOLVED_DEG and shift <= SOLVED_EXTENT
    return ("solved" if solved else "wrong"), rotation, shift


def run(source: Path, target: Path) -> tuple[int, dict | None, float, str]:
    command = [*pointalign_command(), "align", str(source), str(target), "--json", "-q"]
    begin = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    seconds = time.perf_counter() - begin
    try:
        document = json.loads(done.stdout)
    except json.JSONDecodeError:
        document = None
    reason = done.stderr.strip().splitlines()[-1] if done.stderr.strip() else ""
    return done.returncode, document, seconds, reason


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", help="the pairs whose name contains this")
    parser.add_argument("--overlaps", default=",".join(f"{round(100 * o)}" for o in OVERLAPS), help="percentages")
    parser.add_argument("--directions", type=int, default=len(DIRECTIONS), help="how many of " + ", ".join(DIRECTIONS))
    parser.add_argument("--keep", type=Path, help="write the crops here (and reuse none: they are regenerated)")
    parser.add_argument("--part", default="1/1", help="K/N: every N-th pair from the K-th (runs side by side)")
    parser.add_argument("--documents", type=Path, help="append each case's outcome and document here (JSON lines)")
    args = parser.parse_args()
    overlaps = tuple(float(p) / 100.0 for p in args.overlaps.split(","))
    k, n = (int(x) for x in args.part.split("/"))
    chosen = [p for p in pairs() if not args.only or args.only in p.name][k - 1 :: n]
    totals: dict[float, list[str]] = {o: [] for o in overlaps}
    times: list[float] = []
    with tempfile.TemporaryDirectory() as scratch:
        folder = args.keep or Path(scratch)
        print("| case | overlap | exit | verdict | rot err deg | RMS shift / extent | time s | result |")
        print("|" + "---|" * 8)
        for pair in chosen:
            for control in crops(pair, overlaps, args.directions):
                source, target = control.write(folder)
                code, document, seconds, reason = run(source, target)
                outcome, rotation, shift = judge(code, document, control)
                wanted = float(control.name.rsplit("overlap", 1)[1]) / 100.0
                totals[wanted].append(outcome)
                times.append(seconds)
                verdict = ((document or {}).get("verification") or {}).get("verdict", "-")
                if args.documents:
                    line = {"case": control.name, "outcome": outcome, "degrees": rotation, "shift": shift}
                    with args.documents.open("a") as out:
                        out.write(json.dumps(line | {"code": code, "reason": reason, "document": document}) + "\n")
                r = "-" if rotation is None else f"{rotation:.2f}"
                s = "-" if shift is None else f"{shift:.4f}"
                print(
                    f"| {control.name} | {control.overlap:.3f} | {code} | {verdict} | {r} | {s} | {seconds:.1f} | "
                    f"{outcome} |",
                    flush=True,
                )
                if outcome != "solved":
                    print(f"|  | | | {reason[:160]} | | | | |", flush=True)
    print("\n| overlap | cases | solved | refused | confident wrong | other |")
    print("|---|---|---|---|---|---|")
    every: list[str] = []
    for wanted, outcomes in totals.items():
        every += outcomes
        print(
            f"| {round(100 * wanted)} % | {len(outcomes)} | {outcomes.count('solved')} | {outcomes.count('refused')} | "
            f"{outcomes.count('wrong')} | {outcomes.count('error')} |"
        )
    print(
        f"| all | {len(every)} | {every.count('solved')} | {every.count('refused')} | {every.count('wrong')} | "
        f"{every.count('error')} |"
    )
    if times:
        print(f"\ntime per case: median {np.median(times):.1f} s, max {max(times):.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
