"""Constrained models on real data: PCL's office keypoint scans are gravity-aligned (134 degrees of yaw apart)."""

import json

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from tests.conftest import REALDATA, needs_realdata

pytestmark = [pytest.mark.realdata, needs_realdata()]


def test_pcl_office_keypoints_with_the_yaw_model(cli):
    """--model yaw (features, RANSAC on 2-point samples, point-to-plane ICP about z) lands within PCL's own
    10 degrees and 1 m of its reference pose, and the rotation is exactly about z."""
    case = next(c for c in json.loads((REALDATA / "peer_vectors.json").read_text())["cases"] if "office" in c["id"])
    expected = np.array(case["expected"]["T_office1_to_office2"])
    u, _, vt = np.linalg.svd(expected[:3, :3])  # the reference is rounded to 4 decimals: the nearest rotation
    truth = Transform(u @ vt, expected[:3, 3])
    keypoints = REALDATA / "pcl_test"
    office1, office2 = keypoints / "office1_keypoints.pcd", keypoints / "office2_keypoints.pcd"
    # features asked for: under --model yaw, auto would pick phase correlation (#16), which sparse keypoints defeat
    run = cli("align", office1, office2, "--model", "yaw", "--pairing", "features", "--json")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    found = Transform.from_matrix(doc["transform"]["matrix"])
    assert doc["model"] == "yaw" and doc["icp"]["method"] == "plane"
    assert np.allclose(found.rotation[:, 2], [0, 0, 1], atol=1e-12)
    assert rotation_difference_deg(found, truth) < 10.0
    assert np.linalg.norm(found.translation - truth.translation) < 1.0
