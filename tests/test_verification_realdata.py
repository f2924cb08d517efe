"""Verification on real data: every kind of negative control is refused from the CLI with a reason that
names the failed signal, and real pairs still register, confident and within their tolerance.
(A representative subset: benchmarks/bench_registration.py runs every pair and every control.)"""

import json

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from tests.conftest import REALDATA, needs_realdata

pytestmark = [needs_realdata(), pytest.mark.realdata, pytest.mark.long]  # full registrations of real scans

SIGNAL_WORDS = ("overlap", "residual sharpness", "normal agreement", "flat basin", "ambiguous", "free space")


@pytest.fixture(scope="module")
def controls():
    from tests import negative_controls

    made = {
        "disjoint": negative_controls.disjoint_halves(),
        "different_scenes": negative_controls.different_scenes()[2],  # LiDAR against the office keypoints
        "flat": negative_controls.flat_terrain(),
        "mirror": negative_controls.mirror_image(),
    }
    source = negative_controls._points("stanford_bunny_scans/bun045.ply")
    target = negative_controls._points("stanford_bunny_scans/bun000.ply")
    truth = negative_controls.bunny_truth("bun045", "bun000")
    made["low_overlap"] = negative_controls.overlap_crop(source, target, truth, 0.10, "bun045_bun000")
    return made


@pytest.mark.parametrize("kind", ["disjoint", "different_scenes", "flat", "mirror", "low_overlap"])
def test_negative_controls_are_refused_with_the_failed_signal(cli, tmp_path, controls, kind):
    control = controls[kind]
    assert control.refuse
    source, target = control.write(tmp_path)
    out = tmp_path / "T.txt"
    run = cli("align", source, target, "-t", out, "-q")
    assert run.code == 1, (kind, run.err)
    assert "unverified registration: " in run.err, run.err
    assert any(word in run.err.split("unverified registration: ", 1)[1] for word in SIGNAL_WORDS), run.err
    assert not out.exists()


def _case(name):
    return next(c for c in json.loads((REALDATA / "cases.json").read_text())["cases"] if c["name"] == name)


@pytest.mark.parametrize("name", ["dragon_72to0", "lpm_apartment_1to0", "fastgicp_velodyne"])
def test_real_pairs_are_confident_and_right(cli, name):
    case = _case(name)
    extra = ["--source-viewpoint", "0,0,0", "--target-viewpoint", "0,0,0"] if "velodyne" in name else []
    run = cli("align", REALDATA / case["source"], REALDATA / case["target"], "--json", "-q", *extra)
    assert run.code == 0, run.err
    document = json.loads(run.out)
    assert document["status"] == "ok" and document["verification"]["verdict"] == "confident"
    if extra:
        assert document["verification"]["signals"]["free_space"]["passed"] is True
    found = Transform.from_matrix(document["transform"]["matrix"])
    truth = Transform.from_matrix(case["T_target_source"])
    assert rotation_difference_deg(found, truth) <= case["tolerance_deg"]
    assert np.linalg.norm(found.translation - truth.translation) <= case["tolerance_distance"]


def test_check_refuses_a_wrong_transform_of_a_real_pair(cli, tmp_path):
    """check of the dragon 72 -> 0 pair with its true pose is confident; turned by 180 degrees, exit 3."""
    case = _case("dragon_72to0")
    truth = np.array(case["T_target_source"])
    good, wrong = tmp_path / "good.txt", tmp_path / "wrong.txt"
    np.savetxt(good, truth)
    flip = np.diag([-1.0, 1.0, -1.0, 1.0])
    np.savetxt(wrong, flip @ truth)
    source, target = REALDATA / case["source"], REALDATA / case["target"]
    run = cli("check", source, target, "--transform", good, "--json", "-q")
    assert run.code == 0 and json.loads(run.out)["verification"]["verdict"] == "confident", run.err
    run = cli("check", source, target, "--transform", wrong, "--json", "-q")
    assert run.code == 3 and "unverified registration: overlap" in run.err, run.err


def test_a_20_percent_overlap_crop_is_solved(cli, tmp_path):
    """The best-fitting pose of this crop is 174 degrees off (its fitness beats the truth's, 0.29 to 0.25);
    the verification refutes it and the next distinct pose, the right one, is confident."""
    from tests import negative_controls

    source = negative_controls._points("stanford_bunny_scans/bun045.ply")
    target = negative_controls._points("stanford_bunny_scans/bun000.ply")
    truth = negative_controls.bunny_truth("bun045", "bun000")
    control = negative_controls.overlap_crop(source, target, truth, 0.20, "bun045_bun000")
    assert not control.refuse and 0.18 < control.overlap < 0.22
    a, b = control.write(tmp_path)
    run = cli("align", a, b, "--json", "-q")
    assert run.code == 0, run.err
    document = json.loads(run.out)
    assert document["verification"]["verdict"] == "confident" and document["pairing_detail"]["chosen_pose"] > 1
    found = Transform.from_matrix(document["transform"]["matrix"])
    assert rotation_difference_deg(found, Transform.from_matrix(truth)) < 1.0


def test_check_free_space_of_a_lidar_pair(cli, tmp_path):
    """The Velodyne pair, sensors at the origin: the true pose leaves the space both scanners saw through
    empty; shifted by 2 m, moved points land in it (and the residuals spread)."""
    case = _case("fastgicp_velodyne")
    truth = np.array(case["T_target_source"])
    shifted = truth.copy()
    shifted[0, 3] += 2.0
    good, wrong = tmp_path / "good.txt", tmp_path / "wrong.txt"
    np.savetxt(good, truth)
    np.savetxt(wrong, shifted)
    views = ["--source-viewpoint", "0,0,0", "--target-viewpoint", "0,0,0", "--json", "-q"]
    source, target = REALDATA / case["source"], REALDATA / case["target"]
    run = cli("check", source, target, "--transform", good, *views)
    assert run.code == 0, run.err
    signal = json.loads(run.out)["verification"]["signals"]["free_space"]
    assert signal["passed"] is True and signal["value"] < signal["threshold"]
    run = cli("check", source, target, "--transform", wrong, *views)
    assert run.code == 3 and "free space: " in run.err, run.err
    assert json.loads(run.out)["verification"]["signals"]["free_space"]["passed"] is False
    run = cli("check", source, target, "--transform", good, "--source-viewpoint", "0,0", "-q")
    assert run.code == 2 and "--source-viewpoint: expected three finite numbers" in run.err
