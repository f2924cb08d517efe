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


def test_the_screen_margin_is_the_right_poses_shortfall_with_room() -> None:
    """The margin measured on the right poses (docs/performance.md, "The fallback screen's margin, on the right
    poses"): the halves' wrong fallbacks screened 0.10 and 0.18 short and were refuted in full, so the screen refutes
    them; a right pose screens at most 0.01 short of its full margin (bun045 -> bun000 at 10 %: its graph pose 0.004
    short on the sample, confident in full), so a pose that short still gets the full fine ICP."""
    from math import exp

    from pointalign.pipeline.clouds.early_refusal import screen_refutes

    assert screen_refutes(_verification(residual_sharpness=(0.41 * exp(0.097), 0.41)))  # "at most": above it
    assert screen_refutes(_verification(overlap_source=(0.1 / exp(0.178), 0.1)))
    assert not screen_refutes(_verification(residual_sharpness=(0.41 * exp(0.01), 0.41)))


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


def test_the_best_pose_is_screened_only_in_the_low_overlap_regime() -> None:
    """The search's best pose gets the fallbacks' screen when its coarse ICP explains less than half of the source
    grid, and not when the pose is wanted whatever its verdict, a non-converged ICP must raise, or the source is too
    small for the screen to pay."""
    from pointalign.pipeline.clouds.early_refusal import screens_best
    from pointalign.pipeline.options import AlignOptions

    plain = AlignOptions()
    assert screens_best(0.2, plain, True)
    assert not screens_best(0.5, plain, True)  # half explained: the full pairs cost what they cost
    assert not screens_best(0.2, plain, False)
    assert not screens_best(0.2, AlignOptions(accept_unverified=True), True)
    assert not screens_best(0.2, AlignOptions(require_converged=True), True)


def test_the_challenger_needs_a_consensus_to_search_beside() -> None:
    """Sequential RANSAC removes the chosen pose's consensus first: a coarse pose that explains fewer of its set's
    matches than RANSAC's a-contrario test needs removed nothing (the disjoint halves: 1 of 2840), and the second
    search would repeat the seeds' own; one that explains a consensus (a right pose: 523 of 765) is searched
    beside."""
    import numpy as np

    from pointalign.core.robust.ransac import RansacResult
    from pointalign.pipeline.clouds.challenger import holds_a_consensus

    rng = np.random.default_rng(0)
    targets = rng.uniform(0.0, 50.0, size=(2840, 3))  # the box's chance of a 1.5-unit ball: 1.1e-4
    inliers = np.zeros(2840, dtype=bool)
    inliers[:40] = True
    first = RansacResult(None, inliers, 1_000_000, 8700, 1.5, 0.999, 0, "max_iterations", None)  # type: ignore[arg-type]
    assert not holds_a_consensus(first, 2839, 3, targets, 1.5)
    assert not holds_a_consensus(first, 2840 - 4, 3, targets, 1.5)  # 4 is within chance at 8700 hypotheses
    assert holds_a_consensus(first, 2840 - 40, 3, targets, 1.5)


@pytest.fixture
def stages(monkeypatch):  # type: ignore[no-untyped-def]
    """The run's fine ICPs (the source points each ran on) and the challenger's RANSAC searches."""
    from pointalign.pipeline.clouds import challenger, registration
    from pointalign.pipeline.clouds.refine import FINE_POINTS

    seen: dict[str, list[int]] = {"fine": [], "challenger": []}
    fine, search = registration.fine_icp, challenger.ransac_on_matches

    def counted_fine(*args, **kwargs):  # type: ignore[no-untyped-def]
        seen["fine"].append(kwargs.get("points", FINE_POINTS))
        return fine(*args, **kwargs)

    def counted_search(*args, **kwargs):  # type: ignore[no-untyped-def]
        seen["challenger"].append(1)
        return search(*args, **kwargs)

    monkeypatch.setattr(registration, "fine_icp", counted_fine)
    monkeypatch.setattr(challenger, "ransac_on_matches", counted_search)
    return seen


@needs_realdata()
@pytest.mark.realdata
@pytest.mark.long
def test_a_negative_is_refused_at_its_screened_best_pose(cli, tmp_path, stages) -> None:  # type: ignore[no-untyped-def]
    """Bunny against dragon (no common scene): the best pose's coarse ICP explains 22 % of the source grid, so it is
    screened, refuted on the sample, and gets no full fine ICP (it took 370 iterations, 1.4 s of CPU); its coarse pose
    keeps 9 of the 2380 nearest matches, so the challenger does not search again (0.4 s). Every fine ICP of the run
    is a screen's: still exit 1."""
    from pointalign.pipeline.clouds.early_refusal import SCREEN_POINTS

    source, target = next(c for c in nc.different_scenes() if c.name == "scenes_bunny_vs_dragon").write(tmp_path)
    run = cli("align", source, target)
    assert run.code == 1, run.err
    assert "unverified registration" in run.err
    assert stages["challenger"] == []
    assert stages["fine"] and set(stages["fine"]) == {SCREEN_POINTS}, stages


@needs_realdata()
@pytest.mark.realdata
@pytest.mark.long
def test_the_halves_fallbacks_are_refuted_on_their_screens(cli, tmp_path, stages) -> None:  # type: ignore[no-untyped-def]
    """The disjoint bun000 halves: the best pose and the two fallback poses that the former margin (0.2) let through
    to the full fine ICP (screened 0.10 and 0.18 short, refuted in full) are refuted on the 2000-point sample; every
    fine ICP of the run is a screen's, still exit 1."""
    from pointalign.pipeline.clouds.early_refusal import SCREEN_POINTS

    source, target = nc.disjoint_halves().write(tmp_path)
    run = cli("align", source, target)
    assert run.code == 1, run.err
    assert "unverified registration" in run.err
    assert stages["fine"] and set(stages["fine"]) == {SCREEN_POINTS}, stages


@needs_realdata()
@pytest.mark.realdata
@pytest.mark.long
def test_a_right_low_overlap_pose_passes_its_screen_unchanged(cli, tmp_path, stages, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """bun180 -> bun090: the right pose's coarse ICP explains 44 % of the source grid, so it is screened first; the
    screen does not refute it, it gets its full fine ICP, and the document is the one without the screen."""
    import json

    from pointalign.pipeline.clouds import registration
    from pointalign.pipeline.clouds.early_refusal import SCREEN_POINTS
    from pointalign.pipeline.clouds.refine import FINE_POINTS
    from tests.negative_controls import REALDATA

    scans = REALDATA / "stanford_bunny_scans"
    run = cli("align", scans / "bun180.ply", scans / "bun090.ply", "--json")
    assert run.code == 0, run.err
    assert stages["fine"][:2] == [SCREEN_POINTS, FINE_POINTS], stages
    monkeypatch.setattr(registration, "screens_best", lambda *args: False)
    unscreened = cli("align", scans / "bun180.ply", scans / "bun090.ply", "--json")
    first, second = json.loads(run.out), json.loads(unscreened.out)
    for document in (first, second):
        document.pop("timing_s")
    assert first["verification"]["verdict"] == "confident"
    assert first == second
