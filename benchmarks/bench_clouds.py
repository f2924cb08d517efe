"""Registration of the seven Stanford bunny pairs of ../shared/realdata: pointalign's whole process
(`pointalign align A.ply B.ply`) against Open3D's tutorial pipeline called in-process (voxel 5 mm,
FPFH, RANSAC on feature matches, point-to-plane ICP on the full clouds). Issue target: no slower."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

import numpy as np
from common import REPO, pointalign_command, process_time_and_peak, report

sys.path.insert(0, str(REPO))
from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from tests.test_realdata_clouds import BUNNY_PAIRS, _bunny_truth

SCANS = REPO.parent / "shared" / "realdata" / "stanford_bunny_scans"
LIDAR = REPO.parent / "shared" / "realdata" / "small_gicp"


def open3d_pipeline(source: Path, target: Path, voxel: float = 0.005) -> np.ndarray:
    import open3d as o3d

    return open3d_tutorial(o3d.io.read_point_cloud(str(source)), o3d.io.read_point_cloud(str(target)), voxel)


def open3d_tutorial(a, b, voxel: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Open3D's global registration tutorial on two Open3D clouds: voxel grid, FPFH, RANSAC on the feature
    matches, point-to-plane ICP on the full clouds (normals of the target within 2 voxels)."""
    import open3d as o3d

    reg = o3d.pipelines.registration

    def prepare(cloud):  # type: ignore[no-untyped-def]
        down = cloud.voxel_down_sample(voxel)
        down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
        return down, reg.compute_fpfh_feature(down, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))

    (a_down, a_fpfh), (b_down, b_fpfh) = prepare(a), prepare(b)
    distance = 1.5 * voxel
    coarse = reg.registration_ransac_based_on_feature_matching(
        a_down,
        b_down,
        a_fpfh,
        b_fpfh,
        True,
        distance,
        reg.TransformationEstimationPointToPoint(False),
        3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(distance)],
        reg.RANSACConvergenceCriteria(100000, 0.999),
    )
    b.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
    fine = reg.registration_icp(a, b, 0.4 * voxel, coarse.transformation, reg.TransformationEstimationPointToPlane())
    return np.asarray(fine.transformation)


def _timed(function, repeat: int):  # type: ignore[no-untyped-def]
    """(median seconds, last result) of ``repeat`` calls."""
    samples, result = [], None
    for _ in range(repeat):
        begin = time.perf_counter()
        result = function()
        samples.append(time.perf_counter() - begin)
    return float(np.median(samples)), result


def main(repeat: int = 3) -> None:
    import open3d  # noqa: F401  (imported before timing: the in-process peer pays it once)

    import pointalign

    pointalign.align(SCANS / "bun045.ply", SCANS / "bun000.ply")  # warm: pointalign's imports, like Open3D's
    rows = []
    whole_ratios, library_ratios = [], []
    for source, target in BUNNY_PAIRS:
        a, b = SCANS / f"{source}.ply", SCANS / f"{target}.ply"
        truth = _bunny_truth(source, target)
        command = [*pointalign_command(), "align", str(a), str(b), "--json", "-q"]
        ours_time, done = _timed(partial(subprocess.run, command, capture_output=True, text=True), repeat)
        ours = Transform.from_matrix(json.loads(done.stdout)["transform"]["matrix"])
        library_time, _ = _timed(partial(pointalign.align, a, b), repeat)
        theirs_time, matrix = _timed(partial(open3d_pipeline, a, b), repeat)
        theirs = Transform.from_matrix(matrix)
        whole_ratios.append(ours_time / theirs_time)
        library_ratios.append(library_time / theirs_time)
        rows.append(
            (
                f"{source} -> {target}",
                f"pointalign process {ours_time:4.2f} s, in-process {library_time:4.2f} s, "
                f"{rotation_difference_deg(ours, truth):5.3f} deg "
                f"{np.linalg.norm(ours.translation - truth.translation) * 1e3:5.2f} mm | "
                f"Open3D in-process {theirs_time:4.2f} s {rotation_difference_deg(theirs, truth):7.2f} deg "
                f"{np.linalg.norm(theirs.translation - truth.translation) * 1e3:7.2f} mm",
            )
        )
    rows.append(("median ratio, pointalign process / Open3D (target <= 1)", f"{np.median(whole_ratios):.2f}"))
    rows.append(("median ratio, both in-process", f"{np.median(library_ratios):.2f}"))
    report(f"bunny pairs, medians of {repeat} (errors against bun.conf)", rows)
    report("larger clouds, whole process (one run each)", [lidar_pair(), million_point_scans()])


def _errors(document: str, truth: Transform) -> str:
    found = Transform.from_matrix(json.loads(document)["transform"]["matrix"])
    rotation = rotation_difference_deg(found, truth)
    return f"{rotation:.3f} deg, {np.linalg.norm(found.translation - truth.translation):.4g} off"


def lidar_pair() -> tuple[str, str]:
    """small_gicp's outdoor pair (70k points each): the issue's target is 0.5 deg and 0.1 m."""
    command = [*pointalign_command(), "align", str(LIDAR / "source.ply"), str(LIDAR / "target.ply"), "--json", "-q"]
    seconds, peak, document = process_time_and_peak(command)
    truth = Transform.from_matrix(np.loadtxt(LIDAR / "T_target_source.txt"))
    return "small_gicp LiDAR pair", f"{seconds:.2f} s, {peak:.0f} MB peak, {_errors(document, truth)} (m)"


def million_point_scans() -> tuple[str, str]:
    """bun045 and bun000 each resampled to about 1M points (jittered copies, shuffled), binary PLY."""
    from pointalign.io.clouds.formats import read_cloud

    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as folder:
        paths = []
        for name, count in (("bun045", 1_000_000), ("bun000", 990_000)):
            points = read_cloud(str(SCANS / f"{name}.ply")).points
            copies = np.repeat(points, -(-count // len(points)), axis=0)
            copies = copies + rng.normal(0, 2e-4, copies.shape)
            big = copies[rng.permutation(len(copies))[:count]].astype("<f4")
            path = Path(folder) / f"{name}_1m.ply"
            header = f"ply\nformat binary_little_endian 1.0\nelement vertex {count}\n"
            header += "property float x\nproperty float y\nproperty float z\nend_header\n"
            path.write_bytes(header.encode() + big.tobytes())
            paths.append(str(path))
        seconds, peak, document = process_time_and_peak([*pointalign_command(), "align", *paths, "--json", "-q"])
    errors = _errors(document, _bunny_truth("bun045", "bun000"))
    return "two ~1M-point bunny scans", f"{seconds:.2f} s, {peak:.0f} MB peak, {errors} (m)"


if __name__ == "__main__":
    main()
