"""Scans given as tables or arrays are clouds (the contract's "Pairing"): two fixed-size LiDAR-like frames of
equal counts, saved as CSV with an ``x,y,z`` header (PDAL ``writers.text`` style) or ``"X","Y","Z"``, or handed
to ``pointalign.align`` as two arrays, are registered by features, never paired row by row."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import pointalign
from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.io.clouds.formats import read_cloud

from .conftest import REALDATA, SAMPLE_DATA, needs_realdata

FRAME = 32 * 1024  # a 32-beam sensor's fixed-size frame
MOTION = Transform(Rotation.from_euler("z", 3.0, degrees=True).as_matrix(), np.array([0.4, 0.0, 0.0]), 1.0)


def _frames(points: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray, Transform]:
    """Two frames of ``size`` points each drawn apart from one cloud (no row of one is a row of the other),
    the second moved 0.4 m and turned 3 degrees about its centre: the truth maps the first onto the second."""
    rng = np.random.default_rng(5)
    order = rng.permutation(points.shape[0])
    first, second = points[order[:size]], points[order[size : 2 * size]]
    centre = points.mean(axis=0)
    truth = Transform(MOTION.rotation, centre + MOTION.translation - MOTION.rotation @ centre, 1.0)
    return first, truth.apply(second), truth


def _table(path, points: np.ndarray, header: str):
    path.write_text(header + "\n" + "\n".join(",".join(repr(float(v)) for v in p) for p in points) + "\n")
    return path


def _assert_registered(found: Transform, truth: Transform, degrees: float, distance: float) -> None:
    assert rotation_difference_deg(found, truth) < degrees
    assert np.linalg.norm(found.translation - truth.translation) < distance


@pytest.mark.realdata
@needs_realdata()
@pytest.mark.parametrize("header", ["x,y,z", '"X","Y","Z"'])
def test_two_lidar_frames_as_csv_are_registered_not_paired_by_row(cli, tmp_path, header):
    lidar = read_cloud(str(REALDATA / "small_gicp" / "target.ply")).points
    first, second, truth = _frames(lidar, min(FRAME, lidar.shape[0] // 2))
    a, b = _table(tmp_path / "frame_0.csv", first, header), _table(tmp_path / "frame_1.csv", second, header)
    run = cli("align", a, b, "--json")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["pairing"] == "features" and doc["pairing_rule"] == "tables_without_ids"
    assert doc["verification"]["verdict"] == "confident"
    _assert_registered(Transform.from_matrix(doc["transform"]["matrix"]), truth, 1.0, 0.2)
    assert "tables_without_ids" in run.err and "never paired by row" in run.err  # the summary's rule line


@pytest.mark.realdata
@needs_realdata()
def test_two_lidar_frames_as_arrays_are_registered_not_paired_by_row():
    lidar = read_cloud(str(REALDATA / "small_gicp" / "target.ply")).points
    first, second, truth = _frames(lidar, min(FRAME, lidar.shape[0] // 2))
    result = pointalign.align(first, second)
    assert result.pairing == "features" and result.pairing_rule == "tables_without_ids"
    _assert_registered(Transform.from_matrix(result.transform.matrix), truth, 1.0, 0.2)


def test_two_arrays_of_a_scan_are_registered_not_paired_by_row():
    """Always run: the bundled scan as two arrays of equal counts whose rows do not correspond."""
    scan = read_cloud(str(SAMPLE_DATA / "scan_a.ply")).points
    first, second, truth = _frames(scan, scan.shape[0] // 2)
    result = pointalign.align(first, second)
    assert result.pairing == "features" and result.pairing_rule == "tables_without_ids"
    diagonal = float(np.linalg.norm(np.ptp(scan, axis=0)))
    _assert_registered(Transform.from_matrix(result.transform.matrix), truth, 1.0, 0.01 * diagonal)


def test_row_pairing_of_arrays_needs_pairing_index(rng):
    x = rng.uniform(-50, 50, (12, 3))
    y = x + np.array([1.0, 2.0, 3.0])
    result = pointalign.align(x, y, pairing="index")
    assert result.pairing == "index" and result.pairing_rule == "requested"
    assert np.allclose(result.transform.translation, [1, 2, 3], atol=1e-9)
