"""normal_offset (core/registration/verification_signals.py): the overlap's median offset along the target's normals
over the inlier distance.

Two samplings of one surface at the right pose are apart along it by the sampling (the nearest-point residual,
``residual_sharpness``, sees that) and across it by the noise only; a curved patch laid on another where the two only
touch stands off it across the surface, up to the inlier distance. The real cases are the low-overlap crops of
tests/test_overlap_crops.py (docs/verification.md, "Normal offset")."""

import json

import numpy as np

from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.core.registration.nearest import NearestTree
from pointalign.core.registration.verification_signals import normal_offset, residual_sharpness
from pointalign.pipeline.verify.verification import MAX_NORMAL_OFFSET, verify

SPACING = 0.01


def _grid(shift: float, half: float = 0.5) -> np.ndarray:
    """A square grid of the plane z = 0, SPACING apart, shifted by ``shift`` spacings in x and y."""
    ticks = np.arange(-half, half, SPACING) + shift * SPACING
    x, y = np.meshgrid(ticks, ticks)
    return np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])


def _offset_and_sharpness(source: np.ndarray, target: np.ndarray, distance: float) -> tuple[float, float]:
    found, index = NearestTree(target).nearest(source, distance)
    pair = np.isfinite(found)
    normals = np.tile([0.0, 0.0, 1.0], (int(pair.sum()), 1))  # the plane's own normal
    offset = normal_offset(source[pair], target[index[pair]], normals, distance)
    return offset, residual_sharpness(found, distance)


def test_one_surface_sampled_twice_lies_on_itself_across_it():
    rng = np.random.default_rng(7)
    target = _grid(0.0)
    source = _grid(0.5)  # the other scanner's samples fall between the target's: the sampling law's worst grid
    source[:, 2] += rng.normal(0.0, 0.05 * SPACING, source.shape[0])  # a twentieth of a spacing of noise
    offset, sharpness = _offset_and_sharpness(source, target, 3.0 * SPACING)
    assert sharpness > 0.2  # the samples are a fraction of a spacing apart along the surface ...
    assert offset < 0.03  # ... and on it across
    assert offset < MAX_NORMAL_OFFSET / 4


def test_a_curved_patch_that_only_touches_stands_off_the_surface():
    """A paraboloid (radius of curvature 10 spacings at its tip) touching the plane: the pairs within the inlier
    distance spread across the slab, as two curved scans laid on each other off their true place do."""
    target = _grid(0.0)
    source = _grid(0.5, half=0.2)
    source[:, 2] = (source[:, 0] ** 2 + source[:, 1] ** 2) / (2.0 * 10.0 * SPACING)
    offset, _ = _offset_and_sharpness(source, target, 3.0 * SPACING)
    assert offset > 2 * MAX_NORMAL_OFFSET


def test_the_verification_reports_it_and_refuses_a_touching_pose():
    target = _grid(0.0)
    right = _grid(0.5)
    touching = _grid(0.5, half=0.2)
    touching[:, 2] = (touching[:, 0] ** 2 + touching[:, 1] ** 2) / (2.0 * 10.0 * SPACING)
    tree = NearestTree(target)
    passed = verify(right, target, Transform.identity(3), tree, 3.0 * SPACING, 6.0 * SPACING)
    signal = passed.signals["normal_offset"]
    assert signal.threshold == MAX_NORMAL_OFFSET and signal.passed and signal.value < 0.03
    failed = verify(touching, target, Transform.identity(3), tree, 3.0 * SPACING, 6.0 * SPACING)
    assert failed.signals["normal_offset"].passed is False
    assert failed.verdict == "unsupported"
    assert any(reason.startswith("normal offset:") for reason in failed.reasons)


def test_no_pairs_is_not_measured():
    empty = np.zeros((0, 3))
    assert normal_offset(empty, empty, empty, 1.0) is None


def test_a_given_pose_is_measured_not_judged():
    """``check``'s pose is not an optimum of the fit (a published pose 0.5 degrees from it stands off the surface by
    its own error): the value is reported, never a failure."""
    target = _grid(0.0)
    touching = _grid(0.5, half=0.2)
    touching[:, 2] = (touching[:, 0] ** 2 + touching[:, 1] ** 2) / (2.0 * 10.0 * SPACING)
    given = verify(touching, target, Transform.identity(3), NearestTree(target), 3.0 * SPACING, 6.0 * SPACING,
                   at_optimum=False)
    signal = given.signals["normal_offset"]
    assert signal.value is not None and signal.value > MAX_NORMAL_OFFSET and signal.passed is None


def test_two_noisy_samplings_pass_by_the_scans_own_roughness():
    """A noisy scanner (1.5 spacings of noise across the surface, in both scans) at the right pose stands off by
    its noise, past the fixed 0.125; the target's own roughness (its points' neighbours' offsets along the normal)
    is as large, and the bound follows it. A touching patch on the same noisy target is still refused."""
    rng = np.random.default_rng(11)
    target, right = _grid(0.0), _grid(0.5)
    target[:, 2] += rng.normal(0.0, 1.5 * SPACING, target.shape[0])
    right[:, 2] += rng.normal(0.0, 1.5 * SPACING, right.shape[0])
    tree = NearestTree(target)
    checked = verify(right, target, Transform.identity(3), tree, 3.0 * SPACING, 6.0 * SPACING)
    signal = checked.signals["normal_offset"]
    assert signal.value > MAX_NORMAL_OFFSET  # the fixed bound alone would refuse the right pose
    assert signal.threshold > signal.value and signal.passed
    touching = _grid(0.5, half=0.2)
    touching[:, 2] = (touching[:, 0] ** 2 + touching[:, 1] ** 2) / (2.0 * 10.0 * SPACING)
    failed = verify(touching, target, Transform.identity(3), tree, 3.0 * SPACING, 6.0 * SPACING)
    assert failed.signals["normal_offset"].passed is False


def test_the_bundled_scans_with_a_noisy_scanners_noise_are_still_solved(cli, tmp_path):
    """sample_data's two scans with 0.75 of their spacing of noise added to each (a noisier scanner): right and
    confident, the offset past 0.125 and within the bound the target's roughness sets. Refused as unsupported
    (normal offset 0.142) before the bound followed the roughness."""
    from pointalign.io.clouds.formats import read_cloud
    from tests.conftest import SAMPLE_DATA

    rng = np.random.default_rng(3)
    paths = []
    for name in ("scan_a", "scan_b"):
        points = read_cloud(str(SAMPLE_DATA / f"{name}.ply")).points
        path = tmp_path / f"{name}.xyz"
        np.savetxt(path, points + rng.normal(0.0, 0.75 * 0.00106, points.shape))  # the scans' spacing: 1.06 mm
        paths.append(path)
    run = cli("align", *paths, "--json", "-q")
    assert run.code == 0, run.err
    document = json.loads(run.out)
    signal = document["verification"]["signals"]["normal_offset"]
    assert document["verification"]["verdict"] == "confident"
    assert signal["value"] > MAX_NORMAL_OFFSET and signal["passed"] is True
    truth = np.loadtxt(SAMPLE_DATA / "scan_b_from_a_truth.txt")
    found = np.array(document["transform"]["matrix"])
    assert rotation_difference_deg(Transform.from_matrix(found), Transform.from_matrix(truth)) < 1.0
