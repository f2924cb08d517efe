"""Refusals decided early (issue #22 item 6): a pose whose ICP-independent signals already fail (a rival as good,
a consensus chance explains) gets no fine ICP; the verdict is the one the full work gave."""

from __future__ import annotations

import pytest

from pointalign.pipeline.clouds.early_refusal import fixed_failure
from pointalign.pipeline.verify.verification import MAX_RIVAL
from tests import negative_controls as nc


def test_fixed_failure_follows_the_verification_thresholds() -> None:
    assert fixed_failure(MAX_RIVAL + 0.01, None) == "unique_optimum"
    assert fixed_failure(MAX_RIVAL, None) is None  # at the bound the signal passes
    assert fixed_failure(None, None) is None
    # 12 of 400 matches agree, 3-point samples, 1000 hypotheses, each match right by chance 1 in 10: chance explains it
    assert fixed_failure(0.5, (12, 400, 3, 1000, 0.1)) == "significance"
    assert fixed_failure(0.5, (300, 400, 3, 1000, 0.01)) is None


@pytest.fixture
def fine_icp_calls(monkeypatch):  # type: ignore[no-untyped-def]
    from pointalign.pipeline.clouds import registration

    calls: list[int] = []
    original = registration.fine_icp

    def counted(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(registration, "fine_icp", counted)
    return calls


def test_a_tied_plane_is_refused_without_fine_icp(cli, tmp_path, fine_icp_calls) -> None:  # type: ignore[no-untyped-def]
    """Two samplings of a plane: the search's best rival fits as well (unique_optimum fails before any fine ICP),
    so the refusal (exit 1) comes without the fine ICP that main ran four times (9.4 s of CPU there, 4.0 here)."""
    source, target = nc.symmetric_scene("plane", 1.0, 8000).write(tmp_path)
    run = cli("align", source, target)
    assert run.code == 1, run.err
    assert "unverified registration" in run.err
    assert fine_icp_calls == []


def test_the_pose_asked_for_is_still_refined(cli, tmp_path, fine_icp_calls) -> None:  # type: ignore[no-untyped-def]
    """--accept-unverified asks for the pose: it gets its fine ICP, and the same verdict."""
    import json

    source, target = nc.symmetric_scene("plane", 1.0, 8000).write(tmp_path)
    run = cli("align", source, target, "--accept-unverified", "--json")
    assert run.code == 0, run.err
    document = json.loads(run.out)
    assert document["status"] == "unverified"
    assert document["verification"]["verdict"] != "confident"
    assert document["icp"] is not None and fine_icp_calls
