"""The surveyor's block on stderr for those who ask for it (issue #24: the README's first command printed 34
lines), a Helmert line only for the small angles it is written for, no 'vertical' for 2-D fits, and no
null or None in a cell a person reads."""

from __future__ import annotations

from .conftest import SAMPLE_DATA


def test_a_plain_fit_prints_the_summary_only(cli):
    run = cli("align", SAMPLE_DATA / "control_points_3d.csv")
    assert run.code == 0, run.err
    assert "uncertainty" not in run.err and "points, worst first" not in run.err
    assert len(run.err.splitlines()) <= 16
    verbose = cli("align", SAMPLE_DATA / "control_points_3d.csv", "-v")
    assert "uncertainty (Gauss-Markov)" in verbose.err and "points, worst first" in verbose.err


def test_a_survey_prints_its_block_and_helmert_for_small_angles(cli):
    run = cli("align", SAMPLE_DATA / "control_points_survey.csv", "--sigma", "0.005", "--robust", "snooping")
    assert run.code == 0, run.err
    assert "uncertainty (Gauss-Markov)" in run.err and "helmert (position_vector)" in run.err
    turned = cli("align", SAMPLE_DATA / "control_points_3d.csv", "-v")  # 37.5 degrees: no datum shift
    assert "uncertainty (Gauss-Markov)" in turned.err and "helmert (" not in turned.err


def test_two_dimensional_fits_have_no_vertical(cli, tmp_path):
    run = cli("align", SAMPLE_DATA / "control_points_2d.csv", "-v", "--report", tmp_path / "r.html")
    assert run.code == 0, run.err
    table = run.err[run.err.index("points, worst first") :]
    assert "vert" not in table and " dist " in table
    page = (tmp_path / "r.html").read_text()
    survey = page[page.index("Points, worst first") :]
    assert "<th>vertical</th>" not in survey and "<th>distance</th>" in survey


def test_no_null_in_a_cell(cli, tmp_path):
    run = cli("align", SAMPLE_DATA / "control_points_3d.csv", "-v", "--report", tmp_path / "r.html")
    assert run.code == 0, run.err
    assert "null" not in run.err and "None" not in run.err
    page = (tmp_path / "r.html").read_text()
    for cell in ("<td>null</td>", "<td>None</td>", "> null<", ">None<"):
        assert cell not in page, cell


def test_no_number_is_cut_at_80_columns(monkeypatch):
    """On an 80-column terminal the points table keeps every number whole (rich cut them with an ellipsis)."""
    import io
    import json
    import sys

    from pointalign import align
    from pointalign.cli.rendering.survey_render import print_survey

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    document = align(SAMPLE_DATA / "control_points_survey.csv", sigma=0.005, robust="snooping").to_dict()
    document = json.loads(json.dumps(document))
    screen = Terminal()
    monkeypatch.setattr(sys, "stderr", screen)
    monkeypatch.setenv("COLUMNS", "80")
    print_survey(document)
    import re

    text = re.sub(r"\x1b\[[0-9;?]*[a-zA-Z]", "", screen.getvalue())  # the terminal's colours
    assert "…" not in text and "CP011" in text
    assert max(len(line) for line in text.splitlines()) <= 80
