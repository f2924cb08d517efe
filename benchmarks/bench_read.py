"""Reading a 1M-point coloured cloud in each format Open3D also reads, side by side: pointalign's
``read_cloud`` (which checks what it read) against ``open3d.io.read_point_cloud``, in-process."""

from __future__ import annotations

import os
import sys
import tempfile
from functools import partial

import numpy as np
from common import REPO, median_time, report

sys.path.insert(0, str(REPO / "src"))
from pointalign.io.clouds.formats import read_cloud

FORMATS = [  # (file name, open3d write options)
    ("ascii.ply", {"write_ascii": True}),
    ("binary.ply", {}),
    ("ascii.pcd", {"write_ascii": True}),
    ("binary.pcd", {}),
    ("compressed.pcd", {"compressed": True}),
    ("points.xyz", {}),
]


def main(n: int = 1_000_000) -> None:
    import open3d as o3d

    rng = np.random.default_rng(4)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(rng.uniform(-50, 50, (n, 3))))
    cloud.colors = o3d.utility.Vector3dVector(rng.integers(0, 256, (n, 3)) / 255.0)
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for name, options in FORMATS:
            path = os.path.join(folder, name)
            o3d.io.write_point_cloud(path, cloud, **options)
            ours = median_time(partial(read_cloud, path), repeat=3)
            theirs = median_time(partial(o3d.io.read_point_cloud, path), repeat=3)
            rows.append((name, f"pointalign {ours:6.3f} s | Open3D {theirs:6.3f} s | ratio {ours / theirs:5.2f}"))
    report(f"reading {n:,} coloured points (medians, in-process)", rows)


if __name__ == "__main__":
    main()
