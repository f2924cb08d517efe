"""Scale from the points (issue #22 item 5): the automatic voxel is bounded by the surface spacing, and the last ICP
distance (the inlier distance the verification measures at) follows the spacing, not a coarse voxel."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pointalign.core.nearest import NearestTree
from pointalign.core.spacing import median_spacing, surface_spacing
from pointalign.pipeline.clouds.voxels import SURFACE_SPACINGS, TARGET_CELLS, automatic_voxel


def _terrain(size: float, spacing: float, seed: int = 3) -> np.ndarray:
    """A rolling surface sampled on a jittered grid ``spacing`` apart: known spacing, ``(size / spacing)^2`` points."""
    rng = np.random.default_rng(seed)
    u = np.arange(0.0, size, spacing)
    x, y = (a.ravel() for a in np.meshgrid(u, u))
    x = x + rng.uniform(-0.2, 0.2, x.shape) * spacing
    y = y + rng.uniform(-0.2, 0.2, y.shape) * spacing
    z = 0.05 * size * np.sin(x / (0.2 * size)) * np.cos(y / (0.3 * size))
    return np.column_stack([x, y, z])


def test_surface_spacing_of_an_even_sampling_is_its_spacing() -> None:
    for spacing in (0.001, 1.0):  # scale-free: millimetres or metres
        points = _terrain(300 * spacing, spacing)
        measured = surface_spacing(points, 10 * spacing, NearestTree(points))
        assert 0.8 * spacing < measured < 1.1 * spacing


def test_surface_spacing_is_the_rings_not_their_tight_step() -> None:
    """Lines 0.5 apart holding points 0.02 apart (a scanner's rings): the nearest neighbour sees only the step
    along a line; eight neighbours reach well past it (on a real scan the probes spread over the occupied space
    weigh the sparse far rings as much as the dense near field, which is most of the difference)."""
    step, gap = 0.02, 0.5
    x, y = np.meshgrid(np.arange(0.0, 40.0, step), np.arange(0.0, 40.0, gap))
    points = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    measured = surface_spacing(points, 1.0, NearestTree(points))
    assert median_spacing(points) == pytest.approx(step)
    assert measured > 2 * step


def test_a_wide_evenly_sampled_tile_gets_a_voxel_of_a_few_spacings() -> None:
    """500 x 500 at spacing 1: the cell count alone gives about 10 (sqrt(250000 / 2500)); the bound gives at
    most 6 surface spacings."""
    points = _terrain(500.0, 1.0)
    voxel, spacing = automatic_voxel(points, NearestTree(points))
    assert spacing == pytest.approx(1.0, rel=0.35)  # the nearest distinct neighbour of a jittered grid
    assert voxel <= SURFACE_SPACINGS * 1.1
    assert voxel >= 2.5 * spacing


def test_a_compact_scan_keeps_the_cell_count_voxel() -> None:
    """An object scan at 40k points lands near 4 spacings with 2500 cells: the bound leaves it alone."""
    points = _terrain(200 * 0.001, 0.001)  # 40 000 points, 0.2 m at 1 mm
    voxel, _ = automatic_voxel(points, NearestTree(points))
    cells = np.unique(np.floor(points / voxel).astype(np.int64), axis=0).shape[0]
    assert 0.6 * TARGET_CELLS < cells < 1.6 * TARGET_CELLS


def test_the_inlier_distance_follows_the_spacing_not_a_coarse_voxel(cli, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """With --voxel far coarser than the automatic one, the last ICP distance (and the inlier distance) is at most
    half the automatic voxel: max(3 spacings, half the automatic voxel), not half the given voxel."""
    points = _terrain(120.0, 1.0, seed=5)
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
    automatic, spacing = automatic_voxel(local, NearestTree(local))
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
    count alone chose 11.3 m and the last ICP distance 5.7 m (0.095 degrees off); bounded by the spacing, the voxel
    is about 7 m and the pose within 0.05 degrees."""
    from pointalign.core.transform import Transform, rotation_difference_deg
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
