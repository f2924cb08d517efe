"""Phase correlation (De Castro & Morandi 1987) against the feature pipelines and against ICP alone.

1. Gravity-aligned real LiDAR pairs of ../shared/realdata (small_gicp, fast_gicp), the source turned by a
   known yaw: `--pairing phase --model yaw`, pointalign's FPFH pipeline (`--pairing features`) and Open3D's
   tutorial pipeline (FPFH, RANSAC, point-to-plane ICP, same voxel), whole processes / in-process, in the
   same run: median time and the error against the reference pose.
2. 2-D laser scans of synthetic floor plans (pointalign.samples.scenes) turned by 0-330 degrees:
   phase correlation against point-to-point ICP from the identity (pointalign --pairing nearest, and
   Open3D's registration_icp on the scans lifted to z = 0): how many land within 0.5 degrees and 1 %.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from bench_clouds import open3d_pipeline
from common import REPO, pointalign_command, report

sys.path.insert(0, str(REPO))
from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.samples.scenes import scan_pair

REALDATA = REPO.parent / "shared" / "realdata"
LIDAR = (
    ("small_gicp", "source.ply", "target.ply"),
    ("fast_gicp", "251371071.pcd", "251370668.pcd"),
)
TURNS = (90.0, 200.0)


def _yaw(degrees: float) -> Transform:
    a = np.radians(degrees)
    return Transform(np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]), [6.0, -4.0, 0.3])


def _run(args: list[str], repeat: int) -> tuple[float, dict | None]:
    samples, document = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        done = subprocess.run([*pointalign_command(), "align", *args, "--json", "-q"], capture_output=True, text=True)
        samples.append(time.perf_counter() - start)
        document = json.loads(done.stdout) if done.stdout else None
    return float(np.median(samples)), document


def _error(matrix: np.ndarray | None, truth: Transform) -> str:
    if matrix is None:
        return "refused"
    found = Transform.from_matrix(matrix)
    off = np.linalg.norm(found.translation - truth.translation)
    return f"{rotation_difference_deg(found, truth):6.2f} deg {off:6.3f} m"


def lidar(repeat: int) -> list[tuple[str, str]]:
    from pointalign.io.clouds.cloud import Cloud
    from pointalign.io.clouds.formats import cloud_bytes, read_cloud

    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for name, source_name, target_name in LIDAR:
            base = REALDATA / name
            points = read_cloud(str(base / source_name)).points
            reference = Transform.from_matrix(np.loadtxt(base / "T_target_source.txt"))
            for turn in TURNS:
                moved = _yaw(turn)
                path = Path(folder) / f"{name}_{turn:g}.ply"  # a PLY that Open3D reads too
                path.write_bytes(cloud_bytes(str(path), Cloud(moved.apply(points))))
                truth = reference.compose(moved.inverse())
                target = str(base / target_name)
                phase_time, phase = _run([str(path), target, "--pairing", "phase", "--model", "yaw"], repeat)
                features_time, features = _run([str(path), target, "--pairing", "features"], repeat)
                voxel = (features or {}).get("pairing_detail", {}).get("voxel", 0.5)
                start = time.perf_counter()
                open3d_matrix = open3d_pipeline(path, Path(target), voxel)
                open3d_time = time.perf_counter() - start
                label = f"{name} turned {turn:g} deg"
                rows.append((f"{label}: phase --model yaw", f"{phase_time:6.2f} s  {_error(_matrix(phase), truth)}"))
                rows.append((f"{label}: features", f"{features_time:6.2f} s  {_error(_matrix(features), truth)}"))
                rows.append((f"{label}: Open3D FPFH", f"{open3d_time:6.2f} s  {_error(open3d_matrix, truth)}"))
    return rows


def _matrix(document: dict | None) -> np.ndarray | None:
    if not document or document.get("status") not in ("ok", "gate_failed"):
        return None
    return np.asarray(document["transform"]["matrix"])


def _open3d_icp_2d(source: np.ndarray, target: np.ndarray, distance: float) -> np.ndarray:
    import open3d as o3d

    def lift(points: np.ndarray):  # type: ignore[no-untyped-def]
        cloud = o3d.geometry.PointCloud()
        cloud.points = o3d.utility.Vector3dVector(np.column_stack([points, np.zeros(len(points))]))
        return cloud

    reg = o3d.pipelines.registration
    result = reg.registration_icp(lift(source), lift(target), distance, np.eye(4),
                                  reg.TransformationEstimationPointToPoint(),
                                  reg.ICPConvergenceCriteria(max_iteration=200))
    m = np.asarray(result.transformation)
    return np.array([[m[0, 0], m[0, 1], m[0, 3]], [m[1, 0], m[1, 1], m[1, 3]], [0, 0, 1]])


def scans_2d() -> list[tuple[str, str]]:
    rng = np.random.default_rng(2026)
    tally: dict[str, list[float]] = {"phase": [], "nearest": [], "open3d": []}
    solved = dict.fromkeys(tally, 0)
    cases = 0
    with tempfile.TemporaryDirectory() as folder:
        a, b = Path(folder) / "a.csv", Path(folder) / "b.csv"
        for kind in ("rooms", "corridor", "posts"):
            for turn in range(0, 360, 30):
                source, target, truth = scan_pair(kind, float(turn), rng)
                np.savetxt(a, source, delimiter=",", header="x,y", comments="")
                np.savetxt(b, target, delimiter=",", header="x,y", comments="")
                extent = float(np.linalg.norm(np.ptp(target, axis=0)))
                cases += 1
                for method in ("phase", "nearest"):
                    seconds, document = _run([str(a), str(b), "--pairing", method], 1)
                    tally[method].append(seconds)
                    solved[method] += _solved(_matrix(document), truth, extent)
                start = time.perf_counter()
                matrix = _open3d_icp_2d(source, target, 0.05 * extent)
                tally["open3d"].append(time.perf_counter() - start)
                solved["open3d"] += _solved(matrix, truth, extent)
    labels = {
        "phase": "phase correlation (whole process)",
        "nearest": "ICP from identity (whole process)",
        "open3d": "Open3D ICP from identity (in-process)",
    }
    return [
        (label, f"{solved[key]:2d}/{cases} within 0.5 deg and 1 %, median {np.median(tally[key]):.2f} s")
        for key, label in labels.items()
    ]


def _solved(matrix: np.ndarray | None, truth: Transform, extent: float) -> int:
    if matrix is None:
        return 0
    found = Transform.from_matrix(matrix)
    close = np.linalg.norm(found.translation - truth.translation) < 0.01 * extent
    return int(rotation_difference_deg(found, truth) < 0.5 and close)


def main(repeat: int = 3) -> None:
    if not REALDATA.is_dir():
        print("bench_phase: ../shared/realdata is absent; the LiDAR rows are skipped")
    else:
        title = "Phase correlation on gravity-aligned LiDAR pairs turned by a known yaw (median time, error)"
        report(title, lidar(repeat))
    report("2-D laser scans (36 pairs: 3 floor plans x 12 turns)", scans_2d())


if __name__ == "__main__":
    main()
