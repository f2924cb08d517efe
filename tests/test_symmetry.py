"""Ambiguity by construction (issue #22): a plane, a corridor, a cylinder and a symmetric room lie on
themselves turned half a turn, so whatever their overlap the verdict is ``ambiguous`` (exit 1, the rival's
angle in the reason), never ``confident``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.pipeline.verify.symmetry import half_turn, turn_axes

from .negative_controls import SYMMETRIC, symmetric_scene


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
