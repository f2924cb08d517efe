"""Clouds larger than memory: a LAS pair of 10M, 30M and 100M points per cloud (small_gicp's real LiDAR pair
densified as bench_scale does: jittered copies of the real returns, the source moved by a known 30-degree
transform), registered by ``pointalign align`` as a whole process; wall, CPU (user + system), peak RSS and the
error against the known pose, and CPU per point (the target: linear in the points from 10M on, peak < 8 GB).

    python benchmarks/bench_outofcore.py --sizes 10000000,100000000 --folder /scratch/place [--keep]

The LAS files (point format 0, 20 bytes a point: 100M points = 2 GB a file) are written in chunks into
``--folder`` and deleted afterwards unless ``--keep``. At 10M the default (``--out-of-core auto``) keeps the
clouds in memory; the out-of-core path is also run there (``--out-of-core always``) so that its time can be
compared at every size.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from bench_scale import _JITTER, LIDAR, MOVE, error, measure

from pointalign.core.geometry.transform import Transform

SIZES = (10_000_000, 30_000_000, 100_000_000)
_CHUNK = 5_000_000


def write_las(path: Path, originals: np.ndarray, count: int, seed: int, move: Transform | None) -> None:
    """``count`` jittered copies of ``originals`` (moved by ``move``), written 5M points at a time."""
    import laspy

    rng = np.random.default_rng(seed)
    header = laspy.LasHeader(point_format=0, version="1.2")
    header.scales = np.full(3, 0.001)
    corners = originals if move is None else move.apply(originals)
    header.offsets = np.floor(corners.min(axis=0) - 1.0)
    with laspy.open(str(path), mode="w", header=header) as writer:
        for start in range(0, count, _CHUNK):
            n = min(_CHUNK, count - start)
            dense = originals[rng.integers(0, len(originals), n)] + rng.normal(0.0, _JITTER, (n, 3))
            if move is not None:
                dense = move.apply(dense)
            record = laspy.ScaleAwarePointRecord.zeros(n, header=header)
            record.x, record.y, record.z = dense[:, 0], dense[:, 1], dense[:, 2]
            writer.write_points(record)


def las_pair(folder: Path, count: int) -> tuple[Path, Path, Transform]:
    from pointalign.io.clouds.formats import read_cloud

    paths = []
    for index, name in enumerate(("source", "target")):
        path = folder / f"{name}_{count}.las"
        if not path.exists():
            originals = read_cloud(str(LIDAR / f"{name}.ply")).points
            write_las(path, originals, count, count + index, MOVE if name == "source" else None)
        paths.append(path)
    truth = Transform.from_matrix(np.loadtxt(LIDAR / "T_target_source.txt")).compose(MOVE.inverse())
    return paths[0], paths[1], truth


def run(source: Path, target: Path, truth: Transform, count: int, extra: list[str]) -> tuple[str, ...]:
    wall, cpu, peak, stdout = measure(
        [sys.executable, "-m", "pointalign", "align", str(source), str(target), "--json", "-q", *extra]
    )
    document = json.loads(stdout)
    found = Transform.from_matrix(document["transform"]["matrix"])
    detail = document.get("pairing_detail", {}).get("out_of_core")
    how = (
        "in memory"
        if detail is None
        else (
            f"out of core, kept {detail['source']['kept']:,}/{detail['target']['kept']:,} "
            f"({detail['source']['kept_as']}, voxel {detail['target']['reading_voxel'] or 0:.3g})"
        )
    )
    timing = document["timing_s"]
    parts = ", ".join(f"{k} {v:.1f}" for k, v in timing.items() if k in ("read", "estimate", "residuals"))
    return (
        f"{count / 1e6:g}M {' '.join(extra) or '(defaults)'}",
        f"{wall:7.1f} s wall {cpu:7.1f} s CPU {peak / 1024:5.2f} GB peak  {cpu / count * 1e6:5.2f} CPU us/point  "
        f"{error(found, truth)}  {how}; {parts}",
    )


def main(sizes: tuple[int, ...], folder: Path, keep: bool) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    rows = []
    for count in sizes:
        source, target, truth = las_pair(folder, count)
        rows.append(run(source, target, truth, count, []))
        print(*rows[-1], flush=True)
        if count <= 10_000_000:
            rows.append(run(source, target, truth, count, ["--out-of-core", "always"]))
            print(*rows[-1], flush=True)
        if not keep:
            source.unlink()
            target.unlink()
    from common import report

    report("pointalign align of a densified real LiDAR LAS pair (whole process)", rows)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default=",".join(str(s) for s in SIZES), help="points per cloud, comma-separated")
    parser.add_argument("--folder", type=Path, required=True, help="where the LAS files are written (GBs)")
    parser.add_argument("--keep", action="store_true", help="keep the LAS files")
    arguments = parser.parse_args()
    main(tuple(int(s) for s in arguments.sizes.split(",")), arguments.folder, arguments.keep)
