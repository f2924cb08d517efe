"""The fuzz suite's quick seed set, part of the normal test run (``make fuzz`` runs thousands).

Most cases run in-process (the ``cli`` fixture), each under an alarm; a few run through the harness's
worker processes, under an address-space limit and a timeout, as ``make fuzz`` runs them all."""

from __future__ import annotations

import os
import signal

import pytest

from .corpus import ISSUE_11_NAMES, KINDS, SURFACES, build_corpus
from .harness import info_points, judge, prepare, run_cases, surface_table
from .surfaces import FIFO, must_refuse

SEED = 0
PER_BASE = 4
NAMES = sorted(KINDS)
# Cases that found defects once (seed, number), numbered over the base files of the time: they stay in the quick set.
FOUND = [(0, 5), (0, 109), (0, 560), (1, 124), (1, 677), (23, 6092), (23, 6645), (23, 7911), (31, 2383)]


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("corpus")
    return folder, {name: path.read_bytes() for name, path in build_corpus(folder).items()}


class CaseHung(BaseException):
    """Not an OSError (TimeoutError is one): no reader's error handling can turn a hang into a clean exit 2."""


def _alarm(signum, frame):
    raise CaseHung("the case ran past its alarm")


def _run(cli, case_folder, monkeypatch, args, seconds=60):
    monkeypatch.chdir(case_folder)
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(seconds)
    try:
        return cli(*args)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


# Found by the fuzz of issue #25 over today's surfaces: an E57 XML declaration with an unknown encoding (was a
# LookupError, exit 70; io/clouds/survey_formats/e57_guard.py now refuses it, exit 2).
FOUND_25 = [(0, 1069)]
CASES = [(SEED, n, NAMES) for n in range(PER_BASE * len(NAMES))] + [(s, n, ISSUE_11_NAMES) for s, n in FOUND]
CASES += [(s, n, NAMES) for s, n in FOUND_25]


@pytest.mark.parametrize(
    ("seed", "number", "names"), CASES, ids=lambda v: str(v) if isinstance(v, int) else f"of{len(v)}"
)
def test_mutated_file_gives_a_clean_outcome(cli, corpus, tmp_path, monkeypatch, seed, number, names):
    folder, data = corpus
    base, mutation, kind, path, case_folder, args, outputs = prepare(number, seed, names, data, folder, tmp_path)
    run = _run(cli, case_folder, monkeypatch, args)
    points, lie = info_points(run.out), must_refuse(mutation)
    verdict = judge(kind, path, case_folder, outputs, run.code, run.err, 0.0, points=points, lie=lie)
    assert verdict == "clean", f"{base} ({mutation}): {verdict}: {run.err[-600:]}"


@pytest.mark.parametrize("base", [n for n in NAMES if n != FIFO])
def test_every_valid_seed_is_accepted(cli, corpus, tmp_path, monkeypatch, base):
    """Each base file unmutated, through its case's command: read, not refused (exit 2 is 'valid input refused')."""
    folder, data = corpus
    number = NAMES.index(base)  # the first case of this base
    prepared = prepare(number, SEED, NAMES, data, folder, tmp_path, mutated=False)
    _, _, kind, path, case_folder, args, outputs = prepared
    run = _run(cli, case_folder, monkeypatch, args)
    verdict = judge(kind, path, case_folder, outputs, run.code, run.err, 0.0, True, info_points(run.out))
    assert verdict == "clean", f"{base}: {verdict}: {run.err[-600:]}"


@pytest.mark.parametrize("use", [0, 1, 2], ids=["info", "align-cloud", "align-trajectory"])
def test_a_fifo_case_is_refused_at_once(cli, corpus, tmp_path, monkeypatch, use):
    folder, data = corpus
    number = NAMES.index(FIFO) + use * len(NAMES)  # number % 3 picks the command; len(NAMES) is not a multiple of 3
    number = next(n for n in range(number, number + 3 * len(NAMES), len(NAMES)) if n % 3 == use)
    _, _, kind, path, case_folder, args, outputs = prepare(number, SEED, NAMES, data, folder, tmp_path)
    run = _run(cli, case_folder, monkeypatch, args, seconds=20)
    assert judge(kind, path, case_folder, outputs, run.code, run.err, 0.0) == "clean", run.err
    assert "FIFO" in run.err, run.err


def test_worker_processes_bound_memory_and_time(tmp_path):
    """A few cases the way ``make fuzz`` runs them: worker processes under RLIMIT_AS, a timeout per case."""
    numbers = list(range(1000, 1000 + len(NAMES)))  # one of each base file
    outcomes = run_cases(numbers, SEED, tmp_path, jobs=2)
    assert [o.verdict for o in outcomes] == ["clean"] * len(numbers), [o for o in outcomes if o.verdict != "clean"]
    assert not [p for p in os.listdir(tmp_path) if p.startswith("case")]  # clean cases leave nothing
    rows = {line.split(" | ")[0].lstrip("| ") for line in surface_table(outcomes).splitlines()[2:]}
    assert rows == {*SURFACES.values(), "total"}  # every surface by name, E57, trajectory, image and FIFO with them


def test_judge_flags_what_is_not_clean(tmp_path):
    path = tmp_path / "f.ply"
    out = tmp_path / "o.ply"
    assert judge("cloud", path, tmp_path, [out], 70, "", 0.1) == "exit 70"
    assert judge("cloud", path, tmp_path, [out], 2, "Traceback (most recent call last)", 0.1) == "traceback"
    assert judge("cloud", path, tmp_path, [out], 2, "pointalign: error: bad", 0.1).startswith("exit 2 without")
    out.write_text("partial")
    assert judge("cloud", path, tmp_path, [out], 2, f"{path}: bad", 0.1) == "output left by a failed run"
    (tmp_path / ".pointalign-abc").write_text("")
    assert judge("cloud", path, tmp_path, [], 0, "", 0.1).startswith("temporary file left")


def test_judge_flags_a_valid_file_refused_and_a_silent_success(tmp_path):
    path, out = tmp_path / "f.png", tmp_path / "T.txt"
    assert judge("image", path, tmp_path, [out], 2, f"{path}: bad", 0.1, valid=True) == "valid input refused"
    assert judge("image", path, tmp_path, [out], 0, "", 0.1) == "wrong: exit 0 without its output"
    assert judge("fifo", path, tmp_path, [], 0, "", 0.1) == "wrong: a FIFO given, exit 0"
    e57 = tmp_path / "fuzz_scan.e57"
    assert judge("cloud", e57, tmp_path, [], 0, "", 0.1, points=201).startswith("wrong: 201 points read")
    assert judge("cloud", e57, tmp_path, [], 0, "", 0.1, points=150) == "clean"
    assert judge("cloud", e57, tmp_path, [], 0, "", 0.1, lie=True).startswith("wrong: exit 0 on a file")
    assert judge("cloud", e57, tmp_path, [], 2, f"{e57}: bad", 0.1, lie=True) == "clean"
    assert judge("fifo", path, tmp_path, [], 2, f"{path}: not a regular file (FIFO)", 11.0) == "slow"
