"""Decimated ring LiDAR (issue #22): a right pose's residuals follow the gap between the rings, not the spacing
along one; the inlier distance and the spread's bound follow it (core.geometry.spacing.residual_spacing), so every
other point of a Velodyne pair is solved, not refused, and even samplings keep their median spacing."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pointalign.core.geometry.spacing import across_spacing, median_spacing, residual_spacing
from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.io.clouds.cloud import Cloud
from pointalign.io.clouds.formats import cloud_bytes, read_cloud
from pointalign.io.transforms import read_transform

from .conftest import REALDATA, needs_realdata


def lines(along: float, across: float, rng: np.random.Generator, count: int = 20) -> np.ndarray:
    """Parallel lines ``across`` apart, points ``along`` apart on each (a LiDAR's rings on the ground)."""
    x = np.arange(0.0, 4.0, along)
    points = np.concatenate([np.c_[x, np.full_like(x, j * across), np.zeros_like(x)] for j in range(count)])
    return points + rng.normal(0.0, along / 50, points.shape)


@pytest.mark.parametrize("scale", [1.0, 1e-6, 1e4])
def test_the_spacing_across_lines_is_the_gap_between_them(rng, scale):
    points = lines(0.01, 0.2, rng) * scale
    assert median_spacing(points) == pytest.approx(0.01 * scale, rel=0.05)
    assert across_spacing(points) == pytest.approx(0.2 * scale, rel=0.05)
    assert residual_spacing(points) == pytest.approx(0.1 * scale, rel=0.05)


@pytest.mark.parametrize("kind", ["random", "grid", "sphere"])
def test_an_even_sampling_keeps_its_median_spacing(rng, kind):
    if kind == "random":  # the worst even case: 1.88 median spacings across, under the 2 that would change it
        points = np.c_[rng.random((20_000, 2)), np.zeros(20_000)]
    elif kind == "grid":
        u, v = np.meshgrid(np.arange(100.0), np.arange(100.0))
        points = np.c_[u.ravel(), v.ravel(), np.zeros(u.size)] * 0.01
    else:
        points = rng.normal(size=(20_000, 3))
        points /= np.linalg.norm(points, axis=1)[:, None]
    spacing = median_spacing(points)
    assert across_spacing(points) < 1.95 * spacing
    assert residual_spacing(points) == spacing


LIDAR = {  # pairs of ring LiDAR frames, each with its own reference pose and tolerance (degrees, metres)
    "small_gicp": ("small_gicp/source.ply", "small_gicp/target.ply", "small_gicp/T_target_source.txt", 2.5, 0.2),
    "fast_gicp": ("fast_gicp/251371071.pcd", "fast_gicp/251370668.pcd", "fast_gicp/T_target_source.txt", 1.0, 0.05),
}


def _decimated(folder, pair: str, stride: str) -> tuple[list, Transform, float, float]:
    """The pair read at ``stride`` (every k-th point, or ``half``: each point kept with probability 0.5)."""
    source, target, truth, degrees, metres = LIDAR[pair]
    paths = []
    for role, name in (("source", source), ("target", target)):
        points = read_cloud(str(REALDATA / name)).points
        if stride == "half":
            points = points[np.random.default_rng(0).random(points.shape[0]) < 0.5]
        else:
            points = points[:: int(stride)]
        path = folder / f"{role}_{stride}.ply"
        path.write_bytes(cloud_bytes(str(path), Cloud(points)))
        paths.append(path)
    return paths, read_transform(str(REALDATA / truth)), degrees, metres


@pytest.mark.realdata
@needs_realdata()
@pytest.mark.parametrize("stride", ["2", "4"])
def test_the_reference_pose_of_a_decimated_lidar_pair_is_confirmed(cli, tmp_path, stride):
    """Every other and every fourth point (the file's order interleaves the rings: half or a quarter of them kept),
    judged at the reference pose: main measured residual_spread 0.53-0.54 at inlier distances of 0.10 and 0.065 m
    (half a voxel that shrinks with the cells left) and exited 3."""
    paths, truth, _, _ = _decimated(tmp_path, "small_gicp", stride)
    truth_path = tmp_path / "truth.txt"
    np.savetxt(truth_path, truth.matrix)
    run = cli("check", *paths, "--transform", truth_path, "--json", "-q")
    assert run.code == 0, run.err
    verification = json.loads(run.out)["verification"]
    assert verification["verdict"] == "confident"
    assert verification["signals"]["residual_spread"]["value"] < 0.5


@pytest.mark.realdata
@needs_realdata()
@pytest.mark.long
@pytest.mark.parametrize("pair", LIDAR)
@pytest.mark.parametrize("stride", ["2", "3", "4", "half"])
def test_a_decimated_lidar_pair_registers_to_its_reference_pose(cli, tmp_path, pair, stride):
    """Before, strides 2 and 4 were refused by residual_spread (0.533, 0.541); stride 4 also slid 0.53 m."""
    paths, truth, degrees, metres = _decimated(tmp_path, pair, stride)
    run = cli("align", *paths, "--json", "-q")
    assert run.code == 0, run.err
    document = json.loads(run.out)
    assert document["verification"]["verdict"] == "confident"
    found = Transform.from_matrix(document["transform"]["matrix"])
    assert rotation_difference_deg(found, truth) < degrees
    assert np.linalg.norm(found.translation - truth.translation) < metres


@pytest.mark.realdata
@needs_realdata()
@pytest.mark.long
def test_only_the_ring_lidar_scans_of_realdata_change_their_spacing():
    """The residual spacing is the median spacing on every real scan but the Velodyne frames: their inlier
    distances, and so their result documents, are those measured before."""
    changed = []
    for folder in ("stanford_bunny_scans", "dragon_stand", "libpointmatcher", "fast_gicp", "small_gicp", "pcl_test"):
        for path in sorted((REALDATA / folder).glob("*")):
            if path.suffix not in (".ply", ".pcd", ".csv") or "correspondences" in path.name:
                continue
            points = read_cloud(str(path)).points
            if points.shape[0] < 100 or points.shape[1] != 3:
                continue
            if residual_spacing(points) > median_spacing(points):
                changed.append(f"{folder}/{path.name}")
    assert changed == [
        "fast_gicp/251370668.pcd",
        "fast_gicp/251371071.pcd",
        "small_gicp/source.ply",
        "small_gicp/target.ply",
    ]


def test_a_2d_scan_is_its_own_line(rng):
    """A 2-D laser scan (a curve) has no neighbour off its line within 48: the residuals of a right pose lie
    along the curve, so its spacing stays the median spacing (and its last ICP distance 3 of them)."""
    a = np.linspace(0.0, 2 * np.pi, 4000, endpoint=False)
    points = np.c_[np.cos(a), 2 * np.sin(a)] + rng.normal(0.0, 1e-4, (4000, 2))
    assert across_spacing(points) > 10 * median_spacing(points)
    assert residual_spacing(points) == median_spacing(points)
