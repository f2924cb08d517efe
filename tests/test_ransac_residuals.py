"""RANSAC's 3-D residuals of many hypotheses, one coordinate at a time on blocks, are the same bits as the
(B, N, 3) einsums they replace (so the scores, the chosen samples and the results do not change)."""

from __future__ import annotations

import numpy as np

from pointalign.core.estimators import minimal


def _einsum(rotations, translations, scales, x, y):  # type: ignore[no-untyped-def]
    linear = rotations * scales[:, None, None]
    predicted = np.einsum("bij,nj->bni", linear, x) + translations[:, None, :]
    predicted -= y[None, :, :]
    return np.einsum("bni,bni->bn", predicted, predicted)


def test_blocked_3d_residuals_are_the_einsums_bits() -> None:
    rng = np.random.default_rng(21)
    for b, n, size in ((256, 765, 0.05), (240, 2383, 1.0), (3, 40_000, 70.0), (1, 1, 1.0), (700, 4096, 1e-3)):
        rotations = np.linalg.qr(rng.normal(size=(b, 3, 3)))[0]
        translations, scales = rng.normal(size=(b, 3)) * size, rng.uniform(0.5, 2.0, b)
        x = rng.normal(size=(n, 3)) * size * rng.uniform(0.0, 1.0, (n, 3)) ** 3
        y = rng.normal(size=(n, 3)) * size
        ours = minimal.squared_residuals(rotations, translations, scales, x, y)
        assert ours.shape == (b, n) and ours.tobytes() == _einsum(rotations, translations, scales, x, y).tobytes()
        assert not np.shares_memory(ours, x)
    strided = rng.normal(size=(500, 6))[:, ::2]  # a non-contiguous view: the same answers
    r = np.linalg.qr(rng.normal(size=(9, 3, 3)))[0]
    t, s = rng.normal(size=(9, 3)), np.ones(9)
    assert minimal.squared_residuals(r, t, s, strided, strided[::-1]).tobytes() == (
        _einsum(r, t, s, strided, strided[::-1]).tobytes()
    )
