"""The calibration hook (pipeline/verify/recording.py): every pose a registration visits, verified, handed to a
callback; nothing recorded and nothing changed without one."""

import json

import numpy as np

import pointalign
from pointalign.core.geometry.transform import rotation_difference_deg
from pointalign.pipeline.verify.recording import active, recording
from tests.conftest import SAMPLE_DATA

A, B = SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply"


def _document(result) -> dict:
    document = result.to_dict()
    document.pop("timing_s")
    return document


def test_recording_hands_over_the_final_pose_and_the_poses_visited_and_changes_nothing():
    plain = pointalign.align(str(A), str(B))
    visits = []
    assert not active()
    with recording(visits.append):
        assert active()
        recorded = pointalign.align(str(A), str(B))
    assert not active()
    assert json.dumps(_document(recorded), sort_keys=True) == json.dumps(_document(plain), sort_keys=True)
    final = [v for v in visits if v.stage == "final"]
    assert len(final) == 1
    found = pointalign.Transform.from_matrix(np.array(plain.to_dict()["transform"]["matrix"]))
    assert rotation_difference_deg(final[0].transform, found) < 1e-9
    assert final[0].verification.verdict == "confident"
    assert {v.stage for v in visits} <= {"final", "search", "graph", "half_turn"}
    others = [v for v in visits if v.stage != "final"]
    assert others, "the half-turned rivals at least are verified while recording"
    for visit in others:  # a visited pose other than the answer: refined, verified, and not the answer
        assert rotation_difference_deg(visit.transform, found) > 5.0 or visit.stage != "half_turn"
        assert visit.verification.verdict != "confident"
        assert "residuals" in visit.verification.detail["raw"]
    assert (
        "pair_residuals" not in json.dumps(_document(recorded)) and "detail" not in recorded.to_dict()["verification"]
    )
