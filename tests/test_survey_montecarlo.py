"""Monte Carlo of the surveyor's stochastic model: a GNSS-like network whose vertical is three times noisier than
its horizontal. With per-axis sigmas (core.estimators.whitened, as the pipeline fits a file with
sigma_h/sigma_v columns)
sigma0^2 averages 1 and the reported std of tilt and height match the spread of the estimates; with one sigma per
point (the one-sigma model) the same data fail the global test and the std are optimistic."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pointalign.core.estimators.closed_form import estimate
from pointalign.core.estimators.uncertainty import adjust, global_test
from pointalign.core.estimators.whitened import adjust_blocks, fit_generalised, weight_blocks

pytestmark = pytest.mark.long  # 500 adjustments: about 2 s of CPU, more on a busy machine

SETS = 500
POINTS = 10
SIGMA_H, SIGMA_V = 0.01, 0.03  # GNSS: the height three times worse than the position
TILT_AND_HEIGHT = ("rx", "ry", "tz")


def _network(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, Rotation, np.ndarray]:
    """A 2 km network with 40 m of relief (local east, north, up), and the true transform's target points."""
    source = np.column_stack([rng.uniform(-1000, 1000, (POINTS, 2)), rng.uniform(-20, 20, POINTS)])
    rotation = Rotation.from_rotvec([2e-5, -3e-5, 0.4])
    translation = np.array([350.0, -120.0, 42.0])
    return source, rotation.apply(source) + translation, rotation, translation


def _errors(fitted, rotation: Rotation, translation: np.ndarray) -> np.ndarray:
    """(rx, ry, rz, tx, ty, tz) of the estimate minus the truth, in the covariance's parameters:
    R_est = exp([omega]x) R_true."""
    omega = (Rotation.from_matrix(fitted.rotation) * rotation.inv()).as_rotvec()
    return np.concatenate([omega, fitted.translation - translation])


@pytest.fixture(scope="module")
def replicas() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(20261222)
    source, exact, rotation, translation = _network(rng)
    covariances = np.zeros((POINTS, 3, 3))
    covariances[:, [0, 1, 2], [0, 1, 2]] = [SIGMA_H**2, SIGMA_H**2, SIGMA_V**2]
    unit = float(np.sqrt(np.mean(np.einsum("nii->n", covariances)) / 3))  # the pipeline's sigma of unit weight
    blocks = weight_blocks(covariances, unit)
    out: dict[str, list] = {k: [] for k in ("errors", "std", "variance_factor", "one_sigma_rejected", "one_sigma_std")}
    for _ in range(SETS):
        target = exact + rng.normal(size=exact.shape) * [SIGMA_H, SIGMA_H, SIGMA_V]
        fitted = fit_generalised(source, target, "rigid", blocks)
        adjustment = adjust_blocks(fitted, source, target, "rigid", blocks, sigma_apriori=unit)
        out["errors"].append(_errors(fitted, rotation, translation))
        out["std"].append(adjustment.std)
        out["variance_factor"].append(global_test(adjustment, unit, 0.05).variance_factor)
        # one sigma per point, as a surveyor quoting the GNSS position precision would give it today
        closed = estimate(source, target, "rigid").transform
        one = adjust(closed, source, target, "rigid", sigma_apriori=SIGMA_H)
        out["one_sigma_rejected"].append(not global_test(one, SIGMA_H, 0.05).passed)
        out["one_sigma_std"].append(one.std)
    return {k: np.asarray(v) for k, v in out.items()}


def test_per_axis_sigmas_give_unit_variance_factor(replicas):
    # sigma0^2 / sigma^2 ~ chi2(r) / r with r = 3*10 - 6 = 24: std sqrt(2/r) = 0.29 per set, 0.013 for the mean
    # of 500; 0.05 is four of those, so a wrong stochastic model (the one-sigma one gives about 3.7) cannot pass
    factor = replicas["variance_factor"]
    assert abs(factor.mean() - 1.0) < 0.05, factor.mean()


def test_per_axis_sigmas_report_the_spread_of_tilt_and_height(replicas):
    # the spread of 500 estimates is known to 1/sqrt(2*500) = 3.2 %: 10 % is three of those
    names = ("rx", "ry", "rz", "tx", "ty", "tz")
    spread = replicas["errors"].std(axis=0)
    reported = replicas["std"].mean(axis=0)
    for name in TILT_AND_HEIGHT:
        k = names.index(name)
        assert abs(reported[k] / spread[k] - 1) < 0.10, (name, reported[k], spread[k])
    assert np.all(np.abs(replicas["errors"].mean(axis=0)) < 4 * spread / np.sqrt(SETS))  # unbiased


def test_one_sigma_per_point_fails_the_same_data(replicas):
    names = ("rx", "ry", "rz", "tx", "ty", "tz")
    assert replicas["one_sigma_rejected"].mean() > 0.9  # the global test rejects most sets (94 %)
    spread = replicas["errors"].std(axis=0)
    reported = replicas["one_sigma_std"].mean(axis=0)
    for name in TILT_AND_HEIGHT:  # and tilt and height look at least twice as good as they are
        k = names.index(name)
        assert reported[k] / spread[k] < 0.5, (name, reported[k], spread[k])  # measured 0.34, 0.34, 0.32
