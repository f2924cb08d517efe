"""Refusals decided early (issue #22 item 6): a pose whose ICP-independent signals already fail (a rival as good,
a consensus chance explains) gets no fine ICP; the verdict is the one the full work gave."""

from __future__ import annotations

import pytest

from pointalign.pipeline.clouds.early_refusal import fixed_failure
from pointalign.pipeline.verify.verification import MAX_RIVAL
from tests import negative_controls as nc
from tests.conftest import needs_realdata


def test_fixed_failure_follows_the_verification_thresholds() -> None:
    assert fixed_failure(MAX_RIVAL + 0.01, None) == "unique_optimum"
    assert fixed_failure(MAX_RIVAL, None) is None  # at the bound the signal passes
    assert fixed_failure(None, None) is None
    # 12 of 400 matches agree, 3-point samples, 1000 hypotheses, each match right by chance 1 in 10: chance explains it
    assert fixed_failure(0.5, (12, 400, 3, 1000, 0.1)) == "significance"
    assert fixed_failure(0.5, (300, 400, 3, 1000, 0.01)) is None


def _verification(**failing: tuple[float, float]):  # type: ignore[no-untyped-def]
    from pointalign.pipeline.verify.verification import Signal, Verification

    signals = {name: Signal(value, threshold, False) for name, (value, threshold) in failing.items()}
    signals.setdefault("overlap_source", Signal(0.4, 0.1, True))
    return Verification("unsupported" if failing else "confident", signals, ())


def test_the_screen_refutes_only_beyond_its_margin() -> None:
    """A screened pose is refuted when a signal the sample reproduces fails by more than SCREEN_MARGIN (natural log
    of value over threshold); a narrow failure, a relational signal, the basin's curvature (a plane's pose confident
    in full measured 0.0016 on the sample) or a pass leaves it to the full fine ICP."""
    from math import exp

    from pointalign.pipeline.clouds.early_refusal import SCREEN_MARGIN, screen_refutes

    beyond, within = exp(SCREEN_MARGIN + 0.01), exp(SCREEN_MARGIN - 0.01)
    assert screen_refutes(_verification(residual_spread=(0.52 * beyond, 0.52)))
    assert screen_refutes(_verification(overlap_source=(0.1 / beyond, 0.1)))  # "at least": below it
    assert not screen_refutes(_verification(residual_spread=(0.52 * within, 0.52)))
    assert not screen_refutes(_verification(unique_optimum=(0.99, 0.95)))  # compares with another pose
    assert not screen_refutes(_verification(basin_curvature=(0.0016, 0.002)))  # the sample's precision moves it
    assert not screen_refutes(_verification())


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


@pytest.fixture
def searches(monkeypatch):  # type: ignore[no-untyped-def]
    """Every RANSAC search of the run: (how it stopped, samples drawn, its budget)."""
    from pointalign.core.robust import ransac

    seen: list[tuple[str, int, int]] = []
    original = ransac._Search.search

    def search(self):  # type: ignore[no-untyped-def]
        stopped = original(self)
        seen.append((stopped, self.drawn, self.max_iterations))
        return stopped

    monkeypatch.setattr(ransac._Search, "search", search)
    return seen


@pytest.fixture
def screens(monkeypatch):  # type: ignore[no-untyped-def]
    """The fallback screen's decisions (True: the pose refuted on the sample, without its full fine ICP)."""
    from pointalign.pipeline.clouds import registration

    decided: list[bool] = []
    original = registration.screen_refutes

    def screen(verification):  # type: ignore[no-untyped-def]
        decided.append(original(verification))
        return decided[-1]

    monkeypatch.setattr(registration, "screen_refutes", screen)
    return decided


@needs_realdata()
@pytest.mark.realdata
@pytest.mark.long
def test_a_negative_is_refused_with_the_search_stopped_early(cli, tmp_path, searches, screens) -> None:  # type: ignore[no-untyped-def]
    """A Velodyne scan against PCL's office keypoints (no common scene): the mutual matches (88) cannot hold a
    consensus chance does not explain, so both of their searches stop after some 8000 of their 10M and 1M samples
    (core/robust/ransac.py, ``hopeless``), and the fallback pose the screen refutes gets no full fine ICP.
    Still exit 1."""
    source, target = next(c for c in nc.different_scenes() if c.name == "scenes_lidar_vs_office").write(tmp_path)
    run = cli("align", source, target)
    assert run.code == 1, run.err
    assert "unverified registration" in run.err
    early = [(drawn, budget) for stopped, drawn, budget in searches if stopped == "hopeless"]
    assert len(early) >= 2 and all(drawn * 100 < budget for drawn, budget in early), searches
    assert any(screens), screens
