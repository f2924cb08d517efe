"""The fine ICP level's cost against the target's size: bench_scale's densified LiDAR pair at 100k, 1M and 3M
points per cloud, the fine level (15k source points) against the fine target (pipeline.clouds.fine_target: a voxel grid
of at most 1M strided points when the target is dense) and against the full target, from the same coarse result.

CPU seconds of the level (process time, median of ``--repeat``), its iterations, the CPU per iteration, the time
to make the fine target (the grid and its tree; the full target's tree is built for the residuals anyway), and the
error against the known pose. ``python benchmarks/bench_fine_icp.py [--sizes 100000,1000000,3000000]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from common import REPO, report

sys.path.insert(0, str(REPO / "src"))
from pointalign.core.geometry.transform import Transform


def _cpu(function):  # type: ignore[no-untyped-def]
    start = time.process_time()
    value = function()
    return value, time.process_time() - start


def measure(count: int, repeat: int) -> list[tuple[str, str]]:
    from bench_scale import NUDGE, densified_pair, error

    from pointalign.core.registration.nearest import NearestTree
    from pointalign.io.clouds.formats import read_cloud
    from pointalign.pipeline.clouds import fine_target as fine_module
    from pointalign.pipeline.clouds.refine import coarse_icp, fine_icp, icp_plan, planned_fine_target
    from pointalign.pipeline.clouds.registration import _reference
    from pointalign.pipeline.clouds.voxels import Grids, automatic_voxel
    from pointalign.pipeline.options import AlignOptions

    with tempfile.TemporaryDirectory() as name:
        source_path, target_path, truth = densified_pair(Path(name), count)
        source, target = read_cloud(str(source_path)).points, read_cloud(str(target_path)).points
    # the local frames of pipeline.clouds.registration
    source_origin, target_origin = _reference(source), _reference(target)
    source, target = source - source_origin, target - target_origin
    to_local, from_local = Transform(np.eye(3), -target_origin), Transform(np.eye(3), source_origin)
    start = to_local.compose(NUDGE.compose(truth).compose(from_local))
    tree = NearestTree(target)
    voxel, spacing = automatic_voxel(target, tree)
    grids = Grids(source, target, spacing)
    options = AlignOptions(pairing="nearest")
    plan = icp_plan(options, grids, voxel, float(np.linalg.norm(np.ptp(target, axis=0))))
    coarse = coarse_icp(grids, start, plan, options)
    rows = []
    for label, merged in (("fine target", fine_module.MIN_MERGED), ("full target", float("inf"))):
        fine_module.MIN_MERGED = merged
        made = []
        for _ in range(repeat):
            fresh = replace(plan, fine={})  # the fine target made anew
            _, making = _cpu(lambda: planned_fine_target(grids, fresh, tree))  # noqa: B023
            result, seconds = _cpu(lambda: fine_icp(grids, coarse, fresh, options, tree))  # noqa: B023
            made.append((seconds + making, making, result))
        fine_module.MIN_MERGED = 4.0
        seconds = float(np.median([m[0] for m in made]))
        making = float(np.median([m[1] for m in made]))
        result = made[0][2]
        target_size = fresh.fine["target"].points.shape[0]
        found = to_local.inverse().compose(result.transform.compose(from_local.inverse()))
        iterations = result.levels[1]
        rows.append(
            (
                f"{count / 1e6:g}M: {label} ({target_size:,} points)",
                f"CPU {seconds:5.3f} s, {iterations:2d} iterations, {1000 * (seconds - making) / iterations:5.1f} ms "
                f"per iteration, making it {making:5.3f} s; {error(found, truth)}",
            )
        )
    return rows


def main(sizes: tuple[int, ...] = (100_000, 1_000_000, 3_000_000), repeat: int = 3) -> None:
    for count in sizes:
        report(f"fine ICP level, {count:,} points per cloud, medians of {repeat}", measure(count, repeat))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="100000,1000000,3000000")
    parser.add_argument("--repeat", type=int, default=3)
    parsed = parser.parse_args()
    main(tuple(int(s) for s in parsed.sizes.split(",") if s), parsed.repeat)
