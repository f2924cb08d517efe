"""Running fuzz cases through the CLI and judging each outcome.

A case is a mutated file in a folder of its own, and the command that reads it. Cases run in worker
processes (``python -m tests.fuzz.harness``), each under an address-space limit (RLIMIT_AS) and each
case under a timeout: a worker that dies (an abort, memory exhausted in native code) or a case that
hangs is that case's outcome, and a fresh worker takes the next one. Inside a worker the CLI runs
in-process (``pointalign.cli.main.main``), so a case costs its own work, not an interpreter start.

A clean outcome: exit code 0, 1, 2 or 3; no traceback; on exit 2 the message names the file; no
output file left by a failed run and no temporary file ever; within the time limit.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import resource
import select
import shutil
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .corpus import KINDS, SURFACES, build_corpus, case_data
from .surfaces import E57_POINTS, must_refuse

REPO = Path(__file__).resolve().parents[2]
ADDRESS_SPACE = 3 << 30  # per worker: well above what any small case needs, well below the machine
CASE_TIMEOUT_S = 60.0  # a hang, not a slow case: the slowest clean cases take a few seconds
FIFO_TIMEOUT_S = 10.0  # a FIFO is refused at once (stat before open): waiting on one is a hang
CLEAN_CODES = (0, 1, 2, 3)
# Each verdict's kind of uncleanness, the columns of the table by surface.
UNCLEAN_KINDS = ("exit 70 / traceback", "hang / timeout", "killed / memory", "wrong, exit 0", "valid refused", "other")


@dataclass
class Outcome:
    number: int
    base: str
    mutation: str
    code: int | None  # None: the worker died or the case hung
    verdict: str  # "clean" or what was wrong
    elapsed: float
    detail: str = ""
    args: tuple[str, ...] = ()

    @property
    def surface(self) -> str:
        return SURFACES[self.base]


def unclean_kind(verdict: str) -> str:
    """The column of ``verdict`` (not 'clean') in the table by surface."""
    if verdict == "traceback" or (verdict.startswith("exit ") and verdict[5:].isdigit()):
        return "exit 70 / traceback"
    if verdict in ("hang", "slow"):
        return "hang / timeout"
    if verdict.startswith("worker died"):
        return "killed / memory"
    if verdict.startswith("wrong"):
        return "wrong, exit 0"
    if verdict == "valid input refused":
        return "valid refused"
    return "other"


def timeout_of(kind: str) -> float:
    return FIFO_TIMEOUT_S if kind == "fifo" else CASE_TIMEOUT_S


def command(kind: str, number: int, path: Path, folder: Path, corpus: Path) -> tuple[list[str], list[Path]]:
    """(CLI arguments, output paths) of a case."""
    if kind == "fifo":  # the named pipe given as a cloud to info, as a cloud to align, as a trajectory
        if number % 3 == 0:
            return ["info", str(path)], []
        other = corpus / ("cloud.xyz" if number % 3 == 1 else "traj_tum.txt")
        out = folder / "T_out.txt"
        return ["align", str(path), str(other), "-t", str(out), "-q"], [out]
    if kind == "trajectory":  # the mutated estimate against its unmutated self
        out = folder / "T_out.json"
        return ["align", str(path), str(corpus / path.name.removeprefix("fuzz_")), "-t", str(out), "-q"], [out]
    if kind == "image":
        out = folder / "T_out.txt"
        return ["align", str(path), str(corpus / "grey_shifted.png"), "--pairing", "phase", "-t", str(out), "-q"], [out]
    if kind == "cloud":
        if number % 3 == 0:
            return ["info", "--json", str(path)], []
        if number % 3 == 1:
            out = folder / "moved.ply"
            return ["apply", str(corpus / "T.txt"), str(path), "-o", str(out)], [out]
        out = folder / "moved.xyz"
        args = ["align", str(path), str(corpus / "cloud.xyz"), "--pairing", "nearest", "-o", str(out), "-q"]
        return [*args, "--icp-iterations", "10"], [out]
    if kind == "pairs":
        out = folder / "T_out.txt"
        extra = ["--ransac", "--threshold", "1%"] if number % 2 else []
        return ["align", str(path), "-t", str(out), "-q", *extra], [out]
    if kind == "transform":
        out = folder / "moved.xyz"
        return ["apply", str(path), str(corpus / "cloud.xyz"), "-o", str(out)], [out]
    results = folder / "results.jsonl"
    return ["batch", str(path), "--results", str(results), "--junit", str(folder / "j.xml"), "-q"], []


def run_in_process(args: list[str]) -> tuple[int, str, str]:
    """Exit code, stdout and stderr of the CLI run in this process."""
    from pointalign.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main(args)
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
    return code, out.getvalue(), err.getvalue()


def judge(
    kind: str,
    path: Path,
    folder: Path,
    outputs: list[Path],
    code: int,
    err: str,
    elapsed: float,
    valid: bool = False,
    points: int | None = None,
    lie: bool = False,
) -> str:
    """'clean', or what the run did wrong; ``valid``: the case's file is its unmutated seed (it must be read,
    never refused as bad input); ``points``: what ``info --json`` reported; ``lie``: the
    mutation made a file that must be refused (an E57 declaring more points than it holds, a pose not finite)."""
    if code not in CLEAN_CODES:
        return f"exit {code}"
    if "Traceback" in err:
        return "traceback"
    if valid and code == 2:  # exit 1 (a pair that does not register) reads the file and is right
        return "valid input refused"
    if kind == "fifo" and code != 2:
        return f"wrong: a FIFO given, exit {code}"
    if code == 0 and lie:
        return "wrong: exit 0 on a file that must be refused"
    if code == 0 and points is not None and path.suffix == ".e57" and points > E57_POINTS:
        return f"wrong: {points} points read, the binary section holds {E57_POINTS}"
    if code == 0 and any(not o.exists() or o.stat().st_size == 0 for o in outputs):
        return "wrong: exit 0 without its output"
    if code == 2 and kind != "manifest" and str(path) not in err and not any(str(o) in err for o in outputs):
        return "exit 2 without naming the file"
    left = [p for p in os.listdir(folder) if p.startswith(".pointalign-")]
    if left:
        return f"temporary file left: {left[0]}"
    if code not in (0, 3) and any(o.exists() for o in outputs):
        return "output left by a failed run"
    if elapsed > timeout_of(kind):
        return "slow"
    return "clean"


def prepare(
    number: int, seed: int, names: list[str], corpus: dict[str, bytes], corpus_dir: Path, root: Path, mutated=True
):
    """Write case ``number``'s file into a folder of its own; (base, mutation, kind, path, folder, args, outputs).
    Not ``mutated``: the base file as it is (its valid seed)."""
    base, data, mutation = case_data(number, seed, names, corpus)
    if not mutated:
        data, mutation = corpus[base], "none"
    folder = root / f"case{number}"
    folder.mkdir(parents=True, exist_ok=True)
    kind = KINDS[base]
    if kind == "fifo":  # named as what each command expects: a cloud, a cloud, a trajectory
        path = folder / ("fuzz_pipe" + (".ply", ".xyz", ".txt")[number % 3])
        if not path.exists():
            os.mkfifo(path)
    else:
        path = folder / ("fuzz_" + base)
        path.write_bytes(data)
    if kind == "manifest":  # the rows' files, beside the manifest
        for name in ("pairs.csv", "pairs.npy"):
            shutil.copyfile(corpus_dir / name, folder / name)
    args, outputs = command(kind, number, path, folder, corpus_dir)
    return base, mutation, kind, path, folder, args, outputs


def is_seed(base: str, data: bytes, corpus: dict[str, bytes]) -> bool:
    """Whether a mutation left the file as it was (a FIFO never is a valid file)."""
    return KINDS[base] != "fifo" and data == corpus[base]


# -- the worker process -----------------------------------------------------------------------------------------


def info_points(out: str) -> int | None:
    """The point count ``info --json`` printed, if it printed one."""
    try:
        points = json.loads(out).get("points")
    except (ValueError, AttributeError):
        return None
    return points if isinstance(points, int) else None


def worker_main() -> None:
    """Read one JSON case a line on stdin, run it in-process, answer one JSON line on stdout."""
    protocol = os.fdopen(os.dup(1), "w")
    os.dup2(os.open(os.devnull, os.O_WRONLY), 1)  # native code printing to fd 1 must not break the protocol
    import warnings

    warnings.simplefilter("ignore")  # a RuntimeWarning is judged by what the CLI prints, not by Python
    for line in sys.stdin:
        task = json.loads(line)
        os.chdir(task["folder"])
        start = time.monotonic()
        code, out, err = run_in_process(task["args"])
        answer = {"code": code, "err": err[-4000:], "elapsed": time.monotonic() - start, "points": info_points(out)}
        protocol.write(json.dumps(answer) + "\n")
        protocol.flush()


def _limit_address_space() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))
    os.nice(5)


class Worker:
    def __init__(self) -> None:
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO / "src"), str(REPO)])}
        self.process = subprocess.Popen(
            [sys.executable, "-m", "tests.fuzz.harness"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            env=env,
            cwd=REPO,
            text=True,
            preexec_fn=_limit_address_space,
        )

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait()


def run_cases(numbers: list[int], seed: int, root: Path, jobs: int = 1, progress: bool = False) -> list[Outcome]:
    """Run cases ``numbers`` in ``jobs`` workers; every outcome, in case order."""
    corpus_dir = root / "corpus"
    corpus = {name: path.read_bytes() for name, path in build_corpus(corpus_dir).items()}
    names = sorted(KINDS)
    workers: list[Worker | None] = [None] * jobs
    busy: dict[int, tuple[int, Any, float]] = {}
    outcomes: dict[int, Outcome] = {}
    pending = list(numbers)[::-1]
    try:
        # one case per worker at a time; workers answer in any order
        while pending or busy:
            for slot in range(jobs):
                if slot not in busy and pending:
                    number = pending.pop()
                    prepared = prepare(number, seed, names, corpus, corpus_dir, root)
                    worker = workers[slot]
                    if worker is None or worker.process.poll() is not None:
                        worker = workers[slot] = Worker()
                    assert worker.process.stdin is not None
                    task = {"args": prepared[5], "folder": str(prepared[4])}
                    worker.process.stdin.write(json.dumps(task) + "\n")
                    worker.process.stdin.flush()
                    busy[slot] = (number, prepared, time.monotonic())
            streams = {workers[s].process.stdout: s for s in busy}  # type: ignore[union-attr]
            deadline = min(started + timeout_of(p[2]) for _, p, started in busy.values())
            ready, _, _ = select.select(list(streams), [], [], max(0.0, deadline - time.monotonic()))
            now = time.monotonic()
            for slot, (number, prepared, started) in list(busy.items()):
                worker = workers[slot]
                assert worker is not None and worker.process.stdout is not None
                base, mutation, kind, path, folder, args, outputs = prepared
                shown = tuple(a.replace(str(root), "$CASES") for a in args)
                if worker.process.stdout in ready:
                    line = worker.process.stdout.readline()
                    if line:
                        answer = json.loads(line)
                        valid = is_seed(base, path.read_bytes() if kind != "fifo" else b"", corpus)
                        verdict = judge(
                            kind,
                            path,
                            folder,
                            outputs,
                            answer["code"],
                            answer["err"],
                            answer["elapsed"],
                            valid,
                            answer["points"],
                            must_refuse(mutation),
                        )
                        lines = answer["err"].strip().splitlines()
                        detail = lines[0][:300] if lines else ""
                        outcomes[number] = Outcome(
                            number, base, mutation, answer["code"], verdict, answer["elapsed"], detail, shown
                        )
                    else:
                        code = worker.process.wait()
                        verdict = f"worker died ({code})"
                        outcomes[number] = Outcome(number, base, mutation, None, verdict, now - started, "", shown)
                        workers[slot] = None
                elif now - started >= timeout_of(kind):
                    worker.stop()
                    workers[slot] = None
                    outcomes[number] = Outcome(number, base, mutation, None, "hang", now - started, "", shown)
                else:
                    continue
                del busy[slot]
                if outcomes[number].verdict == "clean":
                    shutil.rmtree(folder, ignore_errors=True)
                if progress and len(outcomes) % 100 == 0:
                    counts = Counter(o.verdict for o in outcomes.values())
                    print(f"{len(outcomes)} cases: {dict(counts)}", file=sys.stderr, flush=True)
    finally:
        for worker in workers:
            if worker is not None:
                worker.stop()
    return [outcomes[n] for n in numbers]


def table(outcomes: list[Outcome]) -> str:
    """The campaign's table: cases, clean exits by code, anything else."""
    clean = [o for o in outcomes if o.verdict == "clean"]
    codes = Counter(o.code for o in clean)
    lines = ["| cases | clean | exit 0 | exit 1 | exit 2 | exit 3 | anything else |", "|---|---|---|---|---|---|---|"]
    other = Counter(o.verdict for o in outcomes if o.verdict != "clean")
    lines.append(
        f"| {len(outcomes)} | {len(clean)} | {codes[0]} | {codes[1]} | {codes[2]} | {codes[3]} | "
        + (", ".join(f"{n} {v}" for v, n in other.most_common()) or "none")
        + " |"
    )
    lines += ["", surface_table(outcomes)]
    by_base = Counter((o.base, o.verdict == "clean") for o in outcomes)
    lines += ["", "| base file | cases | clean |", "|---|---|---|"]
    for base in sorted({o.base for o in outcomes}):
        total = by_base[(base, True)] + by_base[(base, False)]
        lines.append(f"| {base} | {total} | {by_base[(base, True)]} |")
    return "\n".join(lines)


def surface_table(outcomes: list[Outcome]) -> str:
    """Cases, clean and unclean by kind for each surface (the order of SURFACES), then the total."""
    surfaces = list(dict.fromkeys(SURFACES.values()))
    header = ["surface", "cases", "clean", *UNCLEAN_KINDS]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for name in [*surfaces, "total"]:
        chosen = [o for o in outcomes if name in ("total", o.surface)]
        if not chosen and name != "total":
            continue
        kinds = Counter(unclean_kind(o.verdict) for o in chosen if o.verdict != "clean")
        clean = sum(o.verdict == "clean" for o in chosen)
        cells = [name, str(len(chosen)), str(clean), *(str(kinds[k]) for k in UNCLEAN_KINDS)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    worker_main()
