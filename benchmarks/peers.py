"""The peers of benchmarks/bench_registration.py, each run in its own process so that a crash (KISS-Matcher
segfaults on UTM-size coordinates, issue #22) is one case's outcome, not the end of the benchmark.

    python benchmarks/peers.py open3d|kiss-matcher|kiss-matcher+gicp SOURCE TARGET VOXEL

prints one JSON line: {"matrix": 4x4 or null, "refused": bool, "reason": str, "timers": {stage: seconds}}.
Both peers read the clouds with pointalign's reader (Open3D cannot read every format of ../shared/realdata).
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

# KISS-Matcher's own examples (python/examples/run_kiss_matcher.py, MIT-SPARK/KISS-Matcher, its issue #24)
# call a registration failed below 5 final inliers; its config refuses voxels under 5 mm.
KISS_MIN_INLIERS = 5
KISS_MIN_VOXEL = 5e-3


def _points(path: str) -> np.ndarray:
    from pointalign.io.clouds.formats import read_cloud

    return read_cloud(path, "error").points


def open3d_pipeline(source: np.ndarray, target: np.ndarray, voxel: float) -> dict:
    """Open3D's global registration tutorial (bench_clouds.open3d_tutorial): it always answers."""
    import open3d as o3d
    from bench_clouds import open3d_tutorial

    def cloud(points: np.ndarray):  # type: ignore[no-untyped-def]
        made = o3d.geometry.PointCloud()
        made.points = o3d.utility.Vector3dVector(points)
        return made

    matrix = open3d_tutorial(cloud(source), cloud(target), voxel)
    return {"matrix": matrix.tolist(), "refused": False, "reason": "", "timers": {}}


def kiss_matcher_scale(voxel: float) -> float:
    """The power of ten that lifts ``voxel`` to KISS-Matcher's 5 mm floor (1 for metre-scale scenes): a user
    with a bunny in metres rescales the clouds; the translation found is scaled back."""
    return 1.0 if voxel >= KISS_MIN_VOXEL else 10.0 ** math.ceil(math.log10(KISS_MIN_VOXEL / voxel))


def kiss_matcher_pipeline(source: np.ndarray, target: np.ndarray, voxel: float) -> dict:
    """KISS-Matcher as its README and examples call it: KISSMatcherConfig(voxel), estimate(src, tgt) on float32
    points; refused when its solution is not ``valid`` or has fewer than 5 final inliers."""
    import kiss_matcher

    scale = kiss_matcher_scale(voxel)
    matcher = kiss_matcher.KISSMatcher(kiss_matcher.KISSMatcherConfig(voxel * scale))
    solution = matcher.estimate((source * scale).astype(np.float32), (target * scale).astype(np.float32))
    matrix = np.eye(4)
    matrix[:3, :3] = np.asarray(solution.rotation)
    matrix[:3, 3] = np.asarray(solution.translation).reshape(3) / scale
    inliers = int(matcher.get_num_final_inliers())
    refused = not solution.valid or inliers < KISS_MIN_INLIERS
    reason = f"valid={bool(solution.valid)}, final inliers {inliers}" + (f", clouds scaled x{scale:g}" * (scale != 1))
    timers = {
        "voxelization": matcher.get_processing_time(),  # its print() calls this one "Voxelization"
        "extraction": matcher.get_extraction_time(),
        "matching": matcher.get_matching_time(),
        "rejection": matcher.get_rejection_time(),
        "solver": matcher.get_solver_time(),
    }
    return {"matrix": None if refused else matrix.tolist(), "refused": refused, "reason": reason, "timers": timers}


def kiss_matcher_gicp_pipeline(source: np.ndarray, target: np.ndarray, voxel: float) -> dict:
    """KISS-Matcher's pose refined by small_gicp's GICP (downsampled at the voxel, correspondences within two
    voxels, as benchmarks/bench_scale.py runs it): the pairing issue #26 measures against."""
    import os

    import small_gicp

    coarse = kiss_matcher_pipeline(source, target, voxel)
    if coarse["refused"]:
        return coarse
    begin = time.perf_counter()
    fine = small_gicp.align(
        target,
        source,
        np.array(coarse["matrix"]),
        registration_type="GICP",
        downsampling_resolution=voxel,
        max_correspondence_distance=2.0 * voxel,
        num_threads=os.cpu_count() or 1,
    )
    coarse["timers"]["gicp"] = time.perf_counter() - begin
    return {**coarse, "matrix": np.asarray(fine.T_target_source).tolist()}


PEERS = {
    "open3d": open3d_pipeline,
    "kiss-matcher": kiss_matcher_pipeline,
    "kiss-matcher+gicp": kiss_matcher_gicp_pipeline,
}


def main(argv: list[str]) -> int:
    peer, source, target, voxel = argv
    result = PEERS[peer](_points(source), _points(target), float(voxel))
    sys.stdout.write(json.dumps(result) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
