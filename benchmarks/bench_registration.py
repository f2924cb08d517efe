"""Registration you can trust: every real pair of ../shared/realdata and every negative control, with
pointalign (`pointalign align S T --json`, its own process, default settings) and Open3D's tutorial
pipeline (voxel downsampling, FPFH, RANSAC on feature matches, point-to-plane ICP) at the same voxel,
in the same run.

Per case: pointalign's verdict and exit code, both tools' rotation / translation errors and times.
Totals: solved (exit 0 within the case's tolerance), honest refusals (exit 1 where the right answer is
a refusal or the answer would have been wrong), confident wrong (exit 0 and more than 5 degrees or 5 % of
the target's extent off, or any pose for a control that has no right pose). Open3D always answers.

    python benchmarks/bench_registration.py [--only NAME] [--no-open3d]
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
from pointalign.core.transform import Transform, rotation_difference_deg
from tests import negative_controls as nc
from tests.test_realdata_clouds import BUNNY_PAIRS

REALDATA = REPO.parent / "shared" / "realdata"
WRONG_DEG, WRONG_EXTENT = 5.0, 0.05  # the "confident wrong": beyond either


@dataclass
class Case:
    name: str
    source: Path
    target: Path
    truth: np.ndarray | None  # None: no right pose (a refusal is the answer)
    tolerance_deg: float = 5.0
    tolerance_distance: float | None = None  # None: 5 % of the target's extent
    model: str = "rigid"
    extra: tuple[str, ...] = ()
    refuse: bool = False


def real_cases() -> list[Case]:
    from pointalign.io.transforms import read_transform

    cases = []
    scans = REALDATA / "stanford_bunny_scans"
    for s, t in BUNNY_PAIRS:
        cases.append(Case(f"{s}->{t}", scans / f"{s}.ply", scans / f"{t}.ply", nc.bunny_truth(s, t), 1.0, 0.002))
    for c in json.loads((REALDATA / "cases.json").read_text())["cases"]:
        cases.append(
            Case(
                c["name"],
                REALDATA / c["source"],
                REALDATA / c["target"],
                np.array(c["T_target_source"]),
                c["tolerance_deg"],
                c["tolerance_distance"],
                c["model"],
            )
        )
    lidar = REALDATA / "small_gicp"
    truth = read_transform(str(lidar / "T_target_source.txt")).matrix
    cases.append(Case("small_gicp_lidar", lidar / "source.ply", lidar / "target.ply", truth, 2.5, 0.2))
    peer = next(c for c in json.loads((REALDATA / "peer_vectors.json").read_text())["cases"] if "office" in c["id"])
    office = np.array(peer["expected"]["T_office1_to_office2"])
    u, _, vt = np.linalg.svd(office[:3, :3])  # the reference is rounded to 4 decimals
    office[:3, :3] = u @ vt
    keypoints = REALDATA / "pcl_test"
    cases.append(
        Case(
            "pcl_office_keypoints",
            keypoints / "office1_keypoints.pcd",
            keypoints / "office2_keypoints.pcd",
            office,
            10.0,
            1.0,
        )
    )
    return cases


def control_cases(folder: Path) -> list[Case]:
    cases = []
    for control in nc.all_controls():
        source, target = control.write(folder)
        cases.append(Case(control.name, source, target, control.truth, refuse=control.refuse))
    return cases


def _points(path: Path) -> np.ndarray:
    from pointalign.io.clouds.formats import read_cloud

    return read_cloud(str(path), "error").points


def open3d_pipeline(source: np.ndarray, target: np.ndarray, voxel: float) -> np.ndarray:
    """Open3D's global registration tutorial (bench_clouds.open3d_tutorial) on two arrays, at ``voxel``."""
    import open3d as o3d
    from bench_clouds import open3d_tutorial

    def cloud(points: np.ndarray):  # type: ignore[no-untyped-def]
        made = o3d.geometry.PointCloud()
        made.points = o3d.utility.Vector3dVector(points)
        return made

    return open3d_tutorial(cloud(source), cloud(target), voxel)


def errors(found: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    a, b = Transform.from_matrix(found), Transform.from_matrix(truth)
    return rotation_difference_deg(a, b), float(np.linalg.norm(a.translation - b.translation))


def judge(case: Case, code: int, found: np.ndarray | None, extent: float) -> str:
    """solved | refused (honest) | refused (lost) | wrong (confident wrong) | error (another exit)."""
    if code == 1:
        if case.refuse or case.truth is None:
            return "refused"
        return "lost"  # a pair with a right answer, refused: honest, but not solved
    if code != 0 or found is None:
        return "error"
    if case.refuse or case.truth is None:
        return "wrong"
    rotation, translation = errors(found, case.truth)
    tolerance = case.tolerance_distance if case.tolerance_distance is not None else WRONG_EXTENT * extent
    if rotation <= case.tolerance_deg and translation <= tolerance:
        return "solved"
    if rotation > WRONG_DEG or translation > WRONG_EXTENT * extent:
        return "wrong"
    return "inexact"  # off by more than the tolerance, less than the "wrong" bounds


def run_pointalign(case: Case) -> tuple[int, dict | None, float, str]:
    command = [*pointalign_command(), "align", str(case.source), str(case.target), "--json", "-q"]
    command += ["--model", case.model, *case.extra]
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
    parser.add_argument("--only", help="run the cases whose name contains this")
    parser.add_argument("--no-open3d", action="store_true")
    args = parser.parse_args()
    from pointalign.core.sampling import bounding_diagonal
    from pointalign.pipeline.clouds.voxels import automatic_voxel

    with tempfile.TemporaryDirectory() as folder:
        cases = real_cases() + control_cases(Path(folder))
        if args.only:
            cases = [c for c in cases if args.only in c.name]
        rows = []
        shares: list[float] = []
        header = (
            "| case | refuse? | pointalign verdict | exit | rot err | trans err | time s | pointalign | "
            "Open3D rot err | Open3D trans err | Open3D time s | Open3D | symmetric rival (fitness ratio, "
            "sharpness gap, degrees) |"
        )
        print(header)
        print("|" + "---|" * 13)
        for case in cases:
            source, target = _points(case.source), _points(case.target)
            extent = bounding_diagonal(target)
            code, document, seconds, reason = run_pointalign(case)
            found = np.array(document["transform"]["matrix"]) if document and "transform" in document else None
            verdict = (document or {}).get("verification") or {}
            verdict_text = verdict.get("verdict", (document or {}).get("error", {}).get("kind", ""))
            if document and document.get("status") == "ok" and not verdict:
                verdict_text = f"({document['pairing']} pairing: not a registration)"  # rows that correspond
            ours = judge(case, code, found, extent)
            err = errors(found, case.truth) if found is not None and case.truth is not None else None
            voxel = (document or {}).get("pairing_detail", {}).get("voxel") or automatic_voxel(target)[0]
            theirs, o3d_err, o3d_seconds = "-", None, float("nan")
            if not args.no_open3d and case.model == "rigid":
                begin = time.perf_counter()
                pose = open3d_pipeline(source, target, voxel)
                o3d_seconds = time.perf_counter() - begin
                theirs = judge(case, 0, pose, extent)
                o3d_err = errors(pose, case.truth) if case.truth is not None else None
            rows.append((case, ours, theirs))
            timing = (document or {}).get("timing_s", {})
            if "verification" in timing and timing.get("estimate"):
                shares.append(timing["verification"] / timing["estimate"])

            def fmt(e: tuple[float, float] | None) -> tuple[str, str]:
                return ("-", "-") if e is None else (f"{e[0]:.2f}", f"{e[1]:.3g}")

            e1, e2 = fmt(err), fmt(o3d_err)
            rival = verdict.get("symmetric_rival")
            turned = "-"
            if rival:
                gap = "coarse" if rival["sharpness_gap"] is None else f"{rival['sharpness_gap']:+.3f}"
                turned = f"{rival['fitness_ratio']:.3f}, {gap}, {rival['degrees']:.0f}"
            print(
                f"| {case.name} | {'yes' if case.refuse or case.truth is None else 'no'} | {verdict_text} | {code} | "
                f"{e1[0]} | {e1[1]} | {seconds:.1f} | {ours} | {e2[0]} | {e2[1]} | {o3d_seconds:.1f} | {theirs} | "
                f"{turned} |",
                flush=True,
            )
            if code == 1:
                print(f"|  | | {reason[:200]} | | | | | | | | | | |", flush=True)
        for tool, index in (("pointalign", 1), ("Open3D", 2)):
            judged = [r[index] for r in rows if r[index] != "-"]
            print(
                f"\n{tool}: {len(judged)} cases; solved {judged.count('solved')}, honest refusals "
                f"{judged.count('refused')}, refused pairs with an answer {judged.count('lost')}, "
                f"confident wrong {judged.count('wrong')}, inexact {judged.count('inexact')}, other "
                f"{judged.count('error')}"
            )
        if shares:
            print(
                f"verification's share of pointalign's registration time (timing_s.verification / estimate): "
                f"median {np.median(shares):.1%}, max {max(shares):.1%} over {len(shares)} verified cases"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
