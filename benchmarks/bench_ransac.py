"""RANSAC on 10k correspondences against Open3D's registration_ransac_based_on_correspondence
(100k iterations, confidence 0.999): inliers with sigma = 0.01 noise in a 2-unit cube, threshold 0.05.

pointalign is timed as a whole process (``pointalign align pairs.csv --ransac ...``), Open3D as the call
alone. Open3D needs minutes at 95 % and 99 % outliers, so by default it runs at 50 % and 90 % only;
``--all`` runs it everywhere. Issue targets at 90 %: time ratio <= 0.05 and at most half Open3D's error.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import tempfile
import time

import numpy as np
from common import pointalign_command, process_time_and_peak, report

from pointalign.core.geometry.transform import Transform, rotation_difference_deg


def problem(outliers: float, seed: int, n: int = 10_000):
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = rng.uniform(0.3, 2.5)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rotation = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
    truth = Transform(rotation, rng.uniform(-0.5, 0.5, 3))
    source = rng.uniform(-1, 1, (n, 3))
    target = truth.apply(source) + rng.normal(0, 0.01, (n, 3))
    bad = rng.permutation(n)[: round(outliers * n)]
    target[bad] = rng.uniform(-1, 1, (bad.size, 3))
    return source, target, truth


def errors(matrix: np.ndarray, truth: Transform) -> tuple[float, float]:
    found = Transform.from_matrix(matrix)
    return rotation_difference_deg(found, truth), float(np.linalg.norm(found.translation - truth.translation))


def run_pointalign(source, target, folder: str) -> tuple[float, np.ndarray | None, str]:
    path = os.path.join(folder, "pairs.csv")
    np.savetxt(path, np.hstack([source, target]), delimiter=",", header="sx,sy,sz,tx,ty,tz", comments="")
    start = time.perf_counter()
    done = subprocess.run(
        [*pointalign_command(), "align", path, "--ransac", "--threshold", "0.05", "--json", "-q"],
        capture_output=True,
        text=True,
    )
    elapsed = time.perf_counter() - start
    document = json.loads(done.stdout)
    if document["status"] == "error":
        return elapsed, None, document["error"]["message"]
    return elapsed, np.array(document["transform"]["matrix"]), f"{document['ransac']['iterations']} samples"


def run_open3d(source, target) -> tuple[float, np.ndarray]:
    import open3d as o3d

    reg = o3d.pipelines.registration
    a = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(source))
    b = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(target))
    corres = o3d.utility.Vector2iVector(np.column_stack([np.arange(len(source))] * 2).astype(np.int32))
    start = time.perf_counter()
    result = reg.registration_ransac_based_on_correspondence(
        a,
        b,
        corres,
        0.05,
        reg.TransformationEstimationPointToPoint(False),
        3,
        [],
        reg.RANSACConvergenceCriteria(100_000, 0.999),
    )
    return time.perf_counter() - start, np.asarray(result.transformation)


def million_pairs(folder: str) -> tuple[str, str]:
    """1M pairs, 50 % outliers, whole process: (seconds, peak resident memory) against 20 s / 2 GB."""
    source, target, truth = problem(0.5, 7, n=1_000_000)
    path = os.path.join(folder, "million.csv")
    np.savetxt(path, np.hstack([source, target]), delimiter=",", header="sx,sy,sz,tx,ty,tz", comments="", fmt="%.6f")
    command = [*pointalign_command(), "align", path, "--ransac", "--threshold", "0.05", "--json", "-q"]
    elapsed, peak, document = process_time_and_peak(command)
    rotation, _ = errors(np.array(json.loads(document)["transform"]["matrix"]), truth)
    return f"{elapsed:.2f} s (limit 20 s)", f"{peak:.0f} MB peak (limit 2048 MB), rotation error {rotation:.4f} deg"


def main(run_all: bool = False, seeds: tuple[int, ...] = (0, 1, 2)) -> dict[str, float]:
    ratios: dict[str, float] = {}
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for outliers in (0.5, 0.9, 0.95, 0.97, 0.99):
            ours_t, ours_rot, theirs_t, theirs_rot = [], [], [], []
            notes = []
            for seed in seeds:
                source, target, truth = problem(outliers, seed)
                t, matrix, note = run_pointalign(source, target, folder)
                ours_t.append(t)
                ours_rot.append(errors(matrix, truth)[0] if matrix is not None else float("inf"))
                notes.append(note)
                if run_all or outliers <= 0.9:
                    t2, m2 = run_open3d(source, target)
                    theirs_t.append(t2)
                    theirs_rot.append(errors(m2, truth)[0])
            line = f"pointalign {np.median(ours_t):7.2f} s, rot err max {max(ours_rot):6.3f} deg"
            if theirs_t:
                line += f" | Open3D {np.median(theirs_t):7.2f} s, rot err max {max(theirs_rot):7.3f} deg"
                line += f" | time ratio {np.median(ours_t) / np.median(theirs_t):.4f}"
                line += f", error ratio {np.median(ours_rot) / max(np.median(theirs_rot), 1e-12):.3f}"
                ratios[f"time_ratio_{int(outliers * 100)}"] = float(np.median(ours_t) / np.median(theirs_t))
            rows.append((f"{outliers:.0%} outliers", line))
        rows.append(("1M pairs, 50 % outliers", " | ".join(million_pairs(folder))))
    report(f"RANSAC, 10k pairs, threshold 0.05, seeds {list(seeds)} (medians; Open3D call alone)", rows)
    return ratios


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--all", action="store_true", help="run Open3D at 95-99 %% outliers too (minutes)")
    main(run_all=parser.parse_args().all)
