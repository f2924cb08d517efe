"""Closed-form least-squares estimators: Arun et al. (1987) with Umeyama's (1991) correction, and Horn (1987).

Both minimise ``sum w_i |y_i - (s R x_i + t)|^2`` over proper rotations R; they agree to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ..geometry.moments import Moments, as_point_pairs, weighted_moments
from ..geometry.transform import FloatArray, Transform
from .conditioning import Conditioning, measure, require_well_posed
from .constrained import (
    CONSTRAINED_MODELS,
    planar_equivalent,
    require_constrained_well_posed,
    transform_from_constrained_moments,
)

MODELS = ("rigid", "similarity", "translation", *CONSTRAINED_MODELS)
METHODS = ("svd", "quaternion")


@dataclass(frozen=True)
class Estimate:
    """A fitted transform and the conditioning of the data it came from."""

    transform: Transform
    conditioning: Conditioning


def rotation_svd(cross: FloatArray) -> tuple[FloatArray, float]:
    """Best proper rotation for the cross-covariance ``cross = E[(y - mu_y)(x - mu_x)^T]``.

    Returns R and ``trace(D S)``, the numerator of Umeyama's scale.
    """
    u, s, vh = np.linalg.svd(cross)
    # Umeyama (1991), eq. (39)/(43): flip the weakest axis when U V^T would be a reflection.
    signs = np.ones(len(s))
    if np.linalg.det(u) * np.linalg.det(vh) < 0:
        signs[-1] = -1.0
    rotation = (u * signs) @ vh  # eq. (40): R = U S V^T
    return rotation, float(np.dot(s, signs))


def rotation_quaternion(cross: FloatArray) -> tuple[FloatArray, float]:
    """Horn (1987): the rotation is the unit quaternion of the largest eigenvalue of a 4x4 matrix N."""
    if cross.shape != (3, 3):
        raise InputError(f"--method quaternion is 3-D only; these points are {cross.shape[0]}-D")
    m = cross.T  # Horn's M = sum x y^T, with S_ab = sum x_a y_b
    sxx, sxy, sxz = m[0]
    syx, syy, syz = m[1]
    szx, szy, szz = m[2]
    # Horn (1987), eq. (4.3.2)... the symmetric matrix N of section 4.
    n = np.array(
        [
            [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
            [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
            [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
            [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
        ]
    )
    _, vectors = np.linalg.eigh(n)
    w, x, y, z = vectors[:, -1]
    rotation = np.array(
        [
            [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (y * x + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
            [2 * (z * x - w * y), 2 * (z * y + w * x), w * w - x * x - y * y + z * z],
        ]
    )
    return rotation, float(np.sum(rotation * cross))  # trace(R^T cross)


def transform_from_moments(moments: Moments, model: str, method: str = "svd", up: str = "z") -> Transform:
    """The least-squares transform given the moments; assumes the geometry was checked."""
    d = moments.mean_source.shape[0]
    model = planar_equivalent(model, d, up)
    if model in CONSTRAINED_MODELS:
        return transform_from_constrained_moments(moments, model, up)
    if model == "translation":
        return Transform(np.eye(d), moments.mean_target - moments.mean_source, 1.0)
    solve = rotation_quaternion if method == "quaternion" else rotation_svd
    rotation, trace_ds = solve(moments.cross)
    scale = 1.0
    if model == "similarity":
        variance_source = float(np.trace(moments.cov_source))
        scale = trace_ds / variance_source  # Umeyama (1991), eq. (42)
    translation = moments.mean_target - scale * (rotation @ moments.mean_source)  # eq. (41)
    return Transform(rotation, translation, scale)


def estimate(
    source: object,
    target: object,
    model: str = "rigid",
    weights: object | None = None,
    method: str = "svd",
    up: str = "z",
) -> Estimate:
    """Fit ``target ~ s R source + t`` in closed form; raise DegenerateError when it is not determined.

    ``model`` is one of MODELS; the constrained ones (yaw, yaw-similarity, planar) rotate about the
    ``up`` axis only (see core.estimators.constrained).
    """
    if model not in MODELS:
        raise InputError(f"unknown model {model!r}: expected one of {', '.join(MODELS)}")
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}: expected one of {', '.join(METHODS)}")
    x, y, w = as_point_pairs(source, target, weights)
    if x.shape[0] == 0:
        raise InputError("no point pairs")
    solved = planar_equivalent(model, x.shape[1], up)
    if solved in CONSTRAINED_MODELS and method != "svd":
        raise InputError(f"--method {method} applies to rigid and similarity; --model {model} has its own closed form")
    moments = weighted_moments(x, y, w)
    conditioning = measure(moments)
    if solved in CONSTRAINED_MODELS:
        require_constrained_well_posed(solved, moments, up)
    else:
        require_well_posed(solved, moments, conditioning)
    return Estimate(transform_from_moments(moments, solved, method, up), conditioning)


def fit(
    source: object,
    target: object,
    model: str = "rigid",
    weights: object | None = None,
    method: str = "svd",
    up: str = "z",
) -> Transform:
    """The closed-form transform that maps ``source`` (N, d) onto ``target`` (N, d)."""
    return estimate(source, target, model=model, weights=weights, method=method, up=up).transform
