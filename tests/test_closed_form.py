"""The closed-form estimators: recovery, reflections, weights, degeneracy, precision, oracles."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pointalign import DegenerateError, InputError, estimate, fit
from pointalign.core.geometry.transform import rotation_difference_deg
from tests.conftest import random_rotation


def _check_rotation(r: np.ndarray) -> None:
    d = r.shape[0]
    assert np.allclose(r @ r.T, np.eye(d), atol=1e-10)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-10)


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    model=st.sampled_from(["rigid", "similarity", "translation"]),
    d=st.sampled_from([2, 3, 4]),
    weighted=st.booleans(),
    noise=st.sampled_from([0.0, 1e-3]),
    n=st.integers(6, 60),
)
def test_recovers_transform(seed, model, d, weighted, noise, n):
    rng = np.random.default_rng(seed)
    rotation = random_rotation(rng, d) if model != "translation" else np.eye(d)
    scale = float(rng.uniform(0.2, 5.0)) if model == "similarity" else 1.0
    translation = rng.uniform(-100, 100, d)
    x = rng.uniform(-10, 10, (n, d))
    y = scale * x @ rotation.T + translation + rng.normal(0, noise, (n, d))
    w = rng.uniform(0.1, 2.0, n) if weighted else None
    t = fit(x, y, model=model, weights=w)
    _check_rotation(t.rotation)
    tol = 1e-8 if noise == 0 else 0.05
    assert np.allclose(t.rotation, rotation, atol=tol)
    assert t.scale == pytest.approx(scale, rel=tol)
    assert np.allclose(t.translation, translation, atol=tol * 100)
    assert np.allclose(t.inverse().apply(t.apply(x)), x, atol=1e-8)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), d=st.sampled_from([2, 3]), model=st.sampled_from(["rigid", "similarity"]))
def test_reflected_input_gives_a_rotation_never_a_reflection(seed, d, model):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(20, d))
    mirror = np.eye(d)
    mirror[0, 0] = -1.0
    y = x @ mirror.T
    t = fit(x, y, model=model)
    _check_rotation(t.rotation)
    # No rotation reaches a mirror image: the best one must leave a residual.
    assert np.linalg.norm(t.apply(x) - y) > 1e-3


def test_umeyama_worked_example():
    x = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    y = np.array([[0.0, 0.0], [-1.0, 0.0], [0.0, 2.0]])
    t = fit(x, y, model="similarity")
    assert t.scale == pytest.approx(0.721, abs=5e-4)
    assert np.allclose(t.rotation, [[0.832, 0.555], [-0.555, 0.832]], atol=5e-4)
    assert np.allclose(t.translation, [-0.8, 0.4], atol=5e-4)


@pytest.mark.parametrize("model", ["rigid", "similarity"])
def test_same_answer_in_km_m_and_um(rng, model):
    x = rng.normal(size=(8, 3))
    r = random_rotation(rng, 3)
    y = 1.7 * x @ r.T + np.array([3.0, -2.0, 1.0]) if model == "similarity" else x @ r.T + np.array([3.0, -2.0, 1.0])
    results = []
    for unit in (1.0, 1e-6, 1e-9):
        e = estimate(x * unit, y * unit, model=model)
        results.append(e)
        assert np.allclose(e.transform.rotation, r, atol=1e-12)
        assert np.allclose(e.transform.translation / unit, [3.0, -2.0, 1.0], atol=1e-10)
    ratios = [e.conditioning.ratio for e in results]
    assert max(ratios) - min(ratios) < 1e-9


@pytest.mark.parametrize("unit", [1.0, 1e-6, 1e-9, 1e6])
def test_collinear_3d_refused_at_every_scale(unit):
    x = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0], [3.5, 3.5, 3.5]]) * unit
    with pytest.raises(DegenerateError, match="collinear"):
        fit(x, x + 1.0)


@pytest.mark.parametrize("unit", [1.0, 1e-9, 1e7])
def test_coincident_refused(unit):
    x = np.full((5, 3), 2.0) * unit
    with pytest.raises(DegenerateError, match="coincident"):
        fit(x, x)
    with pytest.raises(DegenerateError, match="coincident"):
        fit(np.full((4, 2), 1.0) * unit, np.full((4, 2), 3.0) * unit, model="similarity")


def test_collinear_target_refused(rng):
    x = rng.normal(size=(10, 3))
    y = np.outer(np.arange(10.0), [1.0, 2.0, 3.0])
    with pytest.raises(DegenerateError, match="target"):
        fit(x, y)


def test_too_few_points():
    with pytest.raises(DegenerateError, match="too few points"):
        fit(np.eye(3)[:2], np.eye(3)[:2])
    with pytest.raises(DegenerateError, match="too few points"):
        fit(np.zeros((1, 2)), np.zeros((1, 2)))
    # a translation needs one pair
    t = fit(np.zeros((1, 3)), np.ones((1, 3)), model="translation")
    assert np.allclose(t.translation, 1.0)


def test_coplanar_accepted_and_exact(rng):
    """Arun section IV: coplanar points determine the rotation once the determinant is corrected."""
    x = np.column_stack([rng.normal(size=(12, 2)), np.zeros(12)])
    r = random_rotation(rng, 3)
    t = fit(x, x @ r.T + 5.0)
    assert np.allclose(t.rotation, r, atol=1e-12)
    e = estimate(x, x @ r.T)
    assert e.conditioning.source_singular_values[2] < 1e-9 < e.conditioning.ratio


def test_large_coordinates_keep_precision(rng):
    x = rng.uniform(0, 500, (50, 3))
    r = random_rotation(rng, 3)
    offset = np.array([6_378_137.0, 4_500_000.0, 1_200_000.0])  # ECEF-sized
    y = x @ r.T + offset
    t = fit(x + np.array([512_000.0, 4_100_000.0, 100.0]), y)
    residual = np.abs(t.apply(x + np.array([512_000.0, 4_100_000.0, 100.0])) - y).max()
    assert residual < 1e-8
    assert rotation_difference_deg(t, type(t)(r, np.zeros(3))) < 1e-9


def test_weights_select_pairs(rng):
    x = rng.normal(size=(30, 3))
    r = random_rotation(rng, 3)
    y = x @ r.T
    y[:5] += 10.0  # corrupted pairs, weight zero
    w = np.ones(30)
    w[:5] = 0.0
    t = fit(x, y, weights=w)
    assert np.allclose(t.rotation, r, atol=1e-12)
    with pytest.raises(InputError, match="weights must be finite"):
        fit(x, y, weights=-w)
    with pytest.raises(InputError, match="all weights are zero"):
        fit(x, y, weights=np.zeros(30))


def test_bad_shapes_and_values():
    with pytest.raises(InputError, match="same shape"):
        fit(np.zeros((4, 3)), np.zeros((5, 3)))
    with pytest.raises(InputError, match="NaN"):
        fit(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [np.nan, 0, 0]]), np.eye(4, 3))
    with pytest.raises(InputError, match="unknown model"):
        fit(np.eye(3), np.eye(3), model="affine")


def test_quaternion_agrees_with_svd(rng):
    for _ in range(20):
        x = rng.uniform(-3, 3, (15, 3))
        y = 1.3 * x @ random_rotation(rng, 3).T + rng.normal(0, 0.2, (15, 3)) + 4.0
        for model in ("rigid", "similarity"):
            a = fit(x, y, model=model, method="svd")
            b = fit(x, y, model=model, method="quaternion")
            assert np.abs(a.matrix - b.matrix).max() < 1e-10
    with pytest.raises(InputError, match="3-D only"):
        fit(np.eye(2), np.eye(2), method="quaternion")


def test_oracle_scipy_align_vectors(rng):
    from scipy.spatial.transform import Rotation

    x = rng.normal(size=(40, 3))
    y = x @ random_rotation(rng, 3).T + rng.normal(0, 0.05, (40, 3))
    xc, yc = x - x.mean(0), y - y.mean(0)
    expected = Rotation.align_vectors(yc, xc)[0].as_matrix()
    assert np.allclose(fit(x, y).rotation, expected, atol=1e-10)


def test_oracle_skimage_similarity(rng):
    transform = pytest.importorskip("skimage.transform")
    x = rng.uniform(0, 100, (25, 2))
    th = 0.4
    y = 2.0 * x @ np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]]).T + 7.0
    y += rng.normal(0, 0.5, y.shape)
    if hasattr(transform.SimilarityTransform, "from_estimate"):  # scikit-image >= 0.26
        sk = transform.SimilarityTransform.from_estimate(x, y)
    else:
        sk = transform.SimilarityTransform()
        assert sk.estimate(x, y)
    assert np.allclose(fit(x, y, model="similarity").matrix, sk.params, atol=1e-9)
