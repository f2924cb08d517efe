"""Run the CLI in a fresh interpreter and report what it imported: for the tests that ``align`` of two clouds
imports only what it runs (no scipy, no lazy module) and that its thread pools are set before numpy loads."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from .conftest import REPO, SAMPLE_DATA

_PROBE = """
import os, sys
from pointalign.cli.main import main
try:
    main(sys.argv[1:])  # given its arguments: main() alone is the console script, which ends the process
except SystemExit as exit:
    code = exit.code
sys.stderr.write("MODULES " + " ".join(sorted(sys.modules)) + "\\n")
names = ("OPENBLAS_NUM_THREADS", "OMP_WAIT_POLICY", "NUMPY_MADVISE_HUGEPAGE")
pools = [os.environ.get(name, "unset") for name in names]
sys.stderr.write("OPENBLAS " + ",".join(pools) + "\\n")
sys.exit(code)
"""
_POOLS = ("OPENBLAS_NUM_THREADS", "OMP_WAIT_POLICY", "NUMPY_MADVISE_HUGEPAGE")


def probe(*args: str, env: dict[str, str] | None = None) -> tuple[subprocess.CompletedProcess[str], set[str], str]:
    """(the finished process, the modules it imported, its settings "OPENBLAS,OMP_WAIT_POLICY,NUMPY_MADVISE_HUGEPAGE")
    of ``pointalign ARGS``; the pool variables of this environment are left out unless ``env`` gives them."""
    environment = {k: v for k, v in os.environ.items() if k not in _POOLS}
    done = subprocess.run(
        [sys.executable, "-c", _PROBE, *args],
        capture_output=True,
        text=True,
        env={**environment, **(env or {})},
        cwd=REPO,
        timeout=600,
    )
    lines = done.stderr.strip().splitlines()
    modules = lines[-2].split()[1:] if len(lines) >= 2 and lines[-2].startswith("MODULES") else []
    pools = lines[-1].split()[-1] if lines and lines[-1].startswith("OPENBLAS") else ""
    return done, set(modules), pools


def sample_scans() -> tuple[str, str]:
    """The bundled sample scans A and B (skips when sample_data/ is not generated)."""
    a, b = SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply"
    if not (a.exists() and b.exists()):
        pytest.skip("sample_data/ is not generated")
    return str(a), str(b)
