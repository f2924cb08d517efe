"""Where the CPU of one ``align --pairing nearest --init`` goes, stage by stage, next to small_gicp's GICP on the
same densified pair (bench_scale.densified_pair) from the same start: what stands between the two.

Each stage is one function of the pipeline, timed (process CPU time) by a wrapper around it while the CLI runs
in this process; imports and the CLI's own work (the document, the gates) are the rest. One run per size:
``python benchmarks/profile_nearest.py [--sizes 1000000]``.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import io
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
    ("pointalign.pipeline.align", "read_cloud", "reading both clouds"),
    ("pointalign.pipeline.align", "_cloud_conditioning", "conditioning of the clouds"),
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

    spent: dict[str, float] = {"imports": time.process_time() - started}
    for module, function, what in STAGES:
        owner = importlib.import_module(module)
        *path, name = function.split(".")  # "Class.method" patches the class
        for part in path:
            owner = getattr(owner, part)
        setattr(owner, name, _timed(spent, what, getattr(owner, name)))
    args = ["align", str(source), str(target), "--pairing", "nearest", "--init", str(init), "--json", "-q"]
    with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):
        main(args)
    return spent, time.process_time() - started


SMALL_GICP = """
import sys, time, numpy as np
t0 = time.process_time()
import small_gicp
from pointalign.io.clouds.formats import read_cloud
t1 = time.process_time()
s, t = read_cloud(sys.argv[1]).points, read_cloud(sys.argv[2]).points
t2 = time.process_time()
result = small_gicp.align(t, s, np.loadtxt(sys.argv[3]), registration_type="GICP", downsampling_resolution=float(
    sys.argv[4]), max_correspondence_distance=2.0 * float(sys.argv[4]), num_threads=2)
t3 = time.process_time()
print(t1 - t0, t2 - t1, t3 - t2)
"""


def main(sizes: tuple[int, ...]) -> None:
    import json

    from bench_scale import NUDGE, densified_pair

    for count in sizes:
        with tempfile.TemporaryDirectory() as name:
            folder = Path(name)
            source, target, truth = densified_pair(folder, count)
            init = folder / "init.txt"
            np.savetxt(init, NUDGE.compose(truth).matrix)
            spent, total = profile_pointalign(source, target, init)
            document = subprocess.run(
                [sys.executable, "-m", "pointalign", "align", str(source), str(target), "--pairing", "nearest",
                 "--init", str(init), "--json", "-q"], capture_output=True, text=True, check=True,
            ).stdout  # fmt: skip
            voxel = json.loads(document)["pairing_detail"]["voxel"]
            code = ["-c", SMALL_GICP, str(source), str(target), str(init), str(voxel)]
            peer = subprocess.run([sys.executable, *code], capture_output=True, text=True, check=True).stdout.split()
        print(f"\n== {count:,} points per cloud: CPU seconds in one process (python start-up not included)")
        for what in ["imports", *(stage[2] for stage in STAGES)]:  # in the pipeline's order, nested under theirs
            if what in spent:
                print(f"  {what:52s} {spent[what]:6.3f}")
        outer = sum(seconds for what, seconds in spent.items() if not what.startswith(NESTED))
        print(f"  {'the rest (CLI, document, gates)':52s} {total - outer:6.3f}")
        print(f"  {'pointalign total':52s} {total:6.3f}")
        imports, reading, gicp = (float(v) for v in peer)
        total = imports + reading + gicp
        print(f"  small_gicp: imports {imports:.3f}, reading {reading:.3f}, GICP {gicp:.3f}, total {total:.3f}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000000")
    parsed = parser.parse_args()
    main(tuple(int(s) for s in parsed.sizes.split(",") if s))
