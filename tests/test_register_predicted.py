"""``register``: a pair whose scans the edges found before it connect starts from the pose they predict (ICP,
verified, no RANSAC), and goes through its features only when that ICP does not settle there."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.io.clouds.formats import read_cloud
from pointalign.pipeline.many_scans.edges.edge import EdgeJob, register_edge
from pointalign.pipeline.many_scans.edges.pair import pair_options, prepare_scans
from pointalign.pipeline.many_scans.register import serial_runner
from pointalign.pipeline.options import AlignOptions
from tests.conftest import SAMPLE_DATA
from tests.pair_calls import count_feature_searches

SCANS = SAMPLE_DATA / "scans"
TRUTH = SAMPLE_DATA / "scans_truth"


def _truth(name: str) -> np.ndarray:
    return np.loadtxt(TRUTH / f"{name}.txt")


@pytest.mark.long  # three registrations of sample scans
def test_the_pair_the_first_edges_connect_starts_from_their_pose_without_ransac(cli, monkeypatch):
    calls = count_feature_searches(monkeypatch)
    names = ("scan_0", "scan_1", "scan_4")  # 0 sees 1 and 4: the third pair is predicted by the first two
    run = cli("register", *[SCANS / f"{n}.ply" for n in names], "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    starts = [e["start"] for e in doc["edges"]]
    assert sorted(starts) == ["features", "features", "predicted"]
    assert calls.count(True) == 2 and calls.count(False) == 1  # one feature search fewer
    predicted = next(e for e in doc["edges"] if e["start"] == "predicted")
    truth = np.linalg.inv(_truth(predicted["target"])) @ _truth(predicted["source"])
    assert rotation_difference_deg(Transform.from_matrix(predicted["matrix"]), Transform.from_matrix(truth)) < 0.5
    for scan in doc["scans"]:
        assert (
            rotation_difference_deg(Transform.from_matrix(scan["pose"]), Transform.from_matrix(_truth(scan["name"])))
            < 0.5
        )


def _job(init: np.ndarray, min_overlap: float) -> EdgeJob:
    clouds = [read_cloud(str(SCANS / f"{n}.ply")).points for n in ("scan_1", "scan_0")]
    options = AlignOptions()
    prepared, voxel = prepare_scans(clouds, 1, options, serial_runner)
    pair = pair_options(options, voxel, prepared[1])
    names = ("scan_1", "scan_0")
    return EdgeJob(1, 0, *clouds, names, pair, min_overlap, prepared[0], prepared[1], init, predicted=True)


@pytest.mark.long
def test_a_predicted_pair_refused_at_its_predicted_pose_is_searched_from_its_features_and_a_wrong_one_is(monkeypatch):
    """--min-overlap above the pair's overlap: from the right pose the pair is refused, and its features are
    searched all the same (a prediction from a wrong edge must not spare the search that could contradict it);
    from a pose 90 degrees off, ICP does not stay there, and the features are searched and find the pose."""
    right = np.linalg.inv(_truth("scan_0")) @ _truth("scan_1")
    calls = count_feature_searches(monkeypatch)
    refused = register_edge(_job(right, 0.99))
    assert refused.edge is None and refused.start == "features", refused.skipped
    # the feature path ran after the predicted start: its screen (or its search) refused the pair too
    assert refused.kind in {"screened", "low_overlap"} and calls[0] is False, (refused.kind, calls)
    assert "(and from the predicted pose: overlap" in refused.skipped, refused.skipped
    quarter = np.eye(4)
    quarter[:3, :3] = Rotation.from_rotvec([0.0, 0.0, np.pi / 2]).as_matrix()
    calls.clear()
    found = register_edge(_job(right @ quarter, 0.3))
    assert calls == [False, True]  # refused from the wrong pose, then the features
    assert found.edge is not None and found.start == "features"
    assert rotation_difference_deg(Transform.from_matrix(found.edge.transform), Transform.from_matrix(right)) < 0.5
