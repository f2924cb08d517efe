"""A library Python users can discover (issue #24): options that take numbers, names that `dir` and `help` list,
real return types, a readable RANSAC result, `check` / `apply` / `read_cloud` as in the CLI, and errors in the
library's own words."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

import pointalign

from .conftest import REPO

SAMPLES = REPO / "sample_data"


@pytest.mark.parametrize("threshold", [0.05, "0.05", "1%"])
def test_align_options_take_distances_as_numbers_and_percentages(threshold):
    by_options = pointalign.align(
        str(SAMPLES / "control_points_3d.csv"), options=pointalign.AlignOptions(ransac=True, threshold=threshold)
    )
    by_keywords = pointalign.align(str(SAMPLES / "control_points_3d.csv"), threshold=threshold)
    assert by_options.to_dict()["inliers"] == by_keywords.to_dict()["inliers"]
    assert np.array_equal(by_options.transform.matrix, by_keywords.transform.matrix)
    assert pointalign.AlignOptions(threshold=threshold).threshold.resolve(100.0) > 0


def test_align_options_take_columns_as_text():
    assert pointalign.AlignOptions(columns="sx,sy,sz,tx,ty,tz").columns == ("sx", "sy", "sz", "tx", "ty", "tz")


def test_a_distance_that_is_not_one_is_refused_naming_the_option():
    with pytest.raises(pointalign.InputError, match="max_rmse"):
        pointalign.AlignOptions(max_rmse="far")


def test_dir_and_help_list_the_api():
    assert dir(pointalign) == sorted(pointalign.__all__)
    assert {"align", "fit", "ransac", "check", "apply", "read_cloud"} <= set(dir(pointalign))
    for name in ("pointalign.align", "pointalign.fit", "pointalign.ransac", "pointalign.check", "read_cloud"):
        assert name in (pointalign.__doc__ or ""), name


def test_ransac_result_has_a_one_line_repr():
    rng = np.random.default_rng(0)
    source = rng.normal(size=(40, 3))
    target = source + np.array([1.0, 2.0, 3.0])
    target[:5] += 10.0
    text = repr(pointalign.ransac(source, target, threshold=0.1, seed=0))
    assert "\n" not in text and text.startswith("RansacResult(inliers=35/40") and "stopped=" in text


def test_a_user_script_sees_the_real_types(tmp_path):
    pytest.importorskip("mypy")
    script = tmp_path / "user.py"
    script.write_text(
        "import numpy as np\nimport pointalign\n\n"
        "a = np.zeros((4, 3))\n"
        "reveal_type(pointalign.fit(a, a))\n"
        "reveal_type(pointalign.ransac(a, a, threshold=0.1))\n"
        "reveal_type(pointalign.align('pairs.csv'))\n"
    )
    done = subprocess.run(
        [sys.executable, "-m", "mypy", "--strict", "--no-incremental", "--follow-imports=silent", str(script)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "MYPYPATH": str(REPO / "src")},  # this tree's package, whatever is installed
    )
    revealed = [line for line in done.stdout.splitlines() if "Revealed type" in line]
    assert len(revealed) == 3, done.stdout + done.stderr
    assert "Transform" in revealed[0] and "RansacResult" in revealed[1] and "AlignResult" in revealed[2]


def test_read_cloud_apply_and_check_match_the_cli(cli, tmp_path):
    truth = SAMPLES / "scan_b_from_a_truth.txt"
    cloud = pointalign.read_cloud(SAMPLES / "scan_a.ply")
    moved = pointalign.apply(truth, cloud)
    run = cli("apply", truth, SAMPLES / "scan_a.ply", "-o", tmp_path / "moved.ply", "--precision", "double")
    assert run.code == 0, run.err
    written = pointalign.read_cloud(tmp_path / "moved.ply")
    assert np.allclose(moved.points, written.points, rtol=0, atol=1e-12)
    assert np.allclose(pointalign.apply(truth, moved, inverse=True).points, cloud.points, atol=1e-12)
    assert np.array_equal(pointalign.apply(np.loadtxt(truth), cloud).points, moved.points)

    checked = pointalign.check(SAMPLES / "scan_a.ply", SAMPLES / "scan_b.ply", transform=truth)
    run = cli("check", SAMPLES / "scan_a.ply", SAMPLES / "scan_b.ply", "--transform", truth, "--json")
    assert run.code == 0, run.err
    assert checked.to_dict()["residuals"] == json.loads(run.out)["residuals"]


def test_apply_refuses_a_transform_of_another_dimension():
    cloud = pointalign.read_cloud(SAMPLES / "scan_a.ply")
    with pytest.raises(pointalign.InputError, match="2-D transform"):
        pointalign.apply(np.eye(3), cloud)


def test_library_errors_speak_in_keywords(tmp_path):
    shutil.copy(SAMPLES / "scan_a.ply", tmp_path / "a.ply")
    with pytest.raises(pointalign.InputError) as refused:
        pointalign.align(tmp_path / "a.ply", SAMPLES / "scan_b.ply", pairing="features", sigma=0.01)
    message = str(refused.value)
    assert 'pairing="features"' in message and "sigma=" in message and "--" not in message
    with pytest.raises(pointalign.InputError) as refused:
        pointalign.AlignOptions(confidence=2.0)
    assert "--confidence" in str(refused.value)  # AlignOptions itself is not behind the library's boundary
    with pytest.raises(pointalign.InputError, match=r"^confidence= must be between 0 and 1"):
        pointalign.align(SAMPLES / "control_points_3d.csv", confidence=2.0)
