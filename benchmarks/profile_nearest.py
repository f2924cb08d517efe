"""Where the CPU of one ``align --pairing nearest --init`` goes, stage by stage, next to small_gicp's GICP on the
same densified pair (bench_scale.densified_pair) from the same start: what stands between the two.

Each stage is one function of the pipeline, timed (process CPU time) by a wrapper around it while the CLI runs
in a fresh process; imports and the CLI's own work (the document, the gates) are the rest. Each repeat runs
pointalign and small_gicp (its two calls timed apart) in fresh processes, taking turns; medians:
``python benchmarks/profile_nearest.py [--sizes 1000000] [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import io
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import REPO

sys.path.insert(0, str(REPO / "src"))

NESTED = "  of which "  # a stage inside the one above it: shown, not added to the total
STAGES = (  # (module, function, what it is)
    ("pointalign.io.clouds.formats", "read_cloud", "reading both clouds"),  # align imports it at its call
    ("pointalign.pipeline.clouds.align_clouds", "cloud_conditioning", "conditioning of the clouds"),
    ("pointalign.pipeline.clouds.registration", "NearestTree", "k-d tree of the full target"),
    ("pointalign.pipeline.clouds.registration", "automatic_voxel", "point spacing and automatic voxel"),
    ("pointalign.pipeline.clouds.registration", "icp_plan", "target voxel grid and its normals"),
    ("pointalign.pipeline.clouds.registration", "coarse_icp", "coarse ICP (source grid, target grid)"),
    ("pointalign.pipeline.clouds.registration", "fine_icp", "fine ICP (15k source points, fine target)"),
    ("pointalign.pipeline.clouds.refine", "planned_fine_target", NESTED + "the fine target (its grid, normals, tree)"),
    (
        "pointalign.pipeline.clouds.residual_pass",
        "MovedSource.distances",
        "residual of every source point (statistics)",
    ),
    ("pointalign.pipeline.verify.backward_overlap", "within", "target's overlap with the moved source (verification)"),
    ("pointalign.pipeline.clouds.registration", "_verify", "verification signals"),
    ("pointalign.pipeline.clouds.registration", "_symmetry", "symmetric rivals (their ICP and verification)"),
)


def _timed(spent: dict[str, float], name: str, function):  # type: ignore[no-untyped-def]
    @functools.wraps(function)
    def wrapper(*args, **kwargs):  # type: ignore[no-untyped-def]
        start = time.process_time()
        try:
            return function(*args, **kwargs)
        finally:
            spent[name] = spent.get(name, 0.0) + time.process_time() - start

    return wrapper


def profile_pointalign(source: Path, target: Path, init: Path) -> tuple[dict[str, float], float]:
    import importlib

    started = time.process_time()
    from pointalign.cli.main import main

    spent: dict[str, float] = {}
    owners = [importlib.import_module(module) for module, _, _ in STAGES]  # what the CLI would import lazily
    spent["imports"] = time.process_time() - started
    for owner, (_, function, what) in zip(owners, STAGES, strict=True):
        *path, name = function.split(".")  # "Class.method" patches the class
        for part in path:
            owner = getattr(owner, part)
        setattr(owner, name, _timed(spent, what, getattr(owner, name)))
    args = ["align", str(source), str(target), "--pairing", "nearest", "--init", str(init), "--json", "-q"]
    with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
        main(args)
    return spent, time.process_time() - started


SMALL_GICP = """
import os, sys, time, json, numpy as np
t0 = time.process_time()
import small_gicp
from pointalign.io.clouds.formats import read_cloud
t1 = time.process_time()
s, t = read_cloud(sys.argv[1]).points, read_cloud(sys.argv[2]).points
init, voxel, threads = np.loadtxt(sys.argv[3]), float(sys.argv[4]), os.cpu_count()
t2 = time.process_time()
target, tree = small_gicp.preprocess_points(t, downsampling_resolution=voxel, num_threads=threads)
source, _ = small_gicp.preprocess_points(s, downsampling_resolution=voxel, num_threads=threads)
t3 = time.process_time()
small_gicp.align(target, source, tree, init, registration_type="GICP", max_correspondence_distance=2.0 * voxel,
                 num_threads=threads)
t4 = time.process_time()
print(json.dumps({"imports": t1 - t0, "reading": t2 - t1, "grids, trees, covariances": t3 - t2, "GICP": t4 - t3}))
"""
# small_gicp.align(points...) split in its two calls (small_gicp's own Python API, the same work): the voxel grid,
# k-d tree and covariances of each cloud, then the registration; at pointalign's voxel, 2 voxels of correspondence


def child(source: str, target: str, init: str) -> None:
    """One profile of pointalign, in this fresh process: the stages' CPU as JSON on stdout."""
    spent, total = profile_pointalign(Path(source), Path(target), Path(init))
    outer = sum(seconds for what, seconds in spent.items() if not what.startswith(NESTED))
    spent["the rest (CLI, document, gates)"] = total - outer
    spent["pointalign total"] = total
    print(json.dumps(spent))


def _fresh(code: list[str]) -> dict[str, float]:
    done = subprocess.run([sys.executable, *code], capture_output=True, text=True, check=True)
    return dict(json.loads(done.stdout.strip().splitlines()[-1]))


def main(sizes: tuple[int, ...], repeat: int) -> None:
    from bench_scale import NUDGE, densified_pair

    for count in sizes:
        with tempfile.TemporaryDirectory() as name:
            folder = Path(name)
            source, target, truth = densified_pair(folder, count)
            init = folder / "init.txt"
            np.savetxt(init, NUDGE.compose(truth).matrix)
            document = subprocess.run(
                [sys.executable, "-m", "pointalign", "align", str(source), str(target), "--pairing", "nearest",
                 "--init", str(init), "--json", "-q"], capture_output=True, text=True, check=True,
            ).stdout  # fmt: skip
            voxel = json.loads(document)["pairing_detail"]["voxel"]
            ours, peer = [], []
            for _ in range(repeat):  # each a fresh process, the two taking turns
                ours.append(_fresh([__file__, "--child", str(source), str(target), str(init)]))
                peer.append(_fresh(["-c", SMALL_GICP, str(source), str(target), str(init), str(voxel)]))
        print(f"\n== {count:,} points per cloud: CPU seconds in one process (python start-up not included), "
              f"medians of {repeat} (range)")  # fmt: skip
        order = ["imports", *(stage[2] for stage in STAGES), "the rest (CLI, document, gates)", "pointalign total"]
        for what in [what for what in order if what in ours[0]]:  # in the pipeline's order, nested under theirs
            values = sorted(run[what] for run in ours)
            print(f"  {what:56s} {values[len(values) // 2]:6.3f}  ({values[0]:.3f}-{values[-1]:.3f})")
        for what in peer[0]:
            values = sorted(run[what] for run in peer)
            print(f"  small_gicp: {what:44s} {values[len(values) // 2]:6.3f}  ({values[0]:.3f}-{values[-1]:.3f})")
        totals = sorted(sum(run.values()) for run in peer)
        print(f"  small_gicp total{'':40s} {totals[len(totals) // 2]:6.3f}")
        ratios = sorted(a["pointalign total"] / sum(b.values()) for a, b in zip(ours, peer, strict=True))
        print(f"  pointalign / small_gicp, run by run: median {ratios[len(ratios) // 2]:.2f}x")


if __name__ == "__main__":
    if sys.argv[1:2] == ["--child"]:
        child(*sys.argv[2:5])
        sys.exit(0)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000000")
    parser.add_argument("--repeat", type=int, default=3)
    parsed = parser.parse_args()
    main(tuple(int(s) for s in parsed.sizes.split(",") if s), parsed.repeat)
