"""benchmarks/bench_arun_table1.py quotes Arun et al. (1987) Table I as the paper prints it."""

from __future__ import annotations

import importlib
import sys

import numpy as np

from .conftest import REPO

# Issue #10, from the paper: VAX 11/780 ms, SVD / quaternion / iterative (iterations).
PAPER = {
    3: (54.6, 26.6, 126.8, 25),
    7: (41.6, 32.4, 108.2, 12),
    11: (37.0, 41.0, 105.2, 8),
    16: (39.4, 45.6, 94.2, 5),
    20: (40.4, 45.2, 135.0, 6),
    30: (44.2, 48.3, 111.0, 6),
}


def test_table_one_figures_cube_and_iterative_column(monkeypatch, capsys):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    sys.modules.pop("bench_arun_table1", None)
    bench = importlib.import_module("bench_arun_table1")
    assert bench.PAPER_VAX_MS == PAPER
    cube = bench.cube_points(np.random.default_rng(0), 20000)
    assert cube.min() >= -3.0 and cube.max() <= 3.0 and cube.min() < -2.99 and cube.max() > 2.99
    monkeypatch.setattr(bench, "TRIALS", 2)
    monkeypatch.setattr(bench, "median_time", lambda function, repeat=7: 0.0)
    bench.main()
    out = capsys.readouterr().out
    assert "VAX iter" in out
    row = next(line for line in out.splitlines() if line.strip().startswith("3 |"))
    assert "54.6" in row and "26.6" in row and "126.8" in row and "(25)" in row
