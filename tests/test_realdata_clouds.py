"""The accuracy checks of ../shared/realdata that any user could run (skipped when it is absent)."""

import json

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.io.transforms import read_transform
from tests.conftest import REALDATA, needs_realdata

pytestmark = [needs_realdata(), pytest.mark.realdata, pytest.mark.long]  # full registrations of real scans

BUNNY_PAIRS = [
    ("bun045", "bun000"),
    ("bun090", "bun045"),
    ("bun090", "bun000"),
    ("bun315", "bun270"),
    ("bun000", "bun315"),
    ("bun180", "bun090"),
    ("chin", "bun000"),
]


def _bunny_truth(source: str, target: str) -> Transform:
    poses = next(iter(json.loads((REALDATA / "stanford_bunny_scans/bun_conf_as_matrices.json").read_text()).values()))
    world_from_source = np.array(poses[f"{source}.ply"])
    world_from_target = np.array(poses[f"{target}.ply"])
    return Transform.from_matrix(np.linalg.inv(world_from_target) @ world_from_source)


@pytest.mark.parametrize(("source", "target"), BUNNY_PAIRS)
def test_bunny_pairs_within_1_degree_and_2_mm(cli, source, target):
    scans = REALDATA / "stanford_bunny_scans"
    run = cli("align", scans / f"{source}.ply", scans / f"{target}.ply", "--json", "-q", "--require-converged")
    assert run.code == 0, run.err
    found = Transform.from_matrix(json.loads(run.out)["transform"]["matrix"])
    truth = _bunny_truth(source, target)
    assert rotation_difference_deg(found, truth) < 1.0
    assert np.linalg.norm(found.translation - truth.translation) < 0.002


def test_small_gicp_lidar_pair(cli):
    run = cli("align", REALDATA / "small_gicp/source.ply", REALDATA / "small_gicp/target.ply", "--json", "-q")
    assert run.code == 0, run.err
    found = Transform.from_matrix(json.loads(run.out)["transform"]["matrix"])
    truth = read_transform(str(REALDATA / "small_gicp/T_target_source.txt"))
    assert rotation_difference_deg(found, truth) < 0.5
    assert np.linalg.norm(found.translation - truth.translation) < 0.1


def test_pcl_bun4_ply_with_index_pairing(cli):
    derived = REALDATA / "pcl_test/derived"
    run = cli("align", derived / "bun4.ply", derived / "bun4_transformed_by_T_ref.ply", "--pairing", "index", "-q")
    assert run.code == 0, run.err
    matrix = np.loadtxt(run.out.splitlines())
    expected = read_transform(str(derived / "T_ref_bun4_to_transformed.txt"))
    assert np.abs(matrix - expected.matrix).max() < 1e-6


def test_pcl_pcd_files_read(cli):
    run = cli("info", REALDATA / "pcl_test/bun0.pcd", "--json")
    doc = json.loads(run.out)
    assert (
        run.code == 0 and doc["points"] == 397 and {a["name"] for a in doc["attributes"]} >= {"normal_x", "curvature"}
    )
    doc = json.loads(cli("info", REALDATA / "pcl_test/office1_keypoints.pcd", "--json").out)
    assert doc["format"] == "pcd (binary)" and doc["points"] == 1318


@pytest.mark.parametrize("voxel", [None, "0.45", "0.65", "1.0"])
def test_pcl_office_keypoints_within_pcls_10_degrees_and_1_m(cli, voxel):
    """The stretch case: sparse keypoints of two office scans, 134 degrees of yaw apart. 0.45 and 0.65 m
    are voxels where the first RANSAC answer is a wrong pose: the ICP verification must pick the right one."""
    case = next(c for c in json.loads((REALDATA / "peer_vectors.json").read_text())["cases"] if "office" in c["id"])
    expected = np.array(case["expected"]["T_office1_to_office2"])
    u, _, vt = np.linalg.svd(expected[:3, :3])  # the reference is rounded to 4 decimals: the nearest rotation
    truth = Transform(u @ vt, expected[:3, 3])
    keypoints = REALDATA / "pcl_test"
    extra = ["--voxel", voxel] if voxel else []
    run = cli("align", keypoints / "office1_keypoints.pcd", keypoints / "office2_keypoints.pcd", "--json", *extra)
    assert run.code == 0, run.err
    found = Transform.from_matrix(json.loads(run.out)["transform"]["matrix"])
    assert rotation_difference_deg(found, truth) < 10.0
    assert np.linalg.norm(found.translation - truth.translation) < 1.0
