"""The negative controls' set covers what issue #22 lists, and the control built here for it (two rooms that
share a corner) is what it says and is refused. Synthetic: needs no ../shared/realdata."""

from __future__ import annotations

import json

import numpy as np
import pytest

from .negative_controls import BUILDERS, SYMMETRIC, _moved, shared_corner_rooms


def test_the_set_has_every_kind_of_negative_the_issue_lists():
    # planes, corridors, symmetric rooms, mirrored copies, two scenes that share a corner, disjoint crops
    assert {"plane", "rough_plane", "corridor", "room"} <= set(SYMMETRIC)
    assert {"flat", "mirror", "shared_corner", "disjoint", "symmetric", "different_scenes"} <= set(BUILDERS)


def _undo_target_motion(points: np.ndarray) -> np.ndarray:
    a = np.radians(20.0)  # the control's motion: 20 degrees about z, then the shift
    rotation = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    return (points - np.array([0.5, -0.3, 0.2])) @ rotation


def test_the_two_rooms_share_their_corner_and_nothing_else_of_their_shape():
    control = shared_corner_rooms(count=6000)
    first, second = control.source, _undo_target_motion(control.target)
    for room in (first, second):  # floor and the walls x = 0, y = 0 within a metre of the corner
        near = room[np.all(room < 1.0, axis=1)]
        assert np.sum(np.abs(near[:, 2]) < 0.02) > 20
        assert np.sum(np.abs(near[:, 0]) < 0.02) > 20 and np.sum(np.abs(near[:, 1]) < 0.02) > 20
    extent_first, extent_second = np.ptp(first, axis=0), np.ptp(second, axis=0)
    assert extent_first[0] > 5.9 and extent_second[0] < 3.6  # 6 m against 3.5 m wide
    assert extent_first[1] < 4.1 and extent_second[1] > 6.9  # 4 m against 7 m long
    assert control.truth is None and control.refuse


@pytest.mark.slow
def test_two_rooms_that_share_a_corner_are_refused_when_the_scanners_are_known(cli, tmp_path):
    # the corner's pose puts each room's far walls and furniture in space the other scanner saw through
    # (free space 0.17 against 0.10); each scanner stood in the middle of its room, 1.5 m and 1.25 m high
    source, target = shared_corner_rooms().write(tmp_path)
    middle_of_second = _moved(np.array([[1.75, 3.5, 1.25]]), 20.0, np.array([0.5, -0.3, 0.2]))[0]
    out = tmp_path / "T.txt"
    run = cli(
        "align", source, target, "--json", "-t", out,
        "--source-viewpoint", "3,2,1.5", "--target-viewpoint", ",".join(f"{v:.6f}" for v in middle_of_second),
    )
    assert run.code == 1, run.err
    assert not out.exists()
    document = json.loads(run.out)
    assert document["status"] == "error" and "free space" in run.err


@pytest.mark.long
def test_two_rooms_that_share_a_corner_are_refused(cli, tmp_path):
    source, target = shared_corner_rooms().write(tmp_path)
    out = tmp_path / "T.txt"
    # without the scanners' positions: floor and two walls coincide over 54 % of each room and explain the whole
    # coincidence, while each room has 46 % more (beyond_planes 0.05-0.07 against 0.125: docs/verification.md)
    run = cli("align", source, target, "--json", "-t", out)
    assert run.code == 1, run.err
    assert not out.exists()
    assert json.loads(run.out)["status"] == "error" and "beyond planes" in run.err
