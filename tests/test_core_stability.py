"""core_stability (core/registration/verification_signals.py): of the pairs that lie on each other, the basin
curvature of those
whose normals agree over that of all of them.

At a right pose the close pairs are one surface seen twice, their normals agree everywhere and the ratio is near 1;
where surfaces cross (a wrong pose of a low-overlap crop: docs/verification.md), the close pairs whose normals
disagree hold what fixes the pose and the agreeing rest, a strip, slides within itself: the ratio falls far below
the 0.72 threshold."""

import numpy as np

from pointalign.core.geometry.spacing import median_spacing
from pointalign.core.geometry.transform import Transform
from pointalign.core.registration.nearest import NearestTree
from pointalign.core.registration.verification_signals import basin_curvature, core_stability
from pointalign.pipeline.verify.verification import MIN_CORE_STABILITY, verify


def _corner(rng: np.random.Generator, count: int = 3000) -> tuple[np.ndarray, np.ndarray]:
    """Three faces of a unit box (their basin curvature is 0.25, every motion fixed), with their normals."""
    face = rng.integers(0, 3, count)
    points = rng.uniform(0.0, 1.0, (count, 3))
    points[np.arange(count), face] = 0.0
    normals = np.eye(3)[face]
    return points, normals


def _ratio(points, normals, residuals, cosines):  # type: ignore[no-untyped-def]
    return core_stability(points, normals, residuals, cosines)


def test_a_right_pose_coincides_across_the_overlap():
    rng = np.random.default_rng(3)
    points, normals = _corner(rng)
    # residuals of a right pose: the sampling law, a third of them beyond half the inlier distance (a narrow
    # overlap's edge: out of both sides of the ratio)
    residuals = rng.rayleigh(0.35, points.shape[0])
    cosines = np.where(rng.uniform(size=points.shape[0]) < 0.9, 1.0, 0.5)  # a tenth of the normals noisy
    assert _ratio(points, normals, residuals, cosines) > 0.9
    edge = points[:, 0] > 0.7  # the overlap's far edge drifting off: residuals beyond half the inlier distance
    residuals[edge] = 0.8
    assert _ratio(points, normals, residuals, cosines) > 0.9


def test_surfaces_that_cross_fail():
    """Every pair lies close; the normals agree only on a strip of one face (the other faces cross there)."""
    rng = np.random.default_rng(4)
    points, normals = _corner(rng)
    strip = (normals[:, 2] == 1.0) & (np.abs(points[:, 0] - 0.5) < 0.05)
    cosines = np.where(strip, 1.0, 0.2)
    assert basin_curvature(points, normals)[0] > 0.2  # the close pairs fix every motion
    assert _ratio(points, normals, np.zeros(points.shape[0]), cosines) < 0.05


def test_nothing_to_compare_is_not_measured():
    rng = np.random.default_rng(5)
    points, normals = _corner(rng, 100)
    far = np.ones(points.shape[0])
    assert _ratio(points, normals, far, np.ones(points.shape[0])) is None  # no pair lies close
    assert _ratio(points, normals, far * 0.0, np.zeros(points.shape[0])) is None  # no normals agree


def test_the_verification_reports_it_and_a_right_pose_passes():
    """Two samplings of a box corner at the right pose: confident, core stability near 1 (the wrong poses it
    refuses are the real crops of tests/test_overlap_crops.py)."""
    rng = np.random.default_rng(6)
    source, target = _corner(rng, 20_000)[0], _corner(rng, 20_000)[0]
    spacing = median_spacing(target)
    checked = verify(source, target, Transform.identity(3), NearestTree(target), 3.0 * spacing, 6.0 * spacing)
    signal = checked.signals["core_stability"]
    assert checked.verdict == "confident", checked.reasons
    assert signal.threshold == MIN_CORE_STABILITY and signal.passed and signal.value > 0.95
