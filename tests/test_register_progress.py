"""``pointalign register``'s progress on stderr: a bar on a terminal, one line per edge everywhere."""

import pytest

from tests.conftest import SAMPLE_DATA, run_process
from tests.test_cli_ux import in_terminal

TWO = [SAMPLE_DATA / "scans" / f"scan_{k}.ply" for k in (0, 1)]


@pytest.mark.long
def test_a_bar_with_the_pair_and_its_stage_on_a_terminal():
    shown = in_terminal("register", *TWO, columns=160)
    assert shown.code == 0, shown.err
    assert "[1/1] scan_1 -> scan_0: edge, fitness" in shown.err  # the edge's line stays above the bar
    assert "edges" in shown.err and "0/1" in shown.err  # the bar, counting the edges
    assert "scan_1 -> scan_0: RANSAC" in shown.err and "scan_1 -> scan_0: ICP level 2/2" in shown.err
    assert "scan 2/2: grid, normals, FPFH" in shown.err  # each scan's features, before the pairs


@pytest.mark.long
def test_piped_one_line_per_edge_and_quiet_nothing():
    piped = run_process("register", *TWO)
    assert piped.code == 0, piped.err
    lines = [line for line in piped.err.splitlines() if line.startswith("[")]
    assert len(lines) == 1 and lines[0].startswith("[1/1] scan_1 -> scan_0: edge, fitness")
    assert "RANSAC" not in piped.err and "\x1b[" not in piped.err
    quiet = in_terminal("-q", "register", *TWO)
    assert quiet.code == 0 and quiet.err == ""
