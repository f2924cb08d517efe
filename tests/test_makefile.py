"""`make demo` installs what the demo runs, not the test and dev extras (pytest, the peers, ruff, mypy);
`make test` adds them. Read from make's dry run on a virtual environment that does not exist yet."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from .conftest import REPO


def _dry_run(target: str, tmp_path) -> str:
    if shutil.which("make") is None:
        pytest.skip("make is not installed")
    done = subprocess.run(
        ["make", "-n", "-B", target, f"VENV={tmp_path / 'venv'}"], cwd=REPO, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_demo_installs_the_runtime_only(tmp_path):
    commands = _dry_run("demo", tmp_path)
    installs = [line for line in commands.splitlines() if "pip install" in line and "--upgrade pip" not in line]
    assert installs and all("[test" not in line and "dev]" not in line for line in installs), installs
    assert "pointalign demo" in commands


def test_test_installs_the_extras(tmp_path):
    commands = _dry_run("test", tmp_path)
    assert '-e ".[test,dev]"' in commands and "pytest" in commands
