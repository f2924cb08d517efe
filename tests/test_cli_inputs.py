"""What the commands say first about their inputs (issue #24): a missing file before any option's complaint, a
cloud alone, swapped arguments, a threshold that means RANSAC, and `info` of images and trajectories in words."""

from __future__ import annotations

import json
import shutil

from .conftest import SAMPLE_DATA


def test_a_missing_file_is_said_before_the_options(cli, tmp_path):
    for args in (["--ransac"], ["--pairing", "id"], ["--columns", "1,2"]):
        run = cli("align", tmp_path / "nosuch.csv", *args)
        assert run.code == 2 and "nosuch.csv: no such file" in run.err, (args, run.err)
    run = cli("align", SAMPLE_DATA / "scan_a.ply", tmp_path / "nosuch.ply", "--init", tmp_path / "t.txt")
    assert run.code == 2 and "nosuch.ply: no such file" in run.err


def test_a_cloud_alone_is_told_to_give_a_target(cli):
    run = cli("align", SAMPLE_DATA / "scan_a.ply")
    assert run.code == 2 and "needs SOURCE TARGET" in run.err and len(run.err.strip().splitlines()) == 1


def test_apply_with_swapped_arguments_says_so(cli, tmp_path):
    run = cli("apply", SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b_from_a_truth.txt", "-o", tmp_path / "o.ply")
    assert run.code == 2 and "swapped" in run.err
    assert not (tmp_path / "o.ply").exists()


def test_a_threshold_means_ransac_for_pairs_too(cli):
    run = cli("align", SAMPLE_DATA / "control_points_3d.csv", "--threshold", "0.05", "--json", "-q")
    assert run.code == 0, run.err
    document = json.loads(run.out)
    assert document["ransac"] is not None and document["inliers"]["threshold"] == 0.05


def test_info_reads_images(cli, tmp_path):
    run = cli("info", SAMPLE_DATA / "image_a.png", "--json")
    assert run.code == 0, run.err
    document = json.loads(run.out)
    assert document["kind"] == "image" and (document["width"], document["height"]) == (256, 256)
    shutil.copy(SAMPLE_DATA / "image_a.png", tmp_path / "a.png")
    run = cli("info", tmp_path / "a.png")
    assert run.code == 0 and "image" in run.out and "256" in run.out


def test_info_speaks_words_not_python(cli):
    run = cli("info", SAMPLE_DATA / "trajectory_estimate.txt")
    assert run.code == 0, run.err
    for python in ("True", "False", "None", "_s ", "_hz"):
        assert python not in run.out, python
    assert "sorted yes" in run.out and " Hz" in run.out
