"""Ten Stanford bunny scans into one frame: `pointalign register` (whole process) against Open3D's
multiway-registration tutorial pipeline (pairwise point-to-plane ICP coarse then fine from the identity,
information matrices, odometry + loop-closure pose graph, global_optimization with its line process), in
the same run and with the same voxel; and, because the tutorial's ICP from the identity cannot turn the
scans of an unordered set, the same pipeline started from Open3D's own FPFH + RANSAC global registration
(its global-registration tutorial). Prints the time (wall, and CPU: the machines are shared) and the
largest pose error of each against bun.conf, and the ratios of pointalign's times to each.

    python benchmarks/bench_multiway.py            # about 3 minutes on a busy 2-core machine
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import REPO, pointalign_command, report

sys.path.insert(0, str(REPO / "src"))
sys.path.insert(0, str(REPO))
from pointalign.core.geometry.transform import Transform, rotation_difference_deg

SCANS = REPO.parent / "shared" / "realdata" / "stanford_bunny_scans"
ORDER = ["bun000", "bun045", "bun090", "bun180", "bun270", "bun315", "chin", "ear_back", "top2", "top3"]


def _truth() -> dict[str, np.ndarray]:
    poses = next(iter(json.loads((SCANS / "bun_conf_as_matrices.json").read_text()).values()))
    return {name[:-4]: np.array(m) for name, m in poses.items()}


def worst_error(poses: dict[str, np.ndarray]) -> tuple[float, float]:
    """Largest (degrees, mm) of any scan's pose from its true pose relative to bun000; a missing pose is inf."""
    truth = _truth()
    worst = (0.0, 0.0)
    for name in ORDER:
        if name not in poses:
            return (float("inf"), float("inf"))
        expected = Transform.from_matrix(np.linalg.inv(truth["bun000"]) @ truth[name])
        found = Transform.from_matrix(poses[name])
        error = (
            rotation_difference_deg(found, expected),
            1000 * float(np.linalg.norm(found.translation - expected.translation)),
        )
        worst = (max(worst[0], error[0]), max(worst[1], error[1]))
    return worst


def open3d_multiway(voxel: float, global_start: bool) -> dict[str, np.ndarray]:
    """The tutorial's steps (open3d.org, Pipelines > Multiway registration), its distances in voxels."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    pcds = []
    for name in ORDER:
        down = o3d.io.read_point_cloud(str(SCANS / f"{name}.ply")).voxel_down_sample(voxel)
        down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=voxel * 2, max_nn=30))
        pcds.append(down)
    features = [
        reg.compute_fpfh_feature(p, o3d.geometry.KDTreeSearchParamHybrid(radius=voxel * 5, max_nn=100)) for p in pcds
    ]
    coarse, fine = voxel * 15, voxel * 1.5

    def start(i: int, j: int) -> np.ndarray:
        if not global_start:
            return np.identity(4)
        found = reg.registration_ransac_based_on_feature_matching(  # the global-registration tutorial's call
            pcds[i], pcds[j], features[i], features[j], True, fine,
            reg.TransformationEstimationPointToPoint(False), 3,
            [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(fine)],
            reg.RANSACConvergenceCriteria(100000, 0.999),
        )  # fmt: skip
        return np.asarray(found.transformation)

    def pairwise(i: int, j: int) -> tuple[np.ndarray, np.ndarray]:
        plane = reg.TransformationEstimationPointToPlane()
        icp_coarse = reg.registration_icp(pcds[i], pcds[j], coarse, start(i, j), plane)
        icp_fine = reg.registration_icp(pcds[i], pcds[j], fine, icp_coarse.transformation, plane)
        information = reg.get_information_matrix_from_point_clouds(pcds[i], pcds[j], fine, icp_fine.transformation)
        return np.asarray(icp_fine.transformation), information

    graph = reg.PoseGraph()
    odometry = np.identity(4)
    graph.nodes.append(reg.PoseGraphNode(odometry))
    for i in range(len(pcds)):
        for j in range(i + 1, len(pcds)):
            transformation, information = pairwise(i, j)
            if j == i + 1:
                odometry = transformation @ odometry
                graph.nodes.append(reg.PoseGraphNode(np.linalg.inv(odometry)))
                graph.edges.append(reg.PoseGraphEdge(i, j, transformation, information, uncertain=False))
            else:
                graph.edges.append(reg.PoseGraphEdge(i, j, transformation, information, uncertain=True))
    option = reg.GlobalOptimizationOption(max_correspondence_distance=fine, edge_prune_threshold=0.25, reference_node=0)
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        reg.global_optimization(
            graph, reg.GlobalOptimizationLevenbergMarquardt(), reg.GlobalOptimizationConvergenceCriteria(), option
        )
    # The tutorial's edges map scan i into scan j and its node poses are T_world_scan with world = scan 0.
    return {name: np.asarray(graph.nodes[k].pose) for k, name in enumerate(ORDER)}


def _children_cpu() -> float:
    """CPU seconds (user + system) of the finished child processes."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def main() -> None:
    if not SCANS.is_dir():
        print("../shared/realdata is absent: nothing to measure")
        return
    from pointalign.io.clouds.formats import read_cloud
    from pointalign.pipeline.clouds.voxels import automatic_voxel

    voxel = automatic_voxel(read_cloud(str(SCANS / "bun000.ply")).points)[0]  # pointalign's own voxel
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "poses.json"
        began, cpu_began = time.perf_counter(), _children_cpu()
        scans = [str(SCANS / f"{n}.ply") for n in ORDER]
        command = [*pointalign_command(), "register", *scans, "--poses-out", str(out), "-q"]
        subprocess.run(command, check=True, env={"PYTHONPATH": str(REPO / "src"), "PATH": "/usr/bin:/bin"})
        seconds, cpu = time.perf_counter() - began, _children_cpu() - cpu_began
        doc = json.loads(out.read_text())
        poses = {s["name"]: np.array(s["pose"]) for s in doc["scans"] if s["pose"] is not None}
    ours = worst_error(poses)
    rows.append(
        (
            "pointalign register (whole process)",
            f"{seconds:7.1f} s ({cpu:.1f} s CPU)   worst {ours[0]:.3f} deg, {ours[1]:.3f} mm",
        )
    )
    for global_start, name in (
        (False, "Open3D multiway tutorial (ICP from identity)"),
        (True, "Open3D tutorial + FPFH RANSAC"),
    ):
        began, cpu_began = time.perf_counter(), time.process_time()
        theirs = worst_error(open3d_multiway(voxel, global_start))
        seconds_o3d, cpu_o3d = time.perf_counter() - began, time.process_time() - cpu_began
        rows.append(
            (name, f"{seconds_o3d:7.1f} s ({cpu_o3d:.1f} s CPU)   worst {theirs[0]:.3f} deg, {theirs[1]:.3f} mm")
        )
        rows.append(
            (
                f"  time ratio pointalign / {name.split(' (')[0]}",
                f"{seconds / seconds_o3d:.2f} wall, {cpu / cpu_o3d:.2f} CPU",
            )
        )
    report(f"ten bunny scans, voxel {voxel * 1000:.2f} mm (pointalign's automatic voxel of bun000)", rows)


if __name__ == "__main__":
    main()
