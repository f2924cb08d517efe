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
