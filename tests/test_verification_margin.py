"""The verdict's margin on labelled synthetic poses (pipeline/verify/margins.py: signal_margins, pose_margin):
two samplings of one noisy surface at the right pose pass, the same surfaces crossing fail, each with its margin.

Two independent uniform (Poisson) samplings of one surface are the right pose's worst case for residual sharpness:
the nearest-point residual then has the law of the nearest-neighbour spacing itself, so its median is about one
spacing, 0.33 of the 3-spacing inlier distance (PCL's office keypoints measure 0.33); a scanner's regular grid
gives half that. Residuals spread evenly over the inlier distance (surfaces that cross) have a median of 0.5."""

import numpy as np
import pytest

from pointalign.core.geometry.spacing import median_spacing
from pointalign.core.geometry.transform import Transform
from pointalign.core.registration.nearest import NearestTree
from pointalign.pipeline.verify.margins import pose_margin, signal_margins
from pointalign.pipeline.verify.verification import verify


def _terrain(rng: np.random.Generator, count: int, grid: bool = False) -> np.ndarray:
    """A 4 x 4 m patch of hills (0.3 m, about 1.5 m across) with a 1 m step: a surface that fixes all six motions.
    Sampled uniformly at random, or (``grid``) on a regular grid in x, y at a random offset, as a scanner samples."""
    if grid:
        side = int(np.sqrt(count))
        u = (np.arange(side) + rng.uniform()) * 4.0 / side
        x, y = (a.ravel() for a in np.meshgrid(u, u))
    else:
        x, y = rng.uniform(0, 4, count), rng.uniform(0, 4, count)
    z = 0.3 * np.sin(2.1 * x) * np.cos(1.7 * y) + np.where(x > 2.0, 1.0, 0.0) * (y > 2.0)
    return np.column_stack([x, y, z])


def _verified(source: np.ndarray, target: np.ndarray, pose: Transform):
    spacing = median_spacing(target)
    return verify(source, target, pose, NearestTree(target), 3.0 * spacing, 6.0 * spacing)


def _samplings(grid: bool) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(7)
    noise = 0.005  # 5 mm, about a third of the spacing
    source, target = _terrain(rng, 20_000, grid), _terrain(rng, 20_000, grid)
    return source + rng.normal(0, noise, source.shape), target + rng.normal(0, noise, target.shape)


@pytest.fixture(scope="module")
def samplings():
    return _samplings(grid=False)


@pytest.mark.parametrize("grid, sharpness, smallest", [(False, (0.30, 0.36), 0.05), (True, (0.10, 0.25), 0.4)])
def test_a_right_pose_on_a_noisy_surface_passes_with_a_margin(grid, sharpness, smallest):
    source, target = _samplings(grid)
    checked = _verified(source, target, Transform.identity(3))
    values = {name: s.value for name, s in checked.signals.items()}
    assert checked.verdict == "confident", checked.reasons
    assert sharpness[0] < values["residual_sharpness"] < sharpness[1]
    margins = signal_margins(values)
    # the smallest: residual sharpness's, ln(0.38 / value), or core stability's, about ln(1 / 0.72) = 0.33 (a
    # right pose's coinciding part is all of its overlap: a ratio near 1)
    assert pose_margin(values) == pytest.approx(min(margins["residual_sharpness"], margins["core_stability"]))
    assert margins["residual_sharpness"] > smallest
    assert values["core_stability"] > 0.95 and margins["core_stability"] > 0.2
    # the upper quartile: a Rayleigh's (0.475 at worst, for Poisson samplings) stays under 0.52
    assert values["residual_spread"] < 0.48 and signal_margins(values)["residual_spread"] > 0.08


def test_surfaces_that_cross_fail_with_a_margin(samplings):
    source, target = samplings
    a = np.radians(25.0)  # tilted 25 degrees about the patch's middle: the two surfaces cross along a line
    rotation = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(a), -np.sin(a)], [0.0, np.sin(a), np.cos(a)]])
    centre = source.mean(axis=0)
    checked = _verified(source, target, Transform(rotation, centre - rotation @ centre))
    values = {name: s.value for name, s in checked.signals.items()}
    assert checked.verdict == "unsupported"
    assert "residual_sharpness" in " ".join(checked.reasons) or values["overlap_source"] < 0.1
    margin = pose_margin(values)
    assert margin is not None and margin < -0.2  # the weakest signal at least e^0.2 = 1.2x past its threshold
    assert values["residual_spread"] > 0.6 and signal_margins(values)["residual_spread"] < -0.1
