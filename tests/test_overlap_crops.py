"""benchmarks/overlap_crops.py: its crops are half-space cuts of real pairs at the overlap asked for, the same on
every run; and the crops the search solves today stay solved, confident and within the benchmark's tolerance."""

from __future__ import annotations

import importlib
import json
import sys

import numpy as np
import pytest

from pointalign.core.geometry.sampling import bounding_diagonal
from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from tests.conftest import REPO, needs_realdata

pytestmark = [needs_realdata(), pytest.mark.realdata]


@pytest.fixture
def bench(monkeypatch):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    sys.modules.pop("overlap_crops", None)
    return importlib.import_module("overlap_crops")


def _pair(bench, name):
    return next(p for p in bench.pairs() if p.name == name)


def _is_half_space(kept: np.ndarray, whole: np.ndarray, axis: np.ndarray) -> bool:
    """Whether ``kept`` is every point of ``whole`` on one side of a plane across ``axis``."""
    rows = [("", whole.dtype)] * 3
    inside = np.isin(np.ascontiguousarray(whole).view(rows).ravel(), np.ascontiguousarray(kept).view(rows).ravel())
    along = whole @ axis
    return bool(
        inside.all() or along[~inside].max() <= along[inside].min() or along[~inside].min() >= along[inside].max()
    )


def test_crops_are_half_spaces_at_the_overlap_asked_for(bench):
    from tests import negative_controls as nc

    pair = _pair(bench, "dragon_96to72")
    made = bench.crops(pair, (0.15, 0.25), 3)
    assert [c.name for c in made][:2] == ["dragon_96to72_axis0_overlap15", "dragon_96to72_axis0_overlap25"]
    assert len(made) == 6 and all(abs(c.overlap - w) < 0.01 for c, w in zip(made, (0.15, 0.25) * 3, strict=True))
    source, target = nc._points(str(pair.source)), nc._points(str(pair.target))
    axes, _, _ = bench.overlap_axes(source, target, pair.truth)
    for control, axis in zip(made, (axes[0], axes[0], -axes[0], -axes[0], axes[1], axes[1]), strict=True):
        assert len(control.source) < len(source) and len(control.target) < len(target)
        in_source_frame = pair.truth[:3, :3].T @ axis  # the cut's normal, seen from the source
        assert _is_half_space(control.target, target, axis) and _is_half_space(control.source, source, in_source_frame)
    again = bench.crops(pair, (0.15,), 1)[0]
    assert np.array_equal(again.source, made[0].source) and np.array_equal(again.target, made[0].target)


@pytest.mark.parametrize(
    ("pair", "wanted"), [("bun090_bun000", 0.15), ("bun090_bun000", 0.20), ("bun090_bun045", 0.20)]
)
def test_low_overlap_crops_of_bunny_pairs_are_solved(cli, tmp_path, bench, pair, wanted):
    """Cut across the overlap's longest axis: confident, within 2 degrees and 5 % of the cropped target's
    diagonal. The bun090 -> bun045 crop's best-fitting pose is 140 degrees off and passes every signal
    (residual sharpness 0.35); the right one, RANSAC's second, is sharper (0.21): pipeline/clouds/low_overlap.py
    verifies it too and keeps it (about 7, 7 and 25 s)."""
    control = bench.crops(_pair(bench, pair), (wanted,), 1)[0]
    source, target = control.write(tmp_path)
    run = cli("align", source, target, "--json", "-q")
    assert run.code == 0, run.err
    document = json.loads(run.out)
    assert document["verification"]["verdict"] == "confident"
    outcome, rotation, shift = bench.judge(run.code, document, control)
    assert outcome == "solved", (rotation, shift)
    found, truth = Transform.from_matrix(document["transform"]["matrix"]), Transform.from_matrix(control.truth)
    assert rotation_difference_deg(found, truth) <= 2.0
    shift = np.linalg.norm(found.apply(control.source) - truth.apply(control.source), axis=1)
    assert np.sqrt((shift**2).mean()) <= 0.05 * bounding_diagonal(control.target)


@pytest.mark.long
@pytest.mark.parametrize(
    ("pair", "wanted"), [("dragon_96to72", 0.15), ("dragon_72to0", 0.15), ("lpm_apartment_1to0", 0.25)]
)
def test_former_confident_wrong_crops_are_refused_or_right(cli, tmp_path, bench, pair, wanted):
    """Answered confident and wrong before core_stability (docs/verification.md): dragon 96 -> 72 at 15 % 137 degrees
    off and dragon 72 -> 0 at 15 % 47 degrees off, where the surfaces cross (core stability 0.61 and 0.07), the
    apartment at 25 % slid along its corridor by 10 % of the diagonal (0.56). A refusal or a right answer, never a
    confident wrong one."""
    control = bench.crops(_pair(bench, pair), (wanted,), 1)[0]
    _assert_refused_or_right(cli, tmp_path, bench, control)


@pytest.mark.long
@pytest.mark.parametrize(
    ("pair", "wanted"), [("bun090_bun000", 0.10), ("bun315_bun270", 0.10), ("dragon_72to0", 0.20)]
)
def test_crops_across_the_second_axis_that_only_touch_are_refused_or_right(cli, tmp_path, bench, pair, wanted):
    """Cut across the overlap's second axis, these were answered confident and wrong on every signal before
    normal_offset (docs/verification.md, "Normal offset"): 147, 105 and 160 degrees off, two curved patches laid
    on each other where they only touch (a median offset along the normal of 0.192, 0.147 and 0.200 of the inlier
    distance; the truth refined by ICP 0.059, 0.073 and 0.059), with a half-turned rival neither close nor
    within the sharpness bounds. A refusal or a right answer, never a confident wrong one (about 20 s each)."""
    control = bench.crops(_pair(bench, pair), (wanted,), 3)[2]
    assert control.name == f"{pair}_axis1_overlap{round(100 * wanted)}"
    _assert_refused_or_right(cli, tmp_path, bench, control)


def _assert_refused_or_right(cli, tmp_path, bench, control) -> None:
    """The control's pair through ``align``: solved within tolerance, or refused as unverified; never confident
    and wrong."""
    source, target = control.write(tmp_path)
    run = cli("align", source, target, "--json", "-q")
    document = json.loads(run.out) if run.code == 0 else None
    outcome, rotation, shift = bench.judge(run.code, document, control)
    assert outcome in ("solved", "refused"), (outcome, rotation, shift, run.err)
    if outcome == "refused":
        assert "unverified registration" in run.err
