"""Duplicate and near-duplicate points (issue #25; merged and exported scans, PCL's NDT room scans store every
point twice) must not break the spacing, the automatic voxel or a registration: spacing is measured on
distinct points."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pointalign.core.geometry.spacing import median_spacing
from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.errors import PointAlignError
from pointalign.io.clouds.cloud import Cloud
from pointalign.io.clouds.formats import cloud_bytes, read_cloud
from pointalign.pipeline.clouds.voxels import automatic_voxel

from .conftest import REALDATA, SAMPLE_DATA, needs_realdata


def doubled(points: np.ndarray) -> np.ndarray:
    """Every point stored twice, the copies next to each other (PCL's room_scan1.pcd)."""
    return np.repeat(points, 2, axis=0)


def jittered(points: np.ndarray) -> np.ndarray:
    """Every point followed by a copy 1e-9 away (rounding in an export)."""
    copy = points + np.random.default_rng(3).normal(0, 1e-9, points.shape)
    return np.stack([points, copy], axis=1).reshape(-1, points.shape[1])


def quantised(points: np.ndarray) -> np.ndarray:
    """Doubled, then rounded to 1e-5 of the diagonal (a LAS scale): copies land on the same grid point."""
    step = 1e-5 * float(np.linalg.norm(np.ptp(points, axis=0)))
    return np.round(doubled(points) / step) * step


VARIANTS = {"doubled": doubled, "jittered": jittered, "quantised": quantised}


@pytest.mark.parametrize("variant", VARIANTS)
def test_spacing_and_voxel_ignore_copies_of_a_point(variant):
    scan = read_cloud(str(SAMPLE_DATA / "scan_b.ply")).points
    spacing, voxel = median_spacing(scan), automatic_voxel(scan)[0]
    copies = VARIANTS[variant](scan)
    assert median_spacing(copies) == pytest.approx(spacing, rel=0.05)
    assert automatic_voxel(copies)[0] == pytest.approx(voxel, rel=0.1)


def test_a_cloud_of_one_point_many_times_has_spacing_0():
    assert median_spacing(np.ones((100, 3))) == 0.0


@pytest.mark.parametrize("variant", VARIANTS)
def test_sample_scans_with_every_point_twice_register(cli, tmp_path, variant):
    truth = Transform.from_matrix(np.loadtxt(SAMPLE_DATA / "scan_b_from_a_truth.txt"))
    paths = []
    for name in ("scan_a", "scan_b"):
        points = VARIANTS[variant](read_cloud(str(SAMPLE_DATA / f"{name}.ply")).points)
        path = tmp_path / f"{name}_{variant}.ply"
        path.write_bytes(cloud_bytes(str(path), Cloud(points)))
        paths.append(path)
    run = cli("align", *paths, "--json", "-q")
    assert run.code == 0, run.err
    found = Transform.from_matrix(json.loads(run.out)["transform"]["matrix"])
    assert rotation_difference_deg(found, truth) < 0.5
    assert np.linalg.norm(found.translation - truth.translation) < 0.005


def _real_clouds() -> list:
    folders = ("stanford_bunny_scans", "dragon_stand", "libpointmatcher", "fast_gicp", "small_gicp", "pcl_test")
    found = []
    for folder in folders:
        for path in sorted((REALDATA / folder).glob("*")) if REALDATA.is_dir() else []:
            if path.suffix in (".ply", ".pcd", ".csv"):
                found.append(path)
    return found


@pytest.mark.realdata
@needs_realdata()
@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.long
def test_every_real_cloud_keeps_its_spacing_and_voxel_with_copies(variant):
    checked = 0
    for path in _real_clouds():
        try:
            points = read_cloud(str(path)).points
        except PointAlignError:  # a file of pairs or of another kind: not a cloud
            continue
        if points.shape[0] < 100 or points.shape[1] != 3:
            continue
        spacing, voxel = median_spacing(points), automatic_voxel(points)[0]
        copies = VARIANTS[variant](points)
        assert median_spacing(copies) == pytest.approx(spacing, rel=0.05), path.name
        assert automatic_voxel(copies)[0] == pytest.approx(voxel, rel=0.1), path.name
        checked += 1
    assert checked >= 10


@pytest.mark.realdata
@needs_realdata()
def test_a_real_room_pair_with_every_point_twice_registers(cli, tmp_path):
    """The PCL NDT room pair is not in ../shared/realdata: libpointmatcher's apartment pair, every point
    stored twice as room_scan1.pcd stores them, registers to its ground truth within 1 degree."""
    case = next(c for c in json.loads((REALDATA / "cases.json").read_text())["cases"] if "apartment" in c["name"])
    truth = Transform.from_matrix(np.array(case["T_target_source"]))
    paths = []
    for role in ("source", "target"):
        points = doubled(read_cloud(str(REALDATA / case[role])).points)
        path = tmp_path / f"{role}_twice.pcd"
        path.write_bytes(cloud_bytes(str(path), Cloud(points)))
        paths.append(path)
    run = cli("align", *paths, "--json", "-q")
    assert run.code == 0, run.err
    found = Transform.from_matrix(json.loads(run.out)["transform"]["matrix"])
    assert rotation_difference_deg(found, truth) < 1.0
    assert np.linalg.norm(found.translation - truth.translation) < case["tolerance_distance"]


def quantised_to_spacing(points: np.ndarray) -> np.ndarray:
    """Rounded to 1/100 of the cloud's median spacing (a coarse export grid; copies may land together)."""
    step = median_spacing(points) / 100
    return np.round(points / step) * step


# Every variant of a pair is compared with the same pair as read, each registered by the CLI.
SAME_POSE_VARIANTS = {"doubled": doubled, "jittered": jittered, "quantised": quantised_to_spacing}
# The real pairs that the registration tests use (test_realdata_clouds), with the stride each is read at: every
# other point of the bunny (fast); the LiDAR pair whole (every other point of it: see below).
REAL_PAIRS = {
    "bunny bun045 -> bun000": ("stanford_bunny_scans/bun045.ply", "stanford_bunny_scans/bun000.ply", 2),
    "LiDAR small_gicp": ("small_gicp/source.ply", "small_gicp/target.ply", 1),
}


def _registered(cli, folder, pair, variant=None) -> Transform:
    paths = []
    *names, stride = pair
    for role, name in zip(("source", "target"), names, strict=True):
        points = read_cloud(str(REALDATA / name)).points[::stride]
        if variant is not None:
            points = SAME_POSE_VARIANTS[variant](points)
        path = folder / f"{role}_{variant}.ply"
        path.write_bytes(cloud_bytes(str(path), Cloud(points)))
        paths.append(path)
    run = cli("align", *paths, "--json", "-q")
    assert run.code == 0, (pair, variant, run.err)
    return Transform.from_matrix(json.loads(run.out)["transform"]["matrix"])


@pytest.mark.realdata
@needs_realdata()
@pytest.mark.parametrize("pair", REAL_PAIRS)
def test_real_pairs_register_the_same_duplicated_jittered_and_quantised(cli, tmp_path, pair):
    as_read = _registered(cli, tmp_path, REAL_PAIRS[pair])
    for variant in SAME_POSE_VARIANTS:
        found = _registered(cli, tmp_path, REAL_PAIRS[pair], variant)
        assert rotation_difference_deg(found, as_read) < 0.1, (pair, variant)


@pytest.mark.realdata
@needs_realdata()
def test_every_other_point_of_the_lidar_pair_registers(cli, tmp_path):
    """Issue #22: every other point of the small_gicp LiDAR pair was refused at its right pose by residual_spread
    (0.533 against 0.52); the inlier distance now follows the gap between the rings (core.geometry.spacing.
    residual_spacing; more strides in tests/test_ring_lidar.py)."""
    from pointalign.io.transforms import read_transform

    source, target, _ = REAL_PAIRS["LiDAR small_gicp"]
    found = _registered(cli, tmp_path, (source, target, 2))
    truth = read_transform(str(REALDATA / "small_gicp/T_target_source.txt"))
    assert rotation_difference_deg(found, truth) < 2.5  # small_gicp's own tolerance: 2.5 degrees, 0.2 m
    assert np.linalg.norm(found.translation - truth.translation) < 0.2
