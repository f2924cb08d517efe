"""Where a registration's time goes, stage by stage (issue #26 item 1), beside KISS-Matcher's own stage timers
(get_processing_time, its "Voxelization", get_extraction_time, get_matching_time, get_rejection_time,
get_solver_time; reading and imports are outside them) on the same pairs: a solved bunny pair (bun045 ->
bun000), the small_gicp LiDAR pair, and a refused negative control of the same size as the bunny pair (bun000's
halves, tests/negative_controls.py).

The pipeline is not touched: this process wraps the pipeline's functions with timers from the outside (every
module attribute bound to one of them, so `from .x import f` bindings are wrapped too) and runs the CLI's
`main` in-process, `align S T --json -t OUT.json` with defaults. A stage's time is exclusive (a wrapped call
inside another stage is taken out of it), summed over threads (the two clouds' features run on two threads,
so the stages can add up to more than the wall time). Inside the verification, the symmetric rivals, the
challenger and the fallback poses, everything (their ICP too) is that stage's. "CLI, document, outputs" is
the end-to-end wall time less the main thread's stages. Each pair runs ``--repeat`` times (medians), each run
in a fresh process, taking turns with KISS-Matcher (benchmarks/peers.py, its own process).

With ``--cpu`` the stages are CPU seconds of the thread that runs them (``time.thread_time``: the k-d tree's
OpenMP helpers and BLAS's are not counted), "CLI, document, outputs" the main thread's CPU less its stages, and
the end to end the process's CPU (every thread); the peer's row is then its whole process's CPU (user +
system). ``--only TEXT`` keeps the cases whose name holds it (``--only solved``: the two solved pairs).

    python benchmarks/profile_stages.py [--repeat 3] [--cpu] [--only TEXT]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import resource
import subprocess
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from common import REPO

# (module, attribute, stage); composites absorb whatever they call
STAGES = [
    ("pointalign.io.clouds.formats", "read_cloud", "reading"),
    ("pointalign.pipeline.clouds.voxels", "automatic_voxel", "point spacing, automatic voxel"),
    ("pointalign.core.geometry.sampling", "voxel_downsample", "voxel grids"),
    ("pointalign.core.registration.features", "estimate_normals", "normals"),
    ("pointalign.core.registration.features", "neighbourhoods", "features (FPFH and its neighbourhoods)"),
    ("pointalign.core.registration.features", "fpfh", "features (FPFH and its neighbourhoods)"),
    ("pointalign.core.registration.features", "descriptor_matches", "matching"),
    ("pointalign.core.registration.features", "ratio_matches", "matching"),
    ("pointalign.pipeline.clouds.global_registration", "_hypotheses", "RANSAC"),
    ("pointalign.pipeline.clouds.global_registration", "_graph_hypotheses", "correspondence graph"),
    ("pointalign.pipeline.clouds.refine", "coarse_icp", "ICP coarse (voxel grids; the hypotheses' too)"),
    ("pointalign.pipeline.clouds.refine", "fine_icp", "ICP fine (full clouds)"),
    ("pointalign.pipeline.clouds.residual_pass", "MovedSource.distances", "residuals"),
    ("pointalign.pipeline.verify.verification", "verify", "verification"),
    ("pointalign.pipeline.clouds.challenger", "challenger", "challenger search"),
    ("pointalign.pipeline.clouds.registration", "_symmetry", "symmetric rivals"),
    ("pointalign.pipeline.clouds.registration", "_Tries.first_confident", "fallback poses (ICP + verification)"),
    ("pointalign.pipeline.clouds.global_registration", "graph_fallback", "fallback poses (ICP + verification)"),
]
# a span: wall time the main thread spends in it is accounted (not "CLI, document, outputs"), no stage of its own
SPANS = [("pointalign.pipeline.clouds.global_registration", "_side_by_side", "features of both clouds, two threads")]
COMPOSITES = {"verification", "challenger search", "symmetric rivals", "fallback poses (ICP + verification)"}
REST = "CLI, document, outputs"
KISS_STAGES = ("voxelization", "extraction", "matching", "rejection", "solver")


CLOCK = time.perf_counter  # --cpu: time.thread_time


class Timers:
    """Exclusive seconds per stage, a stack per thread."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.main_thread = 0.0  # the main thread's stage time, for the rest of the wall time
        self.spans: dict[str, float] = defaultdict(float)  # wall seconds of each span
        self.local = threading.local()
        self.lock = threading.Lock()

    def wrap(self, function, stage: str, span: bool = False):  # type: ignore[no-untyped-def]
        timers = self

        def timed(*args, **kwargs):  # type: ignore[no-untyped-def]
            stack = timers.local.__dict__.setdefault("stack", [])
            if any(frame[0] in COMPOSITES for frame in stack):
                return function(*args, **kwargs)  # inside a composite: its time
            stack.append([stage, CLOCK(), 0.0])
            try:
                return function(*args, **kwargs)
            finally:
                _, began, inner = stack.pop()
                spent = CLOCK() - began
                with timers.lock:
                    if span:
                        timers.spans[stage] += spent
                    else:
                        timers.seconds[stage] += spent - inner
                    if not stack and threading.current_thread() is threading.main_thread():
                        timers.main_thread += spent
                if stack and not span:
                    stack[-1][2] += spent

        timed.__wrapped__ = function  # type: ignore[attr-defined]
        return timed

    def install(self) -> None:
        import importlib

        for module_name, attribute, stage, span in [(*s, False) for s in STAGES] + [(*s, True) for s in SPANS]:
            module = importlib.import_module(module_name)
            if "." in attribute:  # a method: patch the class
                owner, method = attribute.split(".")
                cls = getattr(module, owner)
                setattr(cls, method, self.wrap(getattr(cls, method), stage, span))
                continue
            original = getattr(module, attribute)
            wrapped = self.wrap(original, stage, span)
            for loaded in list(sys.modules.values()):  # every `from module import attribute` binding
                if (
                    getattr(loaded, "__name__", "").startswith("pointalign")
                    and getattr(loaded, attribute, None) is original
                ):
                    setattr(loaded, attribute, wrapped)


def _import_pipeline() -> None:
    import importlib

    for name in {m for m, _, _ in STAGES} | {"pointalign.cli.main", "pointalign.pipeline.align"}:
        importlib.import_module(name)


def once(source: str, target: str) -> dict:
    """One profiled run in this process: {stage: seconds, "total": wall, "exit": code}."""
    sys.path.insert(0, str(REPO / "src"))
    _import_pipeline()
    from pointalign.cli.main import main

    timers = Timers()
    timers.install()
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "T.json"
        began, began_cpu = CLOCK(), time.process_time()
        code = 0
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # the document: written, not this process's answer
                main(["align", source, target, "--json", "-q", "-t", str(out)])
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        main_thread = CLOCK() - began
        total = main_thread if CLOCK is time.perf_counter else time.process_time() - began_cpu
    stages = dict(timers.seconds)
    stages[REST] = main_thread - timers.main_thread
    return {"stages": stages, "spans": dict(timers.spans), "total": total, "exit": code}


def cases(folder: Path) -> list[tuple[str, str, str]]:
    sys.path.insert(0, str(REPO))
    from tests import negative_controls as nc

    real = REPO.parent / "shared" / "realdata"
    bunny = real / "stanford_bunny_scans"
    halves = nc.disjoint_halves().write(folder)
    return [
        ("bun045->bun000 (solved)", str(bunny / "bun045.ply"), str(bunny / "bun000.ply")),
        ("small_gicp LiDAR (solved)", str(real / "small_gicp/source.ply"), str(real / "small_gicp/target.ply")),
        ("bun000 halves (refused)", str(halves[0]), str(halves[1])),
    ]


def _run_json(command: list[str]) -> tuple[dict | None, float]:
    """(the last JSON object printed, the process's wall seconds, or its CPU seconds with --cpu)."""
    began = time.perf_counter()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    done = subprocess.run(command, capture_output=True, text=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall = time.perf_counter() - began
    if CLOCK is not time.perf_counter:
        wall = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    # the answer is the last JSON object: KISS-Matcher writes its warnings to stdout, without a last newline
    start = max(done.stdout.rfind('{"matrix"'), done.stdout.rfind('{"stages"'))
    return (json.loads(done.stdout[start:]) if done.returncode == 0 and start >= 0 else None), wall


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--once", nargs=2, metavar=("SOURCE", "TARGET"), help=argparse.SUPPRESS)
    parser.add_argument("--cpu", action="store_true", help="CPU seconds (thread_time per stage) instead of wall")
    parser.add_argument("--only", default="", help="the cases whose name holds this text")
    args = parser.parse_args()
    global CLOCK
    CLOCK = time.thread_time if args.cpu else time.perf_counter
    if args.once:
        sys.stdout.write(json.dumps(once(*args.once)) + "\n")
        return 0
    me, peers = str(Path(__file__).resolve()), str(Path(__file__).with_name("peers.py"))
    with tempfile.TemporaryDirectory() as folder:
        for name, source, target in cases(Path(folder)):
            if args.only not in name:
                continue
            runs, kiss, kiss_walls, walls = [], [], [], []
            voxel = None
            for _ in range(args.repeat):  # taking turns
                clock = ["--cpu"] if args.cpu else []
                profiled, wall = _run_json([sys.executable, me, "--once", source, target, *clock])
                runs.append(profiled)
                walls.append(wall)
                if voxel is None:
                    voxel = _voxel(target)
                timed, wall = _run_json([sys.executable, peers, "kiss-matcher", source, target, repr(voxel)])
                if timed is not None:
                    kiss.append(timed)
                    kiss_walls.append(wall)
            _print_case(name, [r for r in runs if r], walls, kiss, kiss_walls, voxel)
    return 0


def _voxel(target: str) -> float:
    sys.path.insert(0, str(REPO / "src"))
    from pointalign.io.clouds.formats import read_cloud
    from pointalign.pipeline.clouds.voxels import automatic_voxel

    return float(automatic_voxel(read_cloud(target, "error").points)[0])


def _print_case(
    name: str, runs: list[dict], walls: list[float], kiss: list[dict], kiss_walls: list[float], voxel
) -> None:  # type: ignore[no-untyped-def]
    print(
        f"\n### {name}: pointalign exit {runs[0]['exit'] if runs else '?'}, voxel {voxel:.4g}, medians of {len(runs)}"
    )
    print("| pointalign stage | seconds | share |  | KISS-Matcher stage | seconds |")
    print("|---|---|---|---|---|---|")
    order = list(dict.fromkeys([s for _, _, s in STAGES] + [REST]))
    total = float(np.median([r["total"] for r in runs])) if runs else float("nan")
    rows = [(s, float(np.median([r["stages"].get(s, 0.0) for r in runs]))) for s in order]
    rows = [(s, v) for s, v in rows if v >= 0.0005]
    theirs = [(s, float(np.median([k["timers"][s] for k in kiss]))) for s in KISS_STAGES] if kiss else []
    for i in range(max(len(rows), len(theirs))):
        ours = f"{rows[i][0]} | {rows[i][1]:.3f} | {rows[i][1] / total:.0%}" if i < len(rows) else " | | "
        peer = f"{theirs[i][0]} | {theirs[i][1]:.3f}" if i < len(theirs) else " | "
        print(f"| {ours} |  | {peer} |")
    for span in dict.fromkeys(s for _, _, s in SPANS):
        wall = float(np.median([r["spans"].get(span, 0.0) for r in runs])) if runs else float("nan")
        print(f"| ({span}: wall) | ({wall:.3f}) | |  | | |")
    kiss_sum = sum(v for _, v in theirs)
    print(f"| **in-process end to end** | **{total:.3f}** | |  | **sum of its timers** | **{kiss_sum:.3f}** |")
    print(
        f"| whole process (python -m, imports) | {np.median(walls):.3f} | |  | whole process (peers.py, imports) | "
        f"{np.median(kiss_walls) if kiss_walls else float('nan'):.3f} |"
    )


if __name__ == "__main__":
    raise SystemExit(main())
