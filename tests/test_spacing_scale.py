"""Scale from the scene and the points (issue #22 item 5): the automatic voxel is no wider than the cloud's thinnest
extent, and the last ICP distance (the inlier distance the verification measures at) follows the spacing, not a
coarse voxel."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pointalign.core.geometry.spacing import residual_spacing
from pointalign.core.registration.nearest import NearestTree
from pointalign.pipeline.clouds.voxels import MOST_CELLS, TARGET_CELLS, automatic_voxel


def _terrain(size: float, spacing: float, relief: float, seed: int = 3) -> np.ndarray:
    """A rolling surface (heights of about ``relief``) on a jittered grid ``spacing`` apart: ``(size / spacing)^2``
    points."""
    rng = np.random.default_rng(seed)
    u = np.arange(0.0, size, spacing)
    x, y = (a.ravel() for a in np.meshgrid(u, u))
    x = x + rng.uniform(-0.2, 0.2, x.shape) * spacing
    y = y + rng.uniform(-0.2, 0.2, y.shape) * spacing
    z = relief * np.sin(x / (0.2 * size)) * np.cos(y / (0.3 * size))
    return np.column_stack([x, y, z])


def _thinnest(points: np.ndarray) -> float:
    return float(np.sqrt(np.linalg.eigvalsh(np.cov(points.T))[0]))


def test_a_wide_tile_gets_a_voxel_no_wider_than_its_relief() -> None:
    """500 x 500 at spacing 1 with 10 m hills: 2500 cells alone would be 10 m wide, more than the relief's 2.5 m
    standard deviation; the bound gives the relief, or the voxel of MOST_CELLS cells."""
    points = _terrain(500.0, 1.0, 10.0)
    voxel, spacing = automatic_voxel(points, NearestTree(points))
    cells = np.unique(np.floor(points / voxel).astype(np.int64), axis=0).shape[0]
    assert voxel <= _thinnest(points) * 1.001 or cells >= 0.9 * MOST_CELLS
    assert cells <= 1.1 * MOST_CELLS
    assert voxel >= 2.5 * spacing


def test_a_dense_scan_keeps_its_voxel_whatever_its_point_count() -> None:
    """The bound follows the scene, not the sampling: the same surface at 4x the points keeps its voxel (a bound
    from the spacing would halve it, and the features' cost and the last ICP distance with it)."""
    sparse = _terrain(0.2, 0.001, 0.05)
    dense = _terrain(0.2, 0.0005, 0.05, seed=4)
    a, b = automatic_voxel(sparse)[0], automatic_voxel(dense)[0]
    assert b == pytest.approx(a, rel=0.1)
    cells = np.unique(np.floor(sparse / a).astype(np.int64), axis=0).shape[0]
    assert 0.6 * TARGET_CELLS < cells < 1.6 * TARGET_CELLS  # an object-like scan: the cell count's voxel


def test_the_inlier_distance_follows_the_spacing_not_a_coarse_voxel(cli, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """With --voxel far coarser than the automatic one, the last ICP distance (and the inlier distance) is at most
    half the automatic voxel: max(3 spacings, half the automatic voxel), not half the given voxel. The spacing is the
    one a right pose's residuals see: the target is every other column of the grid, lines 2 apart, so half that gap
    (0.95), not the median spacing along a line (0.91)."""
    points = _terrain(120.0, 1.0, 6.0, seed=5)
    bumps = np.random.default_rng(9).uniform(0, 120, (40, 2))
    for bx, by in bumps:  # boxes on the ground: structure for the features
        near = (np.abs(points[:, 0] - bx) < 3) & (np.abs(points[:, 1] - by) < 2)
        points[near, 2] += 4.0
    a = np.radians(10.0)
    rotation = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    source, target = points[::2], points[1::2] @ rotation.T + np.array([2.0, -1.0, 0.5])
    np.savetxt(tmp_path / "s.xyz", source)
    np.savetxt(tmp_path / "t.xyz", target)
    local = target - target[:: max(1, target.shape[0] // 1024)].mean(axis=0)
    tree = NearestTree(local)
    automatic, spacing = automatic_voxel(local, tree)
    spacing = residual_spacing(local, tree, spacing)
    coarse = 4 * automatic
    run = cli("align", tmp_path / "s.xyz", tmp_path / "t.xyz", "--voxel", coarse, "--json", "--accept-unverified")
    assert run.code in (0, 1), run.err
    document = json.loads(run.out)
    assert document["icp"]["max_distance"] == pytest.approx(max(3 * spacing, 0.5 * automatic), rel=1e-6)
    assert document["inliers"]["threshold"] == pytest.approx(document["icp"]["max_distance"])
    assert document["icp"]["max_distance"] < 0.5 * coarse


@pytest.mark.slow
def test_a_synthetic_airborne_tile_is_solved_with_the_automatic_voxel(cli, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Two strips of a 500 m tile at about 1 m (tests/airborne_tile.py, synthetic), UTM-like coordinates: the cell
    count alone chose 11.3 m and the last ICP distance 5.7 m (0.095 degrees off); bounded by the relief, the voxel
    is 6.6 m and the pose within 0.05 degrees."""
    from pointalign.core.geometry.transform import Transform, rotation_difference_deg
    from tests.airborne_tile import write

    source, target, truth = write(tmp_path)
    run = cli("align", source, target, "--json")
    assert run.code == 0, run.err
    document = json.loads(run.out)
    assert document["verification"]["verdict"] == "confident"
    assert document["pairing_detail"]["voxel"] < 8.0
    found = Transform.from_matrix(np.array(document["transform"]["matrix"]))
    assert rotation_difference_deg(found, Transform.from_matrix(truth)) < 0.05
    # the translation at the strips' middle (in UTM coordinates the matrix's own translation holds the lever arm)
    from pointalign.io.clouds.formats import read_cloud

    centre = read_cloud(str(source), "error").points.mean(axis=0)
    assert np.linalg.norm(found.apply(centre[None])[0] - Transform.from_matrix(truth).apply(centre[None])[0]) < 1.5
