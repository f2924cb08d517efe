"""Published transforms that are rotations only to a few digits, and the nearest rotation to them.

Ground-truth poses are often printed with six to eight significant digits (the 3DMatch ``gt.log`` files,
KITTI's calibration): their rotation part is orthonormal to about 1e-5, not to machine precision. Such a
matrix is accepted when it is within ``ORTHONORMAL_TOLERANCE`` of a scaled rotation and replaced by the
nearest one: for ``A = u diag(s) vh``, the rotation nearest ``A`` in the Frobenius norm is ``u vh``
(the orthogonal Procrustes solution; Higham 1986, "Computing the polar decomposition", eq. (1.1)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .transform import Transform

ORTHONORMAL_TOLERANCE = 1e-4  # relative: max |R^T R - I| of the scale-normalised linear part
EXACT = 1e-9  # below this a matrix is a rotation to the digits it was written with: used as it is


@dataclass(frozen=True)
class Projected:
    transform: Transform
    deviation: float  # max |R^T R - I| of the matrix as given, R = linear part / scale
    projected: bool  # the rotation was replaced by the nearest one


def orthonormality_deviation(linear: np.ndarray) -> tuple[float, float]:
    """(scale, max |R^T R - I|) with R = linear / scale and scale = det^(1/d), from the singular values."""
    d = linear.shape[0]
    det = float(np.linalg.det(linear))
    if not det > 0:
        return math.nan, math.inf
    scale = det ** (1.0 / d)
    s = np.linalg.svd(linear, compute_uv=False) / scale
    return scale, float(np.max(np.abs(s * s - 1.0)))


def nearest_similarity(matrix: ArrayLike, tolerance: float = ORTHONORMAL_TOLERANCE) -> Projected:
    """The transform of a homogeneous matrix whose linear part is a scaled rotation to ``tolerance``.

    Raises ValueError (with what was found) for a reflection, a singular, sheared or unequally scaled
    linear part, or a last row that is not (0, ..., 0, 1).
    """
    m = np.asarray(matrix, dtype=np.float64)
    if m.ndim != 2 or m.shape[0] != m.shape[1] or m.shape[0] < 2:
        raise ValueError(f"expected a square (d+1)x(d+1) matrix, got shape {m.shape}")
    d = m.shape[0] - 1
    linear = m[:d, :d]
    scale, deviation = orthonormality_deviation(linear)
    if deviation <= EXACT:
        return Projected(Transform.from_matrix(m), deviation, False)
    if not np.allclose(m[d, :d], 0.0, atol=1e-9) or not math.isclose(m[d, d], 1.0, abs_tol=1e-9):
        raise ValueError("the last row of a homogeneous matrix must be (0, ..., 0, 1)")
    if not math.isfinite(deviation):
        det = float(np.linalg.det(linear))
        raise ValueError(f"the linear part has determinant {det:.6g}: not a rotation (a reflection or singular)")
    if deviation > tolerance:
        raise ValueError(
            f"the linear part is not a scaled rotation: orthonormal only to {deviation:.2g} (accepted: {tolerance:g}); "
            "it shears or scales axes unequally"
        )
    u, _, vh = np.linalg.svd(linear / scale)
    return Projected(Transform(u @ vh, m[:d, d], scale), deviation, True)
