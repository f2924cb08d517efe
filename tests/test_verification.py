"""The verification of registrations (pipeline/verify/verification.py): signals, verdicts, refusal, check."""

import json

import numpy as np
import pytest

from pointalign.core.registration.verification_signals import (
    basin_curvature,
    log10_false_alarms,
    normal_agreement,
    residual_sharpness,
)
from pointalign.core.statistics.metrics import residual_stats
from tests.conftest import SAMPLE_DATA

A, B = SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply"
TRUTH = SAMPLE_DATA / "scan_b_from_a_truth.txt"
SIGNALS = {
    "overlap_source",
    "overlap_target",
    "residual_sharpness",
    "residual_spread",
    "normal_agreement",
    "normal_offset",
    "basin_curvature",
    "core_stability",
    "shared_side",
    "beyond_planes",
    "unique_optimum",
    "free_space",
    "significance",
}


def test_a_plane_has_a_flat_basin_and_a_corner_does_not(rng):
    plane = np.column_stack([rng.uniform(-1, 1, (2000, 2)), np.zeros(2000)])
    flat, motion = basin_curvature(plane, np.tile([0.0, 0.0, 1.0], (2000, 1)))
    assert flat is not None and flat < 1e-12 and np.linalg.norm(motion) == pytest.approx(1.0)
    faces, normals = [], []
    for axis in range(3):  # three faces of a box meeting at a corner fix all six motions
        points = rng.uniform(0, 1, (700, 3))
        points[:, axis] = 0.0
        faces.append(points)
        normals.append(np.eye(3)[np.full(700, axis)])
    corner, _ = basin_curvature(np.vstack(faces), np.vstack(normals))
    assert corner is not None and corner > 0.1
    sphere = rng.normal(size=(500, 3))
    sphere /= np.linalg.norm(sphere, axis=1, keepdims=True)
    assert basin_curvature(sphere, sphere)[0] < 1e-12  # a sphere turns within itself
    assert basin_curvature(sphere[:5], sphere[:5])[0] is None  # too few pairs


def test_signals_of_nothing_are_none_and_sharpness_is_relative():
    assert residual_sharpness(np.array([]), 1.0) is None
    assert normal_agreement(np.zeros((0, 3)), np.zeros((0, 3))) is None
    assert residual_sharpness(np.array([0.1, 0.2, 0.3, 5.0]), 1.0) == pytest.approx(0.2)
    # 10x the units, 10x the distance: the same value
    assert residual_sharpness(np.array([1.0, 2.0, 3.0]), 10.0) == residual_sharpness(np.array([0.1, 0.2, 0.3]), 1.0)
    flipped = normal_agreement(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]), np.array([[0.0, 0.0, -1.0]] * 2))
    assert flipped == 0.5  # either sign agrees; a normal 90 degrees off does not
    assert log10_false_alarms(100, 200, 3, 1000, 0.01) < -50 and log10_false_alarms(3, 200, 3, 1000, 0.01) == 0.0


def test_residual_statistics_over_nothing_are_null():
    stats = residual_stats(np.array([]))
    assert stats.count == 0 and stats.to_dict() == {
        "count": 0,
        "rmse": None,
        "mean": None,
        "median": None,
        "p95": None,
        "max": None,
    }


def test_align_result_carries_a_confident_verification(cli):
    run = cli("align", A, B, "--json", "-q")
    assert run.code == 0, run.err
    block = json.loads(run.out)["verification"]
    assert block["verdict"] == "confident" and block["reasons"] == []
    assert set(block["signals"]) == SIGNALS | {"symmetric_rival"}  # the half-turned rivals: registrations only
    for name, signal in block["signals"].items():
        assert set(signal) == {"value", "threshold", "passed"}
        # no viewpoint: free space not measured; the sample scans share no ground: the shared side not judged
        assert signal["passed"] is (None if name in ("free_space", "shared_side") else True), name


def test_unverified_pose_exits_1_without_outputs_unless_accepted(cli, tmp_path):
    out, moved = tmp_path / "T.txt", tmp_path / "moved.ply"
    # ICP from the identity, 80 degrees from the truth: it settles where the surfaces only cross.
    run = cli("align", A, B, "--pairing", "nearest", "-t", out, "-o", moved, "--json")
    assert run.code == 1 and "unverified registration: residual sharpness" in run.err, run.err
    assert json.loads(run.out)["error"]["kind"] == "unverified"
    assert not out.exists() and not moved.exists()
    run = cli("align", A, B, "--pairing", "nearest", "-t", out, "--json", "-q", "--accept-unverified")
    assert run.code == 0, run.err
    document = json.loads(run.out)
    assert document["status"] == "unverified" and document["verification"]["verdict"] == "unsupported"
    assert any("residual sharpness" in r for r in document["verification"]["reasons"])
    assert "warning: unverified registration: residual sharpness" in run.err  # said even with -q
    assert out.exists()


def test_batch_rows_follow_the_refusal_rule(cli, tmp_path):
    manifest = tmp_path / "m.csv"
    manifest.write_text(
        "name,source,target,pairing,accept_unverified,transform_out\n"
        f"refused,{A},{B},nearest,,refused.txt\n"
        f"accepted,{A},{B},nearest,true,accepted.txt\n"
    )
    run = cli("batch", manifest, "--results", tmp_path / "r.jsonl", "-q")
    records = [json.loads(line) for line in (tmp_path / "r.jsonl").read_text().splitlines()]
    assert run.code == 1  # the worst row's code: the refused one
    assert records[0]["status"] == "error" and records[0]["error"]["kind"] == "unverified"
    assert "unverified registration" in records[0]["error"]["message"]
    assert records[1]["status"] == "unverified" and records[1]["verification"]["verdict"] == "unsupported"
    assert not (tmp_path / "refused.txt").exists() and (tmp_path / "accepted.txt").exists()


def test_check_of_clouds_that_do_not_overlap_is_never_ok(cli):
    run = cli("check", A, B, "--json")
    assert run.code == 3, run.err
    document = json.loads(run.out)
    assert document["status"] == "unverified" and document["verification"]["verdict"] == "unsupported"
    assert document["residuals"] == {"count": 0, "rmse": None, "mean": None, "median": None, "p95": None, "max": None}
    assert document["inliers"]["count"] == 0
    assert "no overlap" in run.err and "unverified registration: overlap: only 0.0%" in run.err


def test_check_of_the_true_transform_is_confident(cli):
    run = cli("check", A, B, "--transform", TRUTH, "--json", "-q")
    assert run.code == 0, run.err
    document = json.loads(run.out)
    assert document["status"] == "ok" and document["verification"]["verdict"] == "confident"


def test_viewpoint_options_are_checked(cli):
    run = cli("align", A, B, "--source-viewpoint", "1,2", "-q")
    assert run.code == 2 and "--source-viewpoint: expected three finite numbers" in run.err


def test_correspondence_graph_finds_a_small_consensus(rng):
    """60 right matches among 1000 (6 %): the graph's cliques give the pose; RANSAC's triples would need
    about 32,000 samples for the same confidence."""
    from pointalign.core.geometry.transform import Transform, rotation_difference_deg
    from pointalign.core.robust.correspondence_graph import graph_hypotheses
    from tests.conftest import random_rotation

    truth = Transform(random_rotation(rng, 3), rng.normal(size=3))
    source = rng.uniform(-1, 1, (1000, 3))
    target = rng.uniform(-1, 1, (1000, 3)) * 1.5
    right = rng.choice(1000, 60, replace=False)
    target[right] = truth.apply(source[right]) + rng.normal(scale=0.002, size=(60, 3))
    found, seeds = graph_hypotheses(source, target, 0.01)
    assert found and seeds > 0
    best = found[0]
    assert rotation_difference_deg(best.transform, truth) < 0.5
    assert np.linalg.norm(best.transform.translation - truth.translation) < 0.01
    assert set(np.flatnonzero(best.inliers)) >= set(right.tolist()) - {int(i) for i in right[:3]}
    assert np.isin(best.clique, right).mean() > 0.9
