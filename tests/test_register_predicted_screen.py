"""``register``: a pair refused at the pose the edges before it predict is spared its full feature search only
when its own screen (pipeline/many_scans/edges/screen.py), a search that knows nothing of the prediction, lands
at that pose too; a screen pose elsewhere sends it through the full search as before."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pointalign.io.clouds.formats import read_cloud
from pointalign.pipeline.many_scans.edges.edge import DEFAULT_MIN_OVERLAP, EdgeJob, register_edge
from pointalign.pipeline.many_scans.edges.pair import pair_options, prepare_scans, shared_features
from pointalign.pipeline.many_scans.register import serial_runner
from pointalign.pipeline.options import AlignOptions
from tests.conftest import REALDATA, needs_realdata
from tests.pair_calls import count_feature_searches

BUNNY = REALDATA / "stanford_bunny_scans"

pytestmark = [needs_realdata()]


@pytest.fixture(scope="module")
def top2_onto_bun270():
    """top2 -> bun270 as register's ten-scan run has it (the voxel of bun000, the reference), and the pose
    bun.conf gives it: 24 % of top2 overlaps bun270, below --min-overlap 0.25."""
    names = ("bun000", "top2", "bun270")
    clouds = [read_cloud(str(BUNNY / f"{n}.ply")).points for n in names]
    options = AlignOptions()
    prepared, voxel = prepare_scans(clouds, 0, options, serial_runner)
    pair = pair_options(options, voxel, prepared[2])
    matches = shared_features(prepared[1], prepared[2])[1]
    poses = next(iter(json.loads((BUNNY / "bun_conf_as_matrices.json").read_text()).values()))
    truth = np.linalg.inv(np.array(poses["bun270.ply"])) @ np.array(poses["top2.ply"])

    def job(init: np.ndarray) -> EdgeJob:
        return EdgeJob(
            1, 2, clouds[1], clouds[2], names[1:], pair, DEFAULT_MIN_OVERLAP, prepared[1], prepared[2], init,
            matches, predicted=True,
        )  # fmt: skip

    return job, truth


def test_a_pair_refused_where_its_own_screen_lands_too_skips_the_feature_search(top2_onto_bun270, monkeypatch):
    job, truth = top2_onto_bun270
    calls = count_feature_searches(monkeypatch)
    refused = register_edge(job(truth))
    assert refused.edge is None and refused.kind == "low_overlap", refused.skipped
    assert calls == [False]  # the ICP from the prediction only: no RANSAC, no refusal search
    assert "the pair's own search lands there too" in refused.skipped, refused.skipped


@pytest.mark.long  # the full feature search of a low-overlap pair
def test_a_prediction_the_screen_does_not_land_at_still_meets_the_full_search(top2_onto_bun270, monkeypatch):
    job, truth = top2_onto_bun270
    turned = np.eye(4)
    turned[:3, :3] = Rotation.from_rotvec([0.0, 0.0, np.pi / 2]).as_matrix()
    calls = count_feature_searches(monkeypatch)
    refused = register_edge(job(truth @ turned))  # a wrong edge's prediction, 90 degrees off
    assert calls == [False, True], refused.skipped  # refused there, then the pair's own full search
    assert refused.edge is None and "lands there too" not in refused.skipped, refused.skipped
    assert "(and from the predicted pose:" in refused.skipped, refused.skipped
