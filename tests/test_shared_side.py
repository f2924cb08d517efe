"""The shared side (core/registration/shared_side.py, docs/verification.md "The shared side"): two scans that
share a surface saw it from the same side, so their rests lie on the same side of it. Issue #22's walk answered
two poses that break this confidently: a street matched to its mirror copy upside down (the ground on the
ground, the street below it) and two cut seams matched half-turned (a facade on a facade, the streets on either
side)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform
from pointalign.core.registration import shared_side
from pointalign.core.registration.nearest import NearestTree
from pointalign.pipeline.verify.verification import MIN_SHARED_SIDE, verify

from .conftest import REALDATA, REPO, needs_realdata
from .negative_controls import box_faces, sample_faces, street_halves_at_a_seam, street_mirror_upside_down


def _street(rng: np.random.Generator, count: int = 20_000) -> np.ndarray:
    """What a scanner in a street sees, sampled by area with 1 cm of noise: a 20 x 18 m ground (z = 0, y < 8),
    the fronts of three buildings along y = 8 (10, 12 and 9 m high) and two cars (4 x 2 x 1.5 m boxes). What
    stands on a street stands above it, and in front of its facades."""
    faces = [((-10, -10, 0), (10, 8, 0)), ((-10, 8, 0), (-3, 8, 10)), ((-3, 8, 0), (4, 8, 12)), ((4, 8, 0), (10, 8, 9))]
    for low, high in [((-6, 2, 0), (-2, 4, 1.5)), ((3, -5, 0), (7, -3, 1.5))]:
        faces += box_faces(low, high)
    return sample_faces(faces, count, rng, 0.01)


def _verified(source: np.ndarray, target: np.ndarray):
    return verify(source, target, Transform.identity(3), NearestTree(target), 0.3, 0.4)


def test_a_street_sampled_twice_lies_on_one_side_of_its_ground():
    rng = np.random.default_rng(3)
    checked = _verified(_street(rng), _street(rng))
    signal = checked.signals["shared_side"]
    assert signal.value is not None and signal.value > 0.95
    assert signal.passed and checked.confident


def test_a_street_laid_upside_down_on_its_ground_is_refused():
    # a mirror in height (issue #22's tile on its mirror copy, half-turned about the walk): the ground coincides,
    # every facade and car lies below it
    rng = np.random.default_rng(3)
    target = _street(rng)
    source = _street(rng) * np.array([1.0, 1.0, -1.0])
    checked = _verified(source, target)
    signal = checked.signals["shared_side"]
    assert signal.value is not None and signal.value < 0.1
    assert signal.passed is False and checked.verdict == "unsupported"
    assert "shared side" in checked.summary()


def test_a_facade_matched_from_behind_is_not_judged():
    # the street mirrored across its facades' plane (y = 8; issue #22's seams half-turned): the facades coincide
    # with the other street behind them. A vertical plane is not judged: two crops of one scan cut across a wall
    # lie so at their right pose (the limit docs/verification.md states)
    rng = np.random.default_rng(5)
    target = _street(rng)
    source = _street(rng) * np.array([1.0, -1.0, 1.0]) + np.array([0.0, 16.0, 0.0])
    signal = _verified(source, target).signals["shared_side"]
    assert signal.value is None and signal.passed is None


def test_a_ground_that_is_not_level_in_the_sources_frame_is_not_judged():
    # the same upside-down street, its source frame turned 90 degrees about x: its z axis lies in the ground, so
    # the plane is no ground of the source's frame and its side says nothing of the pose
    rng = np.random.default_rng(3)
    target = _street(rng)
    source = _street(rng) * np.array([1.0, 1.0, -1.0])
    turned = Transform(np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]), np.zeros(3), 1.0)
    local = turned.inverse().apply(source)
    signal = verify(local, target, turned, NearestTree(target), 0.3, 0.4).signals["shared_side"]
    assert signal.value is None


def test_an_object_without_a_dominant_plane_is_not_judged():
    # a sphere: no plane holds a fifth of it, so which side its rest lies on says nothing
    rng = np.random.default_rng(7)
    sphere = rng.normal(size=(8000, 3))
    sphere /= np.linalg.norm(sphere, axis=1)[:, None]
    other = rng.normal(size=(8000, 3))
    other /= np.linalg.norm(other, axis=1)[:, None]
    signal = verify(other, sphere, Transform.identity(3), NearestTree(sphere), 0.06, 0.05).signals["shared_side"]
    assert signal.value is None and signal.passed is None


def test_a_plane_that_holds_too_little_of_either_scan_is_not_judged():
    rng = np.random.default_rng(9)
    points = rng.uniform(-1, 1, (3000, 3))
    points[:300, 2] = 0.0  # a tenth of the cloud on the plane z = 0
    normals = np.tile([0.0, 0.0, 1.0], (300, 1))
    up = np.array([0.0, 0.0, 1.0])
    value, share = shared_side.side_agreement(points[:300], normals, 0.01, points, points * np.array([1, 1, -1.0]), up)
    assert value is None and share < shared_side.MIN_PLANE_SHARE


@needs_realdata()
def test_the_lidar_pair_at_its_reference_pose_shares_its_ground(cli):
    lidar = REALDATA / "small_gicp"
    run = cli(
        "check", lidar / "source.ply", lidar / "target.ply", "--transform", lidar / "T_target_source.txt", "--json"
    )
    assert run.code == 0, run.err
    signal = json.loads(run.out)["verification"]["signals"]["shared_side"]
    assert signal["passed"] is True and signal["value"] >= MIN_SHARED_SIDE + 0.3  # 1.0: the ground holds half


@pytest.mark.long
@needs_realdata()
@pytest.mark.parametrize("build", [street_mirror_upside_down, street_halves_at_a_seam])
def test_street_controls_are_refused(build, cli, tmp_path):
    source, target = build().write(tmp_path)
    out = tmp_path / "T.txt"
    run = cli("align", source, target, "--json", "-t", out)
    assert run.code == 1, run.err
    assert not out.exists()
    assert json.loads(run.out)["status"] == "error"


# Issue #22's walk (benchmarks/scan_generator.cut_walk, N = 24, radius 10 m, seed 0): two pairs with no overlap
# at the truth (24 and 22 m apart) were answered confident at these poses (main, 2026-12-22). Scan 0 onto scan
# 12, 169 degrees off about the walk: tile 0 on its mirror copy upside down, the ground on the ground and the
# street below it (core stability refuses it too since it was added). Scan 18 onto scan 7, 159 degrees off about
# the vertical: the facades at two tile seams on each other, the streets on either side.
WALK_WRONG = {
    (0, 12): [
        [0.5896065417876375, -0.7773544405401884, -0.21928109734692905, 2.3982584821222837],
        [-0.7777634070616845, -0.6196539172986838, 0.105418714715164, 7.640390629518215],
        [-0.21782609696045035, 0.10839324955386702, -0.9699498414527059, 20.93041601565505],
        [0.0, 0.0, 0.0, 1.0],
    ],
    (18, 7): [
        [0.9876126435787038, 0.04338579405783695, 0.1507943603635615, 65.77955584725333],
        [-0.02195380067869162, 0.9897680239651611, -0.14098684113016213, 1.4025851651587349],
        [-0.15536826213627108, 0.1359298775474775, 0.9784598977529336, 1.6761026709781035],
        [0.0, 0.0, 0.0, 1.0],
    ],
}


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    """The walk's scans 0, 7, 12 and 18 as PLY files (the whole walk is cut: its noise and frames are drawn in
    order), with their true poses."""
    import importlib
    import sys

    sys.path.insert(0, str(REPO / "benchmarks"))
    try:
        generator = importlib.import_module("scan_generator")
    finally:
        sys.path.remove(str(REPO / "benchmarks"))
    scans = generator.cut_walk(generator.scene(), 24, 10.0, 0)
    folder = tmp_path_factory.mktemp("walk")
    files, poses = {}, {}
    for k in (0, 7, 12, 18):
        generator.write_scans([scans[k]], folder / str(k))
        files[k], poses[k] = folder / str(k) / "scan_000.ply", scans[k].pose
    return files, poses


def _wrong_pose(walk, pair, folder):
    files, poses = walk
    truth = np.linalg.inv(poses[pair[1]]) @ poses[pair[0]]
    wrong = np.array(WALK_WRONG[pair])
    turn = wrong[:3, :3] @ truth[:3, :3].T
    assert np.degrees(np.arccos((np.trace(turn) - 1) / 2)) > 150  # the pose is the wrong one
    path = folder / "wrong.txt"
    np.savetxt(path, wrong)
    return files[pair[0]], files[pair[1]], path


@pytest.mark.long
@needs_realdata()
def test_the_walks_tile_on_its_mirror_copy_upside_down_is_refused_by_the_shared_side(walk, cli, tmp_path):
    source, target, pose = _wrong_pose(walk, (0, 12), tmp_path)
    run = cli("check", source, target, "--transform", pose, "--json")
    signal = json.loads(run.out)["verification"]["signals"]["shared_side"]
    assert signal["passed"] is False and signal["value"] < 0.1  # 0.0: the whole street below the ground
    run = cli("align", source, target, "--json", "-t", tmp_path / "T.txt")
    assert run.code == 1, run.err
    assert not (tmp_path / "T.txt").exists()


@pytest.mark.long
@needs_realdata()
def test_the_walks_half_turned_seams_are_refused(walk, cli, tmp_path):
    """Scan 18 onto 7 passes shared_side (its plane is a facade, not a ground). Its best pose (168 degrees off) is
    refused by the full verification: residual spread 0.567 against 0.52, sharpness 0.395 against 0.38 (the
    2000-point screen's 0.562 and 0.388 are within its margin); the second (159 degrees) by beyond_planes, 0.044
    (docs/verification.md, 'The shared ground')."""
    source, target, _ = _wrong_pose(walk, (18, 7), tmp_path)
    run = cli("align", source, target, "--json", "-t", tmp_path / "T.txt")
    assert run.code == 1, run.err


def _dominant_plane_by_einsum(points, normals, distance):  # type: ignore[no-untyped-def]
    """The formulation dominant_plane replaced (np.einsum of the heights): the oracle of its answers."""
    step = max(1, -(-points.shape[0] // 256))
    anchors, axes = points[::step], normals[::step]
    heights = np.abs(np.einsum("hk,nk->hn", axes, points) - np.einsum("hk,hk->h", axes, anchors)[:, None])
    on = (heights <= distance) & (np.abs(axes @ normals.T) >= np.cos(np.radians(30.0)))
    best = int(np.argmax(on.sum(axis=1)))
    return axes[best], anchors[best], on[best]


def test_the_dominant_plane_is_the_einsum_formulations_bit_for_bit() -> None:
    from pointalign.core.registration.shared_side import _products, dominant_plane

    rng = np.random.default_rng(26)
    for trial in range(60):
        n = int(rng.integers(3, 6000))
        points = rng.normal(size=(n, 3)) * rng.uniform(0.01, 100) + rng.normal(size=3) * 1e4  # far from the origin
        points[:, 2] = np.round(points[:, 2], 1) if trial % 2 else points[:, 2]  # planes
        normals = rng.normal(size=(n, 3))
        normals /= np.linalg.norm(normals, axis=1)[:, None]
        normals[: n // 2] = [0.0, 0.0, 1.0] if trial % 3 == 0 else normals[: n // 2]  # signed zeros in the products
        distance = float(rng.uniform(0.001, 0.5)) * float(np.abs(points).max())
        expected = _dominant_plane_by_einsum(points, normals, distance)
        found = dominant_plane(points, normals, distance)
        assert found is not None
        assert all(a.tobytes() == b.tobytes() for a, b in zip(found, expected, strict=True))
        axes = normals[:: max(1, -(-n // 256))]
        products = np.abs(_products(axes, np.ascontiguousarray(points.T)))
        assert products.tobytes() == np.abs(np.einsum("hk,nk->hn", axes, points)).tobytes()
