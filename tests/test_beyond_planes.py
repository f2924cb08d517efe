"""beyond_planes (core/registration/verification_signals.py): the share of the coinciding pairs off the overlap's
three dominant planes, over each cloud's share off them.

Three planes that are not parallel fix a pose, and any two rooms share a floor and two walls: when those explain the
whole coincidence while each scene has more (furniture, its other walls), the data do not say the two are one scene
(issue #22's two rooms sharing a corner). At a right pose the overlap holds the scene's share of the rest, planes
or not. Synthetic: needs no ../shared/realdata (the real pairs and crops: docs/verification.md)."""

import json

import numpy as np
import pytest

from pointalign.core.geometry.spacing import median_spacing
from pointalign.core.geometry.transform import Transform
from pointalign.core.registration.nearest import NearestTree
from pointalign.core.registration.verification_signals import beyond_planes, dominant_planes
from pointalign.pipeline.verify.verification import MIN_BEYOND_PLANES, verify

from .conftest import REALDATA, needs_realdata
from .negative_controls import _room_with_furniture

FIRST = ((6.0, 4.0, 3.0), [((3.5, 1.0, 0.0), (4.7, 1.8, 0.75)), ((0.0, 3.4, 0.0), (1.2, 4.0, 2.0))])
SECOND = ((3.5, 7.0, 2.5), [((1.5, 4.5, 0.0), (3.5, 6.2, 0.5)), ((2.7, 0.0, 0.0), (3.5, 1.4, 0.8))])


def _verify(source: np.ndarray, target: np.ndarray):  # type: ignore[no-untyped-def]
    spacing = median_spacing(target)
    return verify(source, target, Transform.identity(3), NearestTree(target), 3.0 * spacing, 6.0 * spacing)


def test_two_rooms_that_share_a_corner_are_unsupported_at_the_corner_pose():
    # floor and the walls x = 0, y = 0 coincide; every other signal passes (the control of issue #22)
    rng = np.random.default_rng(29)
    first, second = _room_with_furniture(*FIRST, 8000, rng), _room_with_furniture(*SECOND, 8000, rng)
    checked = _verify(first, second)
    signal = checked.signals["beyond_planes"]
    assert checked.verdict == "unsupported"
    assert [name for name, s in checked.signals.items() if s.passed is False] == ["beyond_planes"]
    assert signal.threshold == MIN_BEYOND_PLANES and signal.value < 0.15
    assert "three planes" in checked.summary()


def test_the_same_room_scanned_twice_passes():
    rng = np.random.default_rng(30)
    first, again = _room_with_furniture(*FIRST, 8000, rng), _room_with_furniture(*FIRST, 8000, rng)
    checked = _verify(first, again)
    assert checked.verdict == "confident", checked.reasons
    assert checked.signals["beyond_planes"].value > 0.9


def test_a_narrow_band_of_a_curved_surface_lies_on_no_plane():
    """A right pose of a low-overlap crop of a curved scan: the band coincides, and no three planes hold it
    within a quarter of the inlier distance (the bunny crops of benchmarks/overlap_crops.py: 0.53 and up)."""
    rng = np.random.default_rng(31)

    def band(count: int) -> np.ndarray:  # a 40-degree band of a unit sphere
        a, z = rng.uniform(0.0, np.radians(40.0), count), rng.uniform(-0.4, 0.4, count)
        r = np.sqrt(1.0 - z**2)
        return np.column_stack([r * np.cos(a), r * np.sin(a), z]) + rng.normal(0.0, 1e-3, (count, 3))

    source, target = band(6000), band(6000)
    spacing = median_spacing(target)
    normals = target / np.linalg.norm(target, axis=1, keepdims=True)
    value = beyond_planes(target, normals, (source, target), 3.0 * spacing)
    assert value is not None and value > 0.8


def test_a_scene_that_is_its_planes_is_not_measured():
    """Two samplings of a corridor (floor and two walls): nothing lies off the planes, so nothing says whether the
    rest coincides; the flat basin and the symmetric rivals judge such a scene."""
    rng = np.random.default_rng(32)
    count = 4000
    face = rng.integers(0, 3, count)
    u, v = rng.uniform(0, 1, count), rng.uniform(0, 1, count)
    points = np.column_stack(
        [16 * u, np.where(face == 0, 2 * v, np.where(face == 1, 0.0, 2.0)), np.where(face == 0, 0.0, 2.5 * v)]
    )
    normals = np.eye(3)[np.where(face == 0, 2, 1)]
    assert len(dominant_planes(points, normals, 0.01)) == 3
    assert beyond_planes(points, normals, (points, points), 0.1) is None
    assert beyond_planes(points[:5], normals[:5], (points, points), 0.1) is None  # too few pairs


def test_the_planes_found_are_the_largest_and_deterministic():
    rng = np.random.default_rng(33)
    # a floor, two walls and a shelf parallel to the floor: (points, the axis of the normal, the offset)
    faces = [(3000, 2, 0.0), (2000, 0, 0.0), (1000, 1, 0.0), (700, 2, 0.8)]
    points = np.vstack([rng.uniform(0, 4, (count, 3)) for count, _, _ in faces])
    axes = np.repeat([axis for _, axis, _ in faces], [count for count, _, _ in faces])
    points[np.arange(points.shape[0]), axes] = np.repeat([o for _, _, o in faces], [c for c, _, _ in faces])
    normals = np.eye(3)[axes]
    planes = dominant_planes(points, normals, 0.01)
    assert [int(np.argmax(np.abs(n))) for n, _ in planes] == [2, 0, 1]  # the floor, then the walls by size
    assert [abs(o) for _, o in planes] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)
    again = dominant_planes(points.copy(), normals.copy(), 0.01)
    assert all(np.array_equal(a, b) and p == q for (a, p), (b, q) in zip(planes, again, strict=True))
    # the shelf is off the three planes: a tenth of the points lie beyond them in the cloud, none in these pairs
    floor_and_walls = axes != 2
    floor_and_walls[:3000] = True
    value = beyond_planes(points[floor_and_walls], normals[floor_and_walls], (points,), 0.04)
    assert value == 0.0


@needs_realdata()
@pytest.mark.realdata
def test_the_real_pair_most_made_of_planes_passes_at_its_true_pose(cli, tmp_path):
    """libpointmatcher's apartment (floors and walls: the real pair closest to the threshold, 0.69 at its answer)
    checked at its published pose: confident, beyond_planes far above 0.125."""
    case = next(
        c for c in json.loads((REALDATA / "cases.json").read_text())["cases"] if c["name"] == "lpm_apartment_1to0"
    )
    truth = tmp_path / "T.txt"
    np.savetxt(truth, np.array(case["T_target_source"]))
    run = cli("check", REALDATA / case["source"], REALDATA / case["target"], "--transform", truth, "--json", "-q")
    assert run.code == 0, run.err
    verification = json.loads(run.out)["verification"]
    assert verification["verdict"] == "confident"
    assert verification["signals"]["beyond_planes"]["passed"] is True
    assert verification["signals"]["beyond_planes"]["value"] > 0.5
