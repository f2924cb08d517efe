"""Issue #25: Ctrl-C (SIGINT) at any moment of `align` is exit 130 with nothing left, never the process
ended by the signal (-2) or a traceback. The moments that escaped were the console script's first tenth
of a second, while the command line loads, before any handler of the boundary existed (cli/main.py)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from .conftest import REALDATA, SAMPLE_DATA, needs_realdata

# The console script pip writes, saying when `main` has started (its first import, the boundary's, is
# under way): a signal before that is the interpreter's own start and the import of a module of 40 lines,
# which no Python program can handle (an uncaught KeyboardInterrupt ends the process by SIGINT;
# docs/hostile-input.md, "Signals"). Said from the script's own line instead, the signal could land between
# that line and `main`'s `try`, the same unhandleable moment, about one run in four under load.
CONSOLE_SCRIPT = (
    "import sys\n"
    "class Started:\n"
    "    def find_spec(self, name, path=None, target=None):\n"
    "        if name == 'pointalign.cli.boundary':\n"
    "            sys.stderr.write('started\\n'); sys.stderr.flush()\n"
    "from pointalign.cli.main import main\n"
    "sys.meta_path.insert(0, Started())\n"
    "sys.exit(main())\n"
)
# A Ctrl-C while click loads, made to happen at will: the import of click raises KeyboardInterrupt.
INTERRUPTED_IMPORT = (
    "import sys\n"
    "class Interrupt:\n"
    "    def find_spec(self, name, path=None, target=None):\n"
    "        if name == 'click':\n"
    "            raise KeyboardInterrupt\n"
    "sys.meta_path.insert(0, Interrupt())\n"
    "from pointalign.cli.main import main\n"
    "sys.exit(main())\n"
)


def _default_sigint() -> None:  # a background shell (or CI runner) may start the test with SIGINT ignored
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(script: str, *args: object) -> subprocess.Popen:
    command = [sys.executable, "-c", script, *[str(a) for a in args]]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, preexec_fn=_default_sigint)


def test_ctrl_c_while_the_command_line_loads_exits_130(tmp_path):
    out = tmp_path / "out" / "moved.ply"
    out.parent.mkdir()
    process = _start(INTERRUPTED_IMPORT, "align", SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply", "-o", out)
    _, err = process.communicate(timeout=120)
    err = err.decode()
    assert process.returncode == 130, (process.returncode, err)
    assert "Traceback" not in err and "pointalign: interrupted" in err, err
    assert os.listdir(out.parent) == []


def _interrupted_run(pair, out, delay: float | None) -> tuple[int, str]:
    process = _start(CONSOLE_SCRIPT, "align", *pair, "-o", out, "-q")
    assert process.stderr is not None
    assert process.stderr.readline() == b"started\n"
    if delay is not None:
        time.sleep(delay)
        process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=600)
    return process.returncode, err.decode()


@pytest.mark.realdata
@needs_realdata()
def test_ctrl_c_at_any_moment_of_a_big_align_exits_130_and_leaves_nothing(tmp_path):
    """small_gicp's LiDAR pair (70,000 points each, a few seconds): Ctrl-C while the command line loads,
    while the clouds are read, during the features, RANSAC and ICP, and while the output is written."""
    pair = (REALDATA / "small_gicp" / "source.ply", REALDATA / "small_gicp" / "target.ply")
    out = tmp_path / "out" / "moved.ply"
    out.parent.mkdir()
    started = time.monotonic()
    code, err = _interrupted_run(pair, out, None)  # how long a whole run takes on this machine now
    assert code == 0, err
    whole = time.monotonic() - started
    out.unlink()
    delays = [0.0, 0.02, 0.05, 0.1, 0.2] + [fraction * whole for fraction in (0.3, 0.5, 0.7, 0.9, 0.97)]
    for delay in delays:
        code, err = _interrupted_run(pair, out, delay)
        if code == 0:  # the run ended before the signal
            out.unlink()
            continue
        assert code == 130, (delay, code, err)
        said = [line for line in err.splitlines() if line]  # click closes the terminal's ^C with a blank line
        assert "Traceback" not in err and len(said) == 1, (delay, err)
        assert os.listdir(out.parent) == [], (delay, os.listdir(out.parent))


# SIGTERM where Python cannot raise it at once. During an import the exception can be swallowed (numpy.random's
# compiled module did: a batch stopped during a row's first imports ran on for minutes and exited 1), and inside
# a `__del__` (or a weakref callback: importlib's module locks) it is only reported as "unraisable". Either way
# the stop must arrive, a moment later, and the import must be whole.
SIGTERM_DURING_IMPORT = (
    "import os, signal, sys, time\n"
    "from pointalign.errors import Terminated, raise_terminated\n"
    "signal.signal(signal.SIGTERM, raise_terminated)\n"
    "assert 'json' not in sys.modules\n"
    "class Stop:\n"
    "    def find_spec(self, name, path=None, target=None):\n"
    "        if name == 'json':\n"
    "            os.kill(os.getpid(), signal.SIGTERM)\n"
    "sys.meta_path.insert(0, Stop())\n"
    "try:\n"
    "    import json\n"
    "    json.dumps([1])\n"
    "    time.sleep(30)\n"
    "    print('lost')\n"
    "except Terminated:\n"
    "    print('stopped after the import' if 'json.decoder' in sys.modules else 'stopped in the import')\n"
)
SIGINT_DURING_IMPORT = (
    SIGTERM_DURING_IMPORT.replace("Terminated, raise_terminated", "raise_interrupted")
    .replace("signal.signal(signal.SIGTERM, raise_terminated)", "signal.signal(signal.SIGINT, raise_interrupted)")
    .replace("os.kill(os.getpid(), signal.SIGTERM)", "os.kill(os.getpid(), signal.SIGINT)")
    .replace("except Terminated:", "except KeyboardInterrupt:")
)
SIGTERM_IN_DEL = (
    "import os, signal, time\n"
    "from pointalign.errors import Terminated, raise_terminated\n"
    "signal.signal(signal.SIGTERM, raise_terminated)\n"
    "class Dying:\n"
    "    def __del__(self):\n"
    "        os.kill(os.getpid(), signal.SIGTERM)\n"
    "        sum(range(10000))  # the handler runs here, inside __del__\n"
    "try:\n"
    "    Dying()\n"
    "    time.sleep(30)\n"
    "    print('lost')\n"
    "except Terminated:\n"
    "    print('stopped')\n"
)


@pytest.mark.parametrize(
    ("script", "said"),
    [
        (SIGTERM_DURING_IMPORT, "stopped after the import"),
        (SIGINT_DURING_IMPORT, "stopped after the import"),
        (SIGTERM_IN_DEL, "stopped"),
    ],
)
def test_sigterm_where_python_cannot_raise_it_is_delivered_a_moment_later(script, said):
    started = time.monotonic()
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.stdout.strip() == said, (done.stdout, done.stderr)
    assert "Exception ignored" not in done.stderr and time.monotonic() - started < 20, done.stderr


def test_ctrl_c_after_the_output_is_written_leaves_nothing(cli, tmp_path, monkeypatch):
    """A Ctrl-C while `align` prints its summary, its output already in place: exit 130, and the file it created
    is removed (a stopped command leaves nothing)."""
    import pointalign.cli.rendering.render as render

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(render, "print_summary", interrupted)
    out = tmp_path / "residuals.csv"
    result = cli("align", SAMPLE_DATA / "control_points_3d.csv", "--residuals-out", out)
    assert result.code == 130, result.err
    assert not out.exists()


def test_sigterm_in_code_an_import_runs_is_raised_after_a_bounded_wait(tmp_path):
    """A script's top level run by an import (the whole program inside an import) is still stopped: the wait
    for the import to end is bounded (errors._DEFER_S, 2 s)."""
    (tmp_path / "busy_module.py").write_text(
        "import os, signal, time\n"
        "os.kill(os.getpid(), signal.SIGTERM)\n"
        "end = time.monotonic() + 30\n"
        "while time.monotonic() < end:\n"
        "    sum(range(1000))\n"
    )
    script = (
        "import signal, sys, time\n"
        f"sys.path.insert(0, {str(tmp_path)!r})\n"
        "from pointalign.errors import Terminated, raise_terminated\n"
        "signal.signal(signal.SIGTERM, raise_terminated)\n"
        "started = time.monotonic()\n"
        "try:\n"
        "    import busy_module\n"
        "    print('lost')\n"
        "except Terminated:\n"
        "    print('stopped', time.monotonic() - started < 20)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.stdout.strip() == "stopped True", (done.stdout, done.stderr)
