"""A solved pair's fixed cost (issue #26): what ``align`` imports, and how the console script ends.

The import budget names modules that cost start-up CPU and that the inputs do not need: each is imported only
by the path that uses it (a test of what is imported, in a fresh interpreter, not of how long it takes)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from .conftest import REPO, SAMPLE_DATA
from .import_probe import probe as _probe
from .import_probe import sample_scans as _scans

# Never needed by `align` of a pairs file or of two clouds with the defaults (optional readers, writers,
# other peers, the LAZ decoder's child process, an internal error's traceback, a thread pool's futures).
HEAVY = (
    "scipy", "rich", "polars", "trimesh", "open3d", "laspy", "PIL", "pandas", "numba", "pye57",
    "subprocess", "traceback", "concurrent.futures", "tempfile", "logging",
)  # fmt: skip
PAIRS_ONLY_NEED_NOT = ("numpy.random", "pykdtree", "pykdtree.kdtree")  # no RANSAC, no k-d tree for matched pairs


def test_align_of_a_pairs_file_imports_no_heavy_module() -> None:
    done, modules, _ = _probe("align", str(SAMPLE_DATA / "control_points_3d.csv"), "--json", "-q")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["pairing"] == "pairs"
    assert "numpy" in modules and "pointalign.pipeline.pairs.align_pairs" in modules  # the probe works
    assert sorted(m for m in (*HEAVY, *PAIRS_ONLY_NEED_NOT) if m in modules) == []


def test_align_of_two_clouds_imports_no_heavy_module() -> None:
    a, b = _scans()
    done, modules, _ = _probe("align", a, b, "--json", "-q")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["pairing"] == "features"
    assert {"numpy.random", "pykdtree.kdtree"} <= modules  # RANSAC and the k-d tree: this path needs them
    assert sorted(m for m in HEAVY if m in modules) == []
    # numpy's median and quantiles import it (12 ms) for masked arrays: the registration's own do not
    assert "numpy.ma" not in modules


# The console script with a module global whose finalizer speaks, and an atexit hook: the interpreter's
# teardown (which runs the finalizer) is skipped, the hooks and the flushed output are not.
_CONSOLE = (
    "import atexit, sys, threading\n"
    "class Teardown:\n"
    "    def __del__(self):\n"
    "        sys.__stderr__.write('teardown\\n')\n"
    "kept = Teardown()\n"
    "atexit.register(lambda: sys.stderr.write('atexit\\n'))\n"
    "if sys.argv[1] == 'thread':\n"
    "    threading.Thread(target=threading.Event().wait, args=(3.0,)).start()\n"
    "from pointalign.cli.main import main\n"
    "sys.argv[1:2] = []\n"
    "sys.exit(main())\n"
)


def _console(*args: str) -> subprocess.CompletedProcess[str]:
    environment = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    return subprocess.run(
        [sys.executable, "-c", _CONSOLE, *args], capture_output=True, text=True, cwd=REPO, env=environment, timeout=300
    )


def test_the_console_script_ends_without_the_interpreters_teardown() -> None:
    pairs = str(SAMPLE_DATA / "control_points_3d.csv")
    done = _console("-", "align", pairs, "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["status"] == "ok"  # the whole document, flushed
    assert "atexit" in done.stderr and "teardown" not in done.stderr
    assert "pointalign: source → target" in done.stderr  # the summary too
    failed = _console("-", "align", pairs, "--max-rmse", "1e-9", "-q")
    assert failed.returncode == 3 and "gate failed" in failed.stderr and "teardown" not in failed.stderr
    refused = _console("-", "align", "missing.csv")
    assert refused.returncode == 2 and refused.stderr.count("pointalign: error:") == 1
    usage = _console("-", "align", pairs, "--no-such-option")
    assert usage.returncode == 2 and "No such option" in usage.stderr


def test_another_thread_still_running_gets_the_interpreters_exit() -> None:
    done = _console("thread", "align", str(SAMPLE_DATA / "control_points_3d.csv"), "--json")
    assert done.returncode == 0 and json.loads(done.stdout)["status"] == "ok"
    assert "atexit" in done.stderr and "teardown" in done.stderr  # waited for the thread, then tore down
