"""Every command of the README, and of every ```sh block in docs/, runs as written, in order, in a temporary copy
of the sample data (later examples read what earlier ones wrote, as a reader following along would). A
command's expected exit code is the one its comment names (`# exit 3`), else 0. A docs line whose comment says
`(placeholder)` names files of the reader's own, and one saying `(not run: why)` would change the machine
(a shell's start-up files); neither is run; a line piping into a program this machine does
not have (jq) is not run either."""

import os
import re
import shutil
import subprocess
import sys

import pytest

from tests.conftest import REPO

EXPECTED = re.compile(r"#.*\bexit (\d+)")
PLACEHOLDER = re.compile(r"#.*\((placeholder|not run)\b")
DOCS = sorted(path.name for path in (REPO / "docs").glob("*.md") if "```sh" in path.read_text())
# Pages whose commands take more than 5 s of CPU (registrations): `make test-long` runs them (docs/ci.md).
LONG_PAGES = {"cli.md", "commands.md", "phase.md"}


def _commands(page: str = "README.md") -> list[str]:
    text = (REPO / page).read_text()
    commands = []
    for block in re.findall(r"```sh\n(.*?)```", text, flags=re.S):
        for line in block.splitlines():
            line = line.strip()
            if line.startswith("mkdir ") or (
                "pointalign" in line and not line.startswith(("make ", "#")) and not PLACEHOLDER.search(line)
            ):
                commands.append(line)
    return commands


def _programs_here(command: str) -> bool:
    """Every program the line pipes through is installed (a docs example may use jq)."""
    code = command.split("#", 1)[0]
    return all(shutil.which(part.split()[0]) for part in code.split("|")[1:] if part.strip())


@pytest.mark.long  # about 45 commands, registrations among them: two minutes of CPU
def test_readme_commands_run_in_order(tmp_path):
    commands = _commands()
    assert len(commands) >= 40
    _run_in_order(commands, tmp_path)
    # A reader who runs them in the clone leaves nothing git would list: every output is under out/ (ignored).
    left = sorted(p.name for p in tmp_path.iterdir() if p.name not in ("sample_data", "bin", "out"))
    assert left == []
    shipped = sorted(str(p.relative_to(REPO)) for p in (REPO / "sample_data").rglob("*"))
    assert sorted(str(p.relative_to(tmp_path)) for p in (tmp_path / "sample_data").rglob("*")) == shipped
    assert "/out/" in (REPO / ".gitignore").read_text().splitlines() and any((tmp_path / "out").iterdir())


@pytest.mark.parametrize("page", [pytest.param(p, marks=pytest.mark.long) if p in LONG_PAGES else p for p in DOCS])
def test_docs_commands_run_in_order(tmp_path, page):
    commands = [c for c in _commands(f"docs/{page}") if _programs_here(c)]
    assert commands, page
    _run_in_order(commands, tmp_path)


def _run_in_order(commands: list[str], tmp_path) -> None:  # type: ignore[no-untyped-def]
    shutil.copytree(REPO / "sample_data", tmp_path / "sample_data")
    shim = tmp_path / "bin"
    shim.mkdir()
    (shim / "pointalign").write_text(f'#!/bin/sh\nexec "{sys.executable}" -m pointalign "$@"\n')
    (shim / "pointalign").chmod(0o755)
    env = dict(os.environ, PATH=f"{shim}{os.pathsep}{os.environ['PATH']}")
    failures = []
    for command in commands:
        found = EXPECTED.search(command)
        expected = int(found.group(1)) if found else 0
        run = subprocess.run(
            ["bash", "-c", "set -o pipefail; " + command], cwd=tmp_path, env=env, capture_output=True, text=True,
            timeout=600,
        )
        if run.returncode != expected:
            failures.append(f"{command}\n  -> exit {run.returncode}, expected {expected}: {run.stderr.strip()[-300:]}")
    assert not failures, "\n".join(failures)


def test_readme_starts_with_the_two_commands():
    text = (REPO / "README.md").read_text()
    first_block = re.search(r"```sh\n(.*?)```", text, flags=re.S).group(1)
    assert first_block.splitlines()[0].startswith("make demo") and first_block.splitlines()[1].startswith("make test")


def test_readme_links_resolve():
    text = (REPO / "README.md").read_text()
    for target in re.findall(r"\]\(([^)#]+)\)", text):
        if not target.startswith("http"):
            assert (REPO / target).exists(), target
