"""The fuzz suite's quick seed set, part of the normal test run (``make fuzz`` runs thousands).

Most cases run in-process (the ``cli`` fixture), each under an alarm; a few run through the harness's
worker processes, under an address-space limit and a timeout, as ``make fuzz`` runs them all."""

from __future__ import annotations

import os
import signal

import pytest

from .corpus import KINDS, build_corpus
from .harness import judge, prepare, run_cases

SEED = 0
PER_BASE = 4
NAMES = sorted(KINDS)
# Cases that found defects once (seed, number): they stay in the quick set.
FOUND = [(0, 5), (0, 109), (0, 560), (1, 124), (1, 677), (23, 6092), (23, 6645), (23, 7911), (31, 2383)]


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("corpus")
    return folder, {name: path.read_bytes() for name, path in build_corpus(folder).items()}


def _alarm(signum, frame):
    raise TimeoutError("the case ran past its alarm")


@pytest.mark.parametrize(
    ("seed", "number"), [(SEED, n) for n in range(PER_BASE * len(NAMES))] + FOUND, ids=lambda v: str(v)
)
def test_mutated_file_gives_a_clean_outcome(cli, corpus, tmp_path, monkeypatch, seed, number):
    folder, data = corpus
    base, mutation, kind, path, case_folder, args, outputs = prepare(number, seed, NAMES, data, folder, tmp_path)
    monkeypatch.chdir(case_folder)
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(60)
    try:
        run = cli(*args)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    verdict = judge(kind, path, case_folder, outputs, run.code, run.err, 0.0)
    assert verdict == "clean", f"{base} ({mutation}): {verdict}: {run.err[-600:]}"


def test_worker_processes_bound_memory_and_time(tmp_path):
    """A few cases the way ``make fuzz`` runs them: worker processes under RLIMIT_AS, a timeout per case."""
    numbers = list(range(1000, 1000 + len(NAMES)))  # one of each base file
    outcomes = run_cases(numbers, SEED, tmp_path, jobs=2)
    assert [o.verdict for o in outcomes] == ["clean"] * len(numbers), [o for o in outcomes if o.verdict != "clean"]
    assert not [p for p in os.listdir(tmp_path) if p.startswith("case")]  # clean cases leave nothing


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
