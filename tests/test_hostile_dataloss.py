"""Issue #25, the data-loss half: nothing finished is lost, no input is clobbered, and malformed
companion files (initial poses, COPC hierarchies, LAZ headers) are bad input, from the CLI."""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest

from tests.conftest import SAMPLE_DATA

SCANS = SAMPLE_DATA / "scans"
THREE = [SCANS / f"scan_{k}.ply" for k in (0, 1, 4)]


def _one_line_error(run, *fragments: str) -> None:
    assert run.code == 2, (run.code, run.err)
    assert "Traceback" not in run.err and run.err.count("\n") == 1, run.err
    for fragment in fragments:
        assert fragment in run.err, run.err


# --- an output that is an input under another name ------------------------------------------------


def test_apply_refuses_an_output_that_is_a_hard_link_of_its_input(cli, tmp_path):
    source = tmp_path / "a.ply"
    shutil.copy(THREE[0], source)
    os.link(source, tmp_path / "hard_a.ply")
    before = source.read_bytes()
    (tmp_path / "T.txt").write_text("1 0 0 1\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    run = cli("apply", tmp_path / "T.txt", source, "-o", tmp_path / "hard_a.ply", "--overwrite")
    _one_line_error(run, "hard_a.ply", "also an input")
    assert source.read_bytes() == before


def test_register_refuses_an_output_that_is_one_of_its_scans(cli, tmp_path):
    scans = [shutil.copy(p, tmp_path / p.name) for p in THREE]
    before = open(scans[1], "rb").read()
    run = cli("register", *scans, "-o", scans[1], "--overwrite", "-q")
    _one_line_error(run, "scan_1.ply", "also an input")
    assert open(scans[1], "rb").read() == before


def test_register_refuses_the_same_file_twice_under_two_names(cli, tmp_path):
    a = shutil.copy(THREE[0], tmp_path / "a.ply")
    os.link(a, tmp_path / "b.ply")
    run = cli("register", a, tmp_path / "b.ply", THREE[1], "--poses-out", tmp_path / "poses", "-q")
    _one_line_error(run, "b.ply", "a.ply", "same file")
    assert not (tmp_path / "poses").exists()


def test_register_refuses_two_scans_of_one_name_in_a_manifest(cli, tmp_path):
    rows = [{"path": str(THREE[0]), "name": "same"}, {"path": str(THREE[1]), "name": "same"}, {"path": str(THREE[2])}]
    (tmp_path / "scans.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    run = cli("register", tmp_path / "scans.jsonl", "--poses-out", tmp_path / "poses", "-q")
    _one_line_error(run, "scan_0.ply", "scan_1.ply", "'same'")
    assert not (tmp_path / "poses").exists()


# --- malformed initial poses ----------------------------------------------------------------------

_EYE = np.eye(4).tolist()


@pytest.mark.parametrize(
    "pose, fragment",
    [
        (np.eye(3).tolist(), "not a 4x4 matrix"),
        (np.zeros((4, 4)).tolist(), "last row"),
        (np.diag([0.0, 0.0, 0.0, 1.0]).tolist(), "determinant"),
        ("abc", "not a matrix of numbers"),
        ([["a", "b", "c", "d"]] * 4, "not a matrix of numbers"),
        ([[float("nan")] * 4] * 4, "NaN"),
        ([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 2]], "last row"),
        (np.diag([2.0, 2.0, 2.0, 1.0]).tolist(), "not a rigid pose"),
    ],
)
def test_register_refuses_a_malformed_initial_pose_naming_file_and_scan(cli, tmp_path, pose, fragment):
    document = {"scans": [{"name": "scan_0", "pose": _EYE}, {"name": "scan_1", "pose": pose}]}
    document["scans"].append({"name": "scan_4", "pose": _EYE})
    (tmp_path / "poses.json").write_text(json.dumps(document, allow_nan=True))
    run = cli("register", *THREE, "--init-poses", tmp_path / "poses.json", "-q")
    _one_line_error(run, "poses.json", "scan scan_1", fragment)


def test_register_refuses_initial_poses_nested_past_any_depth(cli, tmp_path):
    (tmp_path / "poses.json").write_text("[" * 100_000 + "]" * 100_000)
    run = cli("register", *THREE, "--init-poses", tmp_path / "poses.json", "-q")
    _one_line_error(run, "poses.json", "nested too deep")


def test_register_refuses_a_folder_of_two_dimensional_poses(cli, tmp_path):
    folder = tmp_path / "poses"
    folder.mkdir()
    for name in ("scan_0", "scan_1", "scan_4"):
        (folder / f"{name}.txt").write_text("1 0 0\n0 1 0\n0 0 1\n")
    run = cli("register", *THREE, "--init-poses", folder, "-q")
    _one_line_error(run, "scan_0.txt", "scan scan_0", "4x4")


def test_register_refuses_a_folder_pose_that_is_text(cli, tmp_path):
    folder = tmp_path / "poses"
    folder.mkdir()
    for name in ("scan_0", "scan_1", "scan_4"):
        (folder / f"{name}.txt").write_text("a pose\n")
    run = cli("register", *THREE, "--init-poses", folder, "-q")
    _one_line_error(run, "scan_0.txt", "scan scan_0")


# --- Ctrl-C -----------------------------------------------------------------------------------------


def _align_interrupted(folder, delay: float | None):
    import signal
    import subprocess
    import sys
    import time

    args = [sys.executable, "-m", "pointalign", "align", *THREE[:2]]
    args += ["-o", folder / "out.ply", "-q"]
    restore = lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)  # noqa: E731  (a background shell ignores it)
    process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, preexec_fn=restore)
    if delay is not None:
        time.sleep(delay)
        process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=300)
    return process.returncode, err.decode()


def test_ctrl_c_during_align_exits_130_and_leaves_nothing(tmp_path):
    import time

    started = time.monotonic()
    code, err = _align_interrupted(tmp_path, None)  # not interrupted: how long a run takes here
    assert code == 0, err
    whole = time.monotonic() - started
    (tmp_path / "out.ply").unlink()
    for fraction in (0.3, 0.5, 0.7, 0.9):  # the interpreter's state differs along the run
        code, err = _align_interrupted(tmp_path, fraction * whole)
        if code == 0:  # finished before the signal: a fast machine
            (tmp_path / "out.ply").unlink()
            continue
        assert code == 130, (fraction, code, err)
        assert "Traceback" not in err and os.listdir(tmp_path) == [], (fraction, err, os.listdir(tmp_path))


def test_ctrl_c_inside_a_native_import_is_an_interruption_not_a_bug(cli, tmp_path, monkeypatch):
    """Ctrl-C while pybind11 initialises a module (open3d) surfaces as ImportError("initialization failed")
    caused by the KeyboardInterrupt: still an interruption (130), with nothing left."""
    import pointalign.pipeline.clouds.global_registration as registration

    def interrupted_import(first, second):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise ImportError("initialization failed") from exc

    monkeypatch.setattr(registration, "_side_by_side", interrupted_import)
    run = cli("align", *THREE[:2], "-o", tmp_path / "out.ply", "-q")
    assert run.code == 130, run.err
    assert "Traceback" not in run.err and os.listdir(tmp_path) == []
