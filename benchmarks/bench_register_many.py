"""``pointalign register`` on N scans cut out of one real cloud, with known poses, given shuffled.

The cloud: the small_gicp outdoor LiDAR pair (../shared/realdata/small_gicp), both sweeps in the target's
frame (its reference pose), one denser cloud of about 140,000 points. Scan k is seen from a viewpoint on a
loop round the scene (1.7 m above the ground, like a walk with a scanner): the points within ``--radius``
of it that Open3D's ``hidden_point_removal`` keeps from there (so neighbouring scans differ as real ones
do: what one sees, the other's walls hide), with 1 cm of range noise, in a frame of its own (a random
heading and a tilt of a few degrees, shifted). The files are named in a shuffled order.

Reports: connected?, the worst pose error against the truth (degrees, and % of the scan's extent), the
time of the whole ``register`` run, the edges tried (registered, edge or not) and kept.

    python benchmarks/bench_register_many.py [-n 20] [--radius 18] [--jobs 1] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import REPO, pointalign_command

sys.path.insert(0, str(REPO / "src"))
from pointalign.core.transform import Transform, rotation_difference_deg
from pointalign.io.clouds.cloud import Cloud
from pointalign.io.clouds.formats import cloud_bytes, read_cloud

SMALL_GICP = REPO.parent / "shared" / "realdata" / "small_gicp"


def scene() -> np.ndarray:
    target = read_cloud(str(SMALL_GICP / "target.ply")).points
    source = read_cloud(str(SMALL_GICP / "source.ply")).points
    pose = np.loadtxt(SMALL_GICP / "T_target_source.txt")
    return np.vstack([target, source @ pose[:3, :3].T + pose[:3, 3]])


def _pose(rng: np.random.Generator) -> Transform:
    from scipy.spatial.transform import Rotation

    turn = Rotation.from_euler("zyx", [rng.uniform(0, 360), rng.uniform(-5, 5), rng.uniform(-5, 5)], degrees=True)
    return Transform(turn.as_matrix(), rng.uniform(-20, 20, 3))


def cut_scans(points: np.ndarray, n: int, radius: float, seed: int) -> list[tuple[np.ndarray, Transform]]:
    """(the scan's points in its own frame, its true pose: world = pose(local)) for N viewpoints on an
    ellipse inside the scene's extent, in the order round the loop."""
    import open3d as o3d

    rng = np.random.default_rng(seed)
    low, high = np.percentile(points[:, :2], 10, axis=0), np.percentile(points[:, :2], 90, axis=0)
    centre, half = (low + high) / 2, (high - low) / 2 * 0.6
    ground = float(np.percentile(points[:, 2], 5))
    out = []
    for k in range(n):
        angle = 2 * np.pi * k / n
        eye = np.array([*(centre + half * [np.cos(angle), np.sin(angle)]), ground + 1.7])
        near = points[np.linalg.norm(points[:, :2] - eye[:2], axis=1) < radius]
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(near))
        _, seen = cloud.hidden_point_removal(eye.tolist(), radius * 100)
        scan = near[np.sort(np.asarray(seen))]
        scan = scan + rng.normal(0, 0.01, scan.shape)
        pose = _pose(rng)
        out.append((pose.inverse().apply(scan), pose))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=20)
    parser.add_argument("--radius", type=float, default=18.0, help="metres of scene each scan sees")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--keep", help="write the scans and the result here (else a temporary folder)")
    args = parser.parse_args()
    folder = Path(args.keep or tempfile.mkdtemp(prefix="register_many_"))
    folder.mkdir(parents=True, exist_ok=True)
    scans = cut_scans(scene(), args.n, args.radius, args.seed)
    order = np.random.default_rng(args.seed + 1).permutation(args.n)  # file k is scan order[k] of the loop
    paths, truth, extent = [], {}, {}
    for k, loop in enumerate(order):
        local, pose = scans[loop]
        path = folder / f"scan_{k:03d}.ply"
        path.write_bytes(cloud_bytes(str(path), Cloud(local, {})))
        paths.append(str(path))
        truth[path.stem], extent[path.stem] = pose, float(np.linalg.norm(np.ptp(local, axis=0)))
    sizes = [s[0].shape[0] for s in scans]
    print(f"{args.n} scans of {min(sizes)}-{max(sizes)} points, radius {args.radius} m, in {folder}", flush=True)
    started = time.perf_counter()
    command = [*pointalign_command(), "register", *paths, "--allow-disconnected", "--json", "-q"]
    command += ["--jobs", str(args.jobs)]
    done = subprocess.run(command, capture_output=True, text=True)
    seconds = time.perf_counter() - started
    if done.returncode != 0:
        print(f"register exited {done.returncode}: {done.stderr.strip()}")
        return 1
    doc = json.loads(done.stdout)
    (folder / "result.json").write_text(done.stdout)
    reference = truth[doc["reference"]]
    worst_deg, worst_pct = 0.0, 0.0
    for scan in doc["scans"]:
        if scan["pose"] is None:
            continue
        expected = reference.inverse().compose(truth[scan["name"]])
        found = Transform.from_matrix(np.array(scan["pose"]))
        worst_deg = max(worst_deg, rotation_difference_deg(found, expected))
        off = float(np.linalg.norm(found.translation - expected.translation))
        worst_pct = max(worst_pct, 100 * off / extent[scan["name"]])
    tried = [s for s in doc["skipped"] if s["kind"] != "no_predicted_overlap"]
    row = {
        "scans": args.n,
        "connected": not doc["disconnected"],
        "disconnected": doc["disconnected"],
        "worst_deg": round(worst_deg, 3),
        "worst_pct_extent": round(worst_pct, 3),
        "seconds": round(seconds, 1),
        "edges_tried": len(doc["edges"]) + len(tried),
        "edges_kept": doc["graph"]["edges_kept"],
        "bridging": doc["pairs"].get("bridging"),
        "screened": sum(1 for s in doc["skipped"] if s["kind"] == "screened"),
    }
    print(json.dumps(row))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
