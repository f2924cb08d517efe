"""Ambiguity by construction (issue #22): a plane, a corridor, a cylinder and a symmetric room lie on
themselves turned half a turn, so whatever their overlap the verdict is ``ambiguous`` (exit 1, the rival's
angle in the reason), never ``confident``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.pipeline.verify.symmetry import MAX_RESIDUAL_GAP_BETTER, SymmetryRival, half_turn, turn_axes

from .conftest import needs_realdata
from .negative_controls import SYMMETRIC, street_mirror_whole, symmetric_scene


def test_a_half_turn_maps_its_axis_and_centre_onto_themselves():
    axis, centre = np.array([0.0, 0.6, 0.8]), np.array([1.0, 2.0, 3.0])
    turn = half_turn(axis, centre)
    assert np.allclose(turn.apply(np.vstack([centre, centre + axis])), np.vstack([centre, centre + axis]))
    assert rotation_difference_deg(turn, Transform.identity(3)) == pytest.approx(180.0)
    assert np.linalg.det(turn.rotation) == pytest.approx(1.0)


def test_turn_axes_are_the_principal_axes_and_up_when_it_is_not_one():
    rng = np.random.default_rng(0)
    flat = rng.normal(size=(500, 3)) * [5.0, 2.0, 0.1]
    names = [name for name, _ in turn_axes(flat, "z")]
    assert names == ["principal 1", "principal 2", "principal 3"]  # z is the plane's normal, principal 3
    c, s = np.cos(np.radians(45)), np.sin(np.radians(45))
    tilted = flat @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]]).T  # z now 45 degrees from two principal axes
    assert [name for name, _ in turn_axes(tilted, "z")][-1] == "up"


@pytest.mark.long
@pytest.mark.parametrize("overlap", [1.0, 0.5])
@pytest.mark.parametrize("kind", SYMMETRIC)
def test_symmetric_scenes_are_refused_as_ambiguous_whatever_their_overlap(cli, tmp_path, kind, overlap):
    source, target = symmetric_scene(kind, overlap, count=8000).write(tmp_path)
    out = tmp_path / "T.txt"
    run = cli("align", source, target, "--json", "-t", out)
    assert run.code == 1, run.err
    assert not out.exists()
    message = json.loads(run.out)["error"]["message"]
    assert "ambiguous registration" in message and "degrees" in message
    doc = json.loads(cli("align", source, target, "--json", "-q", "--accept-unverified").out)
    assert doc["verification"]["verdict"] == "ambiguous"
    assert doc["verification"]["signals"]["symmetric_rival"]["passed"] is False


def _rival(ratio: float, sharpness_gap: float, residual_gap: float) -> SymmetryRival:
    return SymmetryRival(ratio, sharpness_gap, 180.0, "principal 2", residual_gap)


@pytest.mark.parametrize(
    ("ratio", "sharpness_gap", "residual_gap"),
    [
        (1.07, 0.067, 0.033),  # the whole street against its mirrored, half-turned copy (the control below)
        (1.08, 0.006, 0.004),  # a symmetric scene: a tie by the close rule as before
        (1.10, 0.095, 0.030),  # a sharp core and an even rest: the median is worse, the points on the whole not
    ],
)
def test_a_rival_that_fits_more_and_whose_points_lie_about_as_close_ties(ratio, sharpness_gap, residual_gap):
    assert _rival(ratio, sharpness_gap, residual_gap).ties


@pytest.mark.parametrize(
    ("ratio", "sharpness_gap", "residual_gap"),
    [
        (1.01, 0.099, 0.089),  # PCL's office keypoints at the right pose
        (1.01, 0.090, 0.086),  # the same under --model yaw (the smallest right mean gap measured)
        (1.64, 0.105, 0.112),  # bun090 -> bun000 cropped to 20 % overlap (the cut reversed), right pose
        (1.35, 0.111, 0.119),  # the same crop's other rival
        (1.05, 0.075, 0.090),  # about as sharp at the median but farther on the whole: the mean decides
        (0.98, 0.085, 0.081),  # fits less: the close rule only (median gap +0.085 > 0.05)
        (1.50, np.inf, np.inf),  # stopped before the fine level: never a tie
    ],
)
def test_right_poses_rivals_that_fit_more_but_lie_farther_do_not_tie(ratio, sharpness_gap, residual_gap):
    found = _rival(ratio, sharpness_gap, residual_gap)
    assert not found.ties
    # the documented margin: the right rivals that fit more lie 1.55x the bound away or more
    assert found.fitness_ratio < 1.0 or found.residual_gap > 1.55 * MAX_RESIDUAL_GAP_BETTER


@pytest.mark.long
@needs_realdata()
def test_a_whole_street_against_its_mirrored_half_turned_copy_is_refused(cli, tmp_path):
    # confident on main before (issue #22): its half-turned rival fits 1.07 of the best, +0.067 less sharp at the
    # median (above the close rule's 0.05), its mean residual +0.033 (within the 0.054 of a rival that fits more)
    source, target = street_mirror_whole().write(tmp_path)
    out = tmp_path / "T.txt"
    run = cli("align", source, target, "--json", "-t", out)
    assert run.code == 1, run.err
    assert not out.exists()
    message = json.loads(run.out)["error"]["message"]
    assert "ambiguous registration" in message and "fits more of the source" in message
    doc = json.loads(cli("align", source, target, "--json", "-q", "--accept-unverified").out)
    assert doc["verification"]["verdict"] == "ambiguous"
    assert doc["verification"]["signals"]["symmetric_rival"]["passed"] is False
    rival = doc["verification"]["symmetric_rival"]
    assert rival["fitness_ratio"] >= 1.0 and rival["residual_gap"] < MAX_RESIDUAL_GAP_BETTER / 1.5  # 0.033
