"""Registration you can trust, against the peers: every real pair of ../shared/realdata with ground truth and
every negative control of tests/negative_controls.py, in the same run and the same table, with
- pointalign: `pointalign align S T --json` with default settings, its own process;
- Open3D's tutorial pipeline (voxel grid, FPFH, RANSAC on feature matches, point-to-plane ICP) and
- KISS-Matcher (ICRA 2025, `kiss_matcher` 1.0.2) as its examples call it, alone and refined by small_gicp's
  GICP (the pairing issue #26 measures against),
the peers at pointalign's voxel (the document's `pairing_detail.voxel`, else the automatic voxel), each in
its own process (benchmarks/peers.py), so that a crash is recorded as `crashed`, not the end of the run.

Per case and tool: the outcome (right / wrong / inexact / refused / crashed; judged by
registration_cases.judge), rotation and translation error, wall and CPU seconds of the whole process (the
median of ``--repeat`` runs taking turns). Totals per tool: confident wrong, negatives refused, solvable
solved, and the median ratio of pointalign's wall and CPU time to each peer's over the cases both ran.
Open3D cannot refuse; KISS-Matcher refuses when its solution is not `valid` or has < 5 final inliers.

    python benchmarks/bench_registration.py [--only NAME] [--peers open3d,kiss-matcher,kiss-matcher+gicp]
        [--repeat N] [--jobs N]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from common import pointalign_command
from registration_cases import Case, control_cases, errors, judge, real_cases

PEERS_SCRIPT = Path(__file__).with_name("peers.py")
TIMEOUT_S = 900


@dataclass
class Outcome:
    judged: str = "-"
    rotation: float | None = None
    translation: float | None = None
    walls: list[float] = field(default_factory=list)
    cpus: list[float] = field(default_factory=list)
    note: str = ""

    @property
    def wall(self) -> float:
        return float(np.median(self.walls)) if self.walls else float("nan")

    @property
    def cpu(self) -> float:
        return float(np.median(self.cpus)) if self.cpus else float("nan")


def timed_process(command: list[str]) -> tuple[subprocess.CompletedProcess | None, float, float]:
    """(the finished process or None on timeout, wall seconds, CPU seconds of it and the children it waited
    for). ``os.wait4`` gives this child's own rusage, so cases may run side by side (``--jobs``)."""
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        begin = time.perf_counter()
        child = subprocess.Popen(command, stdout=out, stderr=err, text=True)
        killer = threading.Timer(TIMEOUT_S, child.kill)
        killer.start()
        _, status, usage = os.wait4(child.pid, 0)
        killer.cancel()
        child.returncode = os.waitstatus_to_exitcode(status)  # wait4 reaped it: Popen must not wait again
        wall = time.perf_counter() - begin
        out.seek(0)
        err.seek(0)
        done = subprocess.CompletedProcess(command, child.returncode, out.read(), err.read())
    if wall >= TIMEOUT_S:
        return None, wall, usage.ru_utime + usage.ru_stime
    return done, wall, usage.ru_utime + usage.ru_stime


def run_pointalign(case: Case) -> tuple[dict | None, str, float, float, int]:
    command = [*pointalign_command(), "align", str(case.source), str(case.target), "--json", "-q"]
    done, wall, cpu = timed_process([*command, "--model", case.model, *case.extra])
    if done is None:
        return None, "timeout", wall, cpu, -1
    try:
        document = json.loads(done.stdout)
    except json.JSONDecodeError:
        document = None
    reason = done.stderr.strip().splitlines()[-1] if done.stderr.strip() else ""
    return document, reason, wall, cpu, done.returncode


def judge_pointalign(case: Case, document: dict | None, code: int, extent: float) -> tuple[str, np.ndarray | None]:
    found = np.array(document["transform"]["matrix"]) if document and "transform" in document else None
    if code < 0:
        return ("crashed" if code != -1 else "timeout"), None
    if code not in (0, 1):
        return f"exit {code}", found
    return judge(case, code == 1, found if code == 0 else None, extent), found


def run_peer(peer: str, case: Case, voxel: float) -> tuple[dict | None, str, float, float]:
    command = [sys.executable, str(PEERS_SCRIPT), peer, str(case.source), str(case.target), repr(voxel)]
    done, wall, cpu = timed_process(command)
    if done is None:
        return None, "timeout", wall, cpu
    if done.returncode < 0:
        return None, f"crashed (signal {-done.returncode})", wall, cpu
    if done.returncode != 0:
        last = done.stderr.strip().splitlines()[-1] if done.stderr.strip() else ""
        return None, f"error: {last[:120]}", wall, cpu
    # KISS-Matcher writes its warnings to stdout, without a last newline: the answer is what follows them
    start = done.stdout.rfind('{"matrix"')
    if start < 0:
        return None, f"error: no answer on stdout ({done.stdout.strip()[-120:]!r})", wall, cpu
    return json.loads(done.stdout[start:]), "", wall, cpu


def voxel_of(document: dict | None, target_points: np.ndarray) -> float:
    from pointalign.pipeline.clouds.voxels import automatic_voxel

    voxel = ((document or {}).get("pairing_detail") or {}).get("voxel")
    return float(voxel) if voxel else float(automatic_voxel(target_points)[0])


def measure(case: Case, peers: list[str], repeat: int) -> dict[str, Outcome]:
    """Each tool ``repeat`` times, taking turns; the outcome of the first run (pointalign is deterministic)."""
    from pointalign.core.geometry.sampling import bounding_diagonal
    from pointalign.io.clouds.formats import read_cloud

    target_points = read_cloud(str(case.target), "error").points
    extent = bounding_diagonal(target_points)
    outcomes = {tool: Outcome() for tool in ["pointalign", *peers]}
    voxel = None
    for run in range(repeat):
        document, reason, wall, cpu, code = run_pointalign(case)
        ours = outcomes["pointalign"]
        ours.walls.append(wall)
        ours.cpus.append(cpu)
        if run == 0:
            ours.judged, found = judge_pointalign(case, document, code, extent)
            verdict = ((document or {}).get("verification") or {}).get("verdict", "")
            ours.note = verdict if code == 0 else reason[:160]
            if found is not None and case.truth is not None:
                ours.rotation, ours.translation = errors(found, case.truth)
            voxel = voxel_of(document, target_points)
        for peer in peers:
            if case.model != "rigid":
                continue  # the peers estimate rigid motions only
            result, failure, wall, cpu = run_peer(peer, case, voxel)
            theirs = outcomes[peer]
            theirs.walls.append(wall)
            theirs.cpus.append(cpu)
            if run > 0:
                continue
            if result is None:
                theirs.judged = failure.split(":")[0].split(" (")[0]
                theirs.note = failure
                continue
            found = None if result["matrix"] is None else np.array(result["matrix"])
            theirs.judged = judge(case, result["refused"], found, extent)
            theirs.note = result["reason"]
            if found is not None and case.truth is not None:
                theirs.rotation, theirs.translation = errors(found, case.truth)
    return outcomes


def _cell(outcome: Outcome) -> str:
    if outcome.judged == "-":
        return "- | - | - | - | -"
    rot = "-" if outcome.rotation is None else f"{outcome.rotation:.2f}"
    trans = "-" if outcome.translation is None else f"{outcome.translation:.3g}"
    return f"{outcome.judged} | {rot} | {trans} | {outcome.wall:.1f} | {outcome.cpu:.1f}"


def totals(cases: list[Case], rows: list[dict[str, Outcome]], tools: list[str]) -> list[str]:
    lines = []
    for tool in tools:
        ran = [(c, r[tool]) for c, r in zip(cases, rows, strict=True) if r[tool].judged != "-"]
        negatives = [o for c, o in ran if c.negative]
        solvable = [o for c, o in ran if not c.negative]
        counts = {k: sum(o.judged == k for _, o in ran) for k in ("crashed", "error", "timeout")}
        line = (
            f"{tool}: {len(ran)} cases; confident wrong {sum(o.judged == 'wrong' for _, o in ran)}; "
            f"negatives refused {sum(o.judged == 'refused' for o in negatives)}/{len(negatives)}; "
            f"solvable solved {sum(o.judged == 'right' for o in solvable)}/{len(solvable)}; "
            + ", ".join(f"{k} {v}" for k, v in counts.items())
        )
        if tool != "pointalign":
            both = [r for r in rows if r[tool].walls and r["pointalign"].walls]
            wall = np.median([r["pointalign"].wall / r[tool].wall for r in both]) if both else float("nan")
            cpu = np.median([r["pointalign"].cpu / r[tool].cpu for r in both]) if both else float("nan")
            line += f"; median pointalign/{tool}: wall {wall:.2f}x, CPU {cpu:.2f}x over {len(both)} cases"
        lines.append(line)
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", help="run the cases whose name contains this")
    parser.add_argument("--peers", default="open3d,kiss-matcher,kiss-matcher+gicp", help="comma-separated; '' for none")
    parser.add_argument("--repeat", type=int, default=1, help="runs per tool, taking turns (medians)")
    parser.add_argument("--jobs", type=int, default=1, help="cases side by side (each case's tools take turns)")
    parser.add_argument("--no-open3d", action="store_true", help="the peers without Open3D (as before --peers)")
    args = parser.parse_args()
    peers = [p for p in args.peers.split(",") if p and not (args.no_open3d and p == "open3d")]
    tools = ["pointalign", *peers]
    with tempfile.TemporaryDirectory() as folder:
        cases = real_cases() + control_cases(Path(folder))
        if args.only:
            cases = [c for c in cases if args.only in c.name]
        head = " | ".join(f"{t} | rot° | trans | wall s | CPU s" for t in tools)
        print(f"| case | negative? | {head} |")
        print("|---|---|" + "---|" * (5 * len(tools)))
        rows = []
        with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            measured = pool.map(lambda case: measure(case, peers, args.repeat), cases)
            for case, outcome in zip(cases, measured, strict=True):  # in order, each as soon as it is there
                rows.append(outcome)
                cells = " | ".join(_cell(outcome[t]) for t in tools)
                print(f"| {case.name} | {'yes' if case.negative else 'no'} | {cells} |", flush=True)
                for tool in tools:
                    if outcome[tool].note and outcome[tool].judged not in ("right", "-"):
                        print(f"<!-- {case.name} {tool}: {outcome[tool].note} -->", flush=True)
        print()
        for line in totals(cases, rows, tools):
            print(f"- {line}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
