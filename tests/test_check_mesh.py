"""`check` against a mesh measures to its surface (cloud-to-mesh, as CloudCompare's C2M), not to its vertices
(issue #24: points on a sphere measured 0.11 rmse to an icosphere's vertices), and says which."""

from __future__ import annotations

import json

import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")


def _on_sphere(count: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(count, 3))
    return directions / np.linalg.norm(directions, axis=1, keepdims=True)


@pytest.mark.parametrize("suffix", ["ply", "obj", "stl"])
def test_points_on_a_sphere_lie_on_its_mesh(cli, tmp_path, suffix):
    mesh = trimesh.creation.icosphere(subdivisions=2)  # 320 faces: vertices 0.2 apart
    mesh.export(tmp_path / f"sphere.{suffix}")
    points = _on_sphere(2000) * 1.0
    np.savetxt(tmp_path / "points.xyz", points)
    run = cli("check", tmp_path / "points.xyz", tmp_path / f"sphere.{suffix}", "--inlier-distance", "0.5", "--json")
    assert run.code in (0, 3), run.err
    document = json.loads(run.out)
    assert document["measured_to"] == "surface"
    # the icosphere's flat faces lie within 0.03 of the true sphere; its vertices are 0.1 away on average
    assert document["residuals"]["rmse"] < 0.03 and document["inliers"]["ratio"] == 1.0
    run = cli("check", tmp_path / "points.xyz", tmp_path / f"sphere.{suffix}", "--inlier-distance", "0.5")
    assert "to the mesh's surface" in run.err


def test_exact_distances_to_a_triangle_far_from_the_origin(tmp_path):
    from pointalign.pipeline.check import surface_distances

    origin = np.array([512345.678, 4101234.567, 112.3])
    triangle = origin + np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 10.0, 0.0]])
    queries = origin + np.array([[1.0, 1.0, 0.25], [1.0, 1.0, -0.5], [13.0, 0.0, 0.0]])
    found = surface_distances(triangle, np.array([[0, 1, 2]]), queries)
    assert np.allclose(found, [0.25, 0.5, 3.0], atol=1e-5)


def test_a_cloud_is_still_measured_to_its_points(cli):
    from .conftest import SAMPLE_DATA

    truth = SAMPLE_DATA / "scan_b_from_a_truth.txt"
    run = cli("check", SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply", "--transform", truth, "--json")
    assert run.code == 0 and json.loads(run.out)["measured_to"] == "points"
