"""`--help` a user can read (issue #24): align's options in sections by concern, nothing past 80 columns on an
80-column terminal, examples that fit, and choices in any case."""

from __future__ import annotations

import pytest

from .conftest import SAMPLE_DATA

COMMANDS = ["", "align", "apply", "check", "batch", "info", "register", "demo"]


@pytest.mark.parametrize("command", COMMANDS)
def test_help_fits_80_columns(cli, monkeypatch, command):
    monkeypatch.setenv("COLUMNS", "80")
    run = cli(*([command] if command else []), "--help")
    assert run.code == 0, run.err
    long = [line for line in run.out.splitlines() if len(line) > 80]
    assert long == []


def test_align_help_is_in_sections(cli, monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")
    text = cli("align", "--help").out
    sections = [
        "Estimation:",
        "Robust estimation (RANSAC):",
        "Two clouds: features:",
        "Two clouds: ICP:",
        "Two clouds: verification:",
        "Survey (matched pairs):",
        "Gates (exit 3 when one fails):",
        "Outputs:",
        "Trajectories (TUM, KITTI, EuRoC):",
        "General:",
    ]
    places = [text.index(f"\n{title}\n") for title in sections]
    assert places == sorted(places)
    assert "Other options:" not in text  # every option has its section
    ransac = text[text.index("Robust estimation (RANSAC):") : text.index("Two clouds: features:")]
    assert "--threshold" in ransac and "--seed" in ransac and "--voxel" not in ransac
    assert "Examples:" in text


def test_a_new_option_is_never_hidden():
    import click

    from pointalign.cli.parsing.sectioned_help import SectionedCommand

    command = SectionedCommand(
        "x", params=[click.Option(["--a"], help="A."), click.Option(["--b"], help="B.")], sections=[("S", ("a",))]
    )
    text = command.get_help(click.Context(command))
    assert text.index("S:") < text.index("--a") < text.index("Other options:") < text.index("--b")


@pytest.mark.parametrize("spelling", ["similarity", "Similarity", "SIMILARITY"])
def test_choices_take_any_case(cli, spelling):
    run = cli("align", SAMPLE_DATA / "control_points_3d.csv", "--model", spelling, "--json", "-q")
    assert run.code == 0, run.err
    assert '"model": "similarity"' in run.out
