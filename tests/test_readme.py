"""Every command of the README runs as written, in order, in a temporary copy of the sample data (later
examples read what earlier ones wrote, as a reader following along would). A command's expected exit code
is the one its comment names (`# exit 3`), else 0."""

import os
import re
import shutil
import subprocess
import sys

from tests.conftest import REPO

EXPECTED = re.compile(r"#.*\bexit (\d+)")


def _commands() -> list[str]:
    text = (REPO / "README.md").read_text()
    commands = []
    for block in re.findall(r"```sh\n(.*?)```", text, flags=re.S):
        for line in block.splitlines():
            line = line.strip()
            if "pointalign" in line and not line.startswith("make "):
                commands.append(line)
    return commands


def test_readme_commands_run_in_order(tmp_path):
    commands = _commands()
    assert len(commands) >= 40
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
