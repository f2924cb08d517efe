"""`pointalign demo` (issue #24): `-q` prints its one final line, and the outliers are named by their ids."""

from __future__ import annotations


def test_quiet_demo_prints_its_last_line(cli, tmp_path):
    run = cli("demo", "--out", tmp_path / "demo", "-q")
    assert run.code == 0, run.err
    lines = run.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pointalign demo: 3 jobs within their known truths")
    assert str(tmp_path / "demo") in lines[0]
    assert len(run.out.strip().splitlines()) == 4  # the matrix, as before


def test_demo_names_outliers_by_id(cli, tmp_path):
    run = cli("demo", "--out", tmp_path / "demo")
    assert run.code == 0, run.err
    text = " ".join(run.err.split())
    assert "outliers RANSAC set aside (CP006, CP018, CP027, CP034)" in text
    assert "(row 5, row 20)" in text  # the 2-D sample has no ids: its data rows, as its comment counts them
