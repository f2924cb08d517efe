"""How far apart are right and wrong poses? Every signal of the verification, on every pose a registration
visits, labelled against ground truth.

For every real pair (benchmarks/bench_registration.py's: cases.json, the bunny pairs, the small_gicp LiDAR pair,
PCL's office keypoints; the gravity-aligned ones also under ``--model yaw``) and every negative control of
tests/negative_controls.py, ``pointalign.align`` runs with defaults (``accept_unverified``) inside
``pipeline.verify.recording.recording``: the final pose and every other pose the search visits (RANSAC's other
distinct poses, the correspondence graph's, the half-turned rivals), each refined by fine ICP and verified, are
recorded. A pose is right within 2 degrees and 2 voxels of the truth, wrong beyond 10 degrees or 5 voxels (the
rest is left out and counted); every pose of a control without a true pose is wrong. The symmetric scenes are
reported apart: a pose there is right or wrong only up to the scene's symmetry, which no per-pose signal can see
(their refusal is the symmetric rival's, on the final pose).

Per signal: right and wrong poses side by side (min, 5 %, median, 95 %, max), the threshold, the smallest margin
on each side; then the same for the verdict's rule (``verification.pose_score``).

    python benchmarks/bench_verification.py [--only NAME] [--save FILE.pkl] [--load FILE.pkl] [--decimated]
"""

from __future__ import annotations

import argparse
import pickle
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from common import REPO

sys.path.insert(0, str(REPO / "benchmarks"))
sys.path.insert(0, str(REPO))
from bench_registration import Case, control_cases, real_cases

from pointalign.core.geometry.transform import Transform, rotation_difference_deg

RIGHT_DEG, RIGHT_VOXELS = 2.0, 2.0
WRONG_DEG, WRONG_VOXELS = 10.0, 5.0
YAW_CASES = ("pcl_office_keypoints", "small_gicp_lidar", "fastgicp_velodyne")  # gravity-aligned: --model yaw too


def cases(folder: Path, decimated: bool = False) -> list[Case]:
    real = real_cases()
    yaw = [replace(c, name=f"{c.name} (yaw)", model="yaw") for c in real if c.name in YAW_CASES]
    controls = control_cases(folder)
    for case in controls:  # the symmetric scenes have a true pose: the target's 20-degree turn and shift
        if case.name.startswith("symmetric_"):
            case.truth = _symmetric_truth()
    extra = decimated_cases(next(c for c in real if c.name == "small_gicp_lidar"), folder) if decimated else []
    return real + yaw + controls + extra


DECIMATIONS = ("2", "3", "4", "half")  # every k-th point, or each point kept with probability 0.5


def decimated_cases(case: Case, folder: Path) -> list[Case]:
    """``case`` (a ring LiDAR pair) with both clouds decimated alike (docs/verification.md, decimated LiDAR)."""
    from pointalign.io.clouds.cloud import Cloud
    from pointalign.io.clouds.formats import cloud_bytes, read_cloud

    made = []
    for kept in DECIMATIONS:
        paths = []
        for role, path in (("source", case.source), ("target", case.target)):
            points = read_cloud(str(path), "error").points
            if kept == "half":
                points = points[np.random.default_rng(0).random(points.shape[0]) < 0.5]
            else:
                points = points[:: int(kept)]
            out = folder / f"{case.name}_every_{kept}_{role}.ply"
            out.write_bytes(cloud_bytes(str(out), Cloud(points)))
            paths.append(out)
        made.append(replace(case, name=f"{case.name} every {kept}", source=paths[0], target=paths[1]))
    return made


def _symmetric_truth() -> np.ndarray:
    a = np.radians(20.0)
    truth = np.eye(4)
    truth[:3, :3] = [[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]]
    truth[:3, 3] = [0.5, -0.3, 0.2]
    return truth


def label(pose: Transform, truth: np.ndarray | None, voxel: float, centre: np.ndarray) -> tuple[str, float, float]:
    """(right | wrong | between, degrees, voxels) of ``pose`` against ``truth``; the translation error is where
    the source's centre lands (a rotation error alone moves far points more than near ones)."""
    if truth is None:
        return "wrong", float("nan"), float("nan")
    true = Transform.from_matrix(truth)
    degrees = rotation_difference_deg(pose, true)
    voxels = float(np.linalg.norm(pose.apply(centre[None])[0] - true.apply(centre[None])[0])) / voxel
    if degrees <= RIGHT_DEG and voxels <= RIGHT_VOXELS:
        return "right", degrees, voxels
    if degrees > WRONG_DEG or voxels > WRONG_VOXELS:
        return "wrong", degrees, voxels
    return "between", degrees, voxels


def _rival(visit, check) -> tuple[float, float | None, float | None] | None:  # type: ignore[no-untyped-def]
    """(fitness ratio, sharpness gap, mean residual gap) of the pose's closest half-turned rival; None: none made."""
    if visit.stage == "final":
        made = check.detail.get("symmetric_rival")
        return None if made is None else (made["fitness_ratio"], made["sharpness_gap"], made.get("residual_gap"))
    made = visit.detail.get("rival")
    if made is None:
        return None
    finite = np.isfinite(made.sharpness_gap)
    return made.fitness_ratio, made.sharpness_gap if finite else None, made.residual_gap if finite else None


def record_case(case: Case) -> list[dict]:
    import pointalign
    from pointalign.io.clouds.formats import read_cloud
    from pointalign.pipeline.verify.recording import recording

    visits: list = []
    started = time.perf_counter()
    options = {"model": case.model, "accept_unverified": True}
    if case.model == "yaw":
        options["pairing"] = "features"  # auto under yaw is phase correlation (#16)
    try:
        with recording(visits.append):
            result = pointalign.align(str(case.source), str(case.target), **options)
        voxel = result.to_dict()["pairing_detail"]["voxel"]
        error = ""
    except pointalign.PointAlignError as exc:  # no consensus, degenerate: nothing verified
        voxel, error = None, f"{type(exc).__name__}: {exc}"
    seconds = time.perf_counter() - started
    centre = read_cloud(str(case.source), "error").points.mean(axis=0)
    rows = []
    for visit in visits:
        kind, degrees, voxels = label(visit.transform, case.truth, voxel, centre)
        check = visit.verification
        rows.append(
            {
                "case": case.name,
                "group": "symmetric"
                if case.name.startswith("symmetric_")
                else "real"
                if not case.refuse and case.truth is not None and "overlap" not in case.name
                else "control",
                "refuse": case.refuse or case.truth is None,
                "stage": visit.stage,
                "label": kind,
                "degrees": degrees,
                "voxels": voxels,
                "verdict": check.verdict,
                "signals": {k: s.value for k, s in check.signals.items()},
                "raw": check.detail.get("raw"),
                "rival": _rival(visit, check),
                "seconds": seconds,
            }
        )
    print(f"{case.name}: {len(rows)} poses, {seconds:.1f} s {error}", file=sys.stderr, flush=True)
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", help="run the cases whose name contains this")
    parser.add_argument("--part", default="1/1", help="K/N: every N-th case from the K-th (runs side by side)")
    parser.add_argument("--save", help="keep the recorded poses in this pickle")
    parser.add_argument("--load", action="append", help="print the tables of recorded poses (repeatable)")
    parser.add_argument(
        "--decimated", action="store_true", help="add the small_gicp LiDAR pair at strides 2, 3, 4 and a random half"
    )
    args = parser.parse_args()
    rows: list[dict] = []
    if args.load:
        for path in args.load:
            rows += pickle.loads(Path(path).read_bytes())
    else:
        with tempfile.TemporaryDirectory() as folder:
            k, n = (int(x) for x in args.part.split("/"))
            for case in cases(Path(folder), args.decimated)[k - 1 :: n]:
                if args.only is None or args.only in case.name:
                    rows += record_case(case)
                    if args.save:  # after every case: a long run can be read while it goes on
                        Path(args.save).write_bytes(pickle.dumps(rows))
    from verification_tables import print_tables

    print_tables(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
