"""Constrained models: a rotation about the vertical (``up``) axis only.

- ``yaw``: rotation about ``up`` plus a 3-D translation (4 DoF; gravity-aligned LiDAR, VIO);
- ``yaw-similarity``: plus one scale (5 DoF; the 2-D Helmert with a height shift, the scale isotropic
  so that the result stays a similarity ``y = s R x + t``);
- ``planar``: x, y and yaw only (3 DoF): the translation along ``up`` is zero.

Each minimises ``sum w_i |y_i - (s R x_i + t)|^2`` over rotations R about ``up`` in closed form. With
R restricted to the plane rotations about ``up``, the vertical term ``(y_v - s x_v - t_v)^2`` does not
depend on R, so the rotation is Umeyama's (1991, eq. (39)-(40)) 2-D solution on the horizontal
cross-covariance alone; for a 2x2 matrix C the proper rotation maximising ``trace(R^T C)`` has the
angle ``atan2(C_10 - C_01, C_00 + C_11)``. The scale follows from eq. (42) with the vertical part
added to numerator and denominator, ``s = (trace(R_h^T C_hh) + C_vv) / trace(Sigma_x)``, and the
translation from eq. (41), ``t = mu_y - s R mu_x``: its vertical part is the weighted height shift
``mu_y,v - s mu_x,v``. ``planar`` sets ``t_v = 0``: the vertical residuals are then ``y_v - x_v``,
which no parameter absorbs, and the horizontal part is again the 2-D rigid solution.

In 2-D data (two coordinates, which are the horizontal plane) ``yaw`` and ``planar`` are the 2-D rigid
model and ``yaw-similarity`` the 2-D similarity: there is no vertical to constrain. ``up`` must then
be ``z`` (the axis normal to the plane).
"""

from __future__ import annotations

import numpy as np

from ...errors import DegenerateError, InputError
from ..geometry.moments import Moments
from ..geometry.transform import FloatArray, Transform

CONSTRAINED_MODELS = ("yaw", "yaw-similarity", "planar")
UP_AXES = ("x", "y", "z")
# (first horizontal, second horizontal, vertical): a right-handed cyclic order, so that a positive
# angle turns the first horizontal axis towards the second, anticlockwise seen from +up.
_AXES = {"z": (0, 1, 2), "x": (1, 2, 0), "y": (2, 0, 1)}
# An RMS horizontal spread below this many ulps of the coordinates: every point on one vertical line.
_COINCIDENT_ULPS = 64.0


def axes(up: str) -> tuple[int, int, int]:
    """Indices (h1, h2, v) of the horizontal axes and the vertical one for ``up``."""
    if up not in _AXES:
        raise InputError(f"unknown up axis {up!r}: expected one of {', '.join(UP_AXES)}")
    return _AXES[up]


def planar_equivalent(model: str, dimension: int, up: str = "z") -> str:
    """The model actually solved: in 2-D, yaw and planar are rigid, yaw-similarity is similarity."""
    if up not in _AXES:
        raise InputError(f"unknown up axis {up!r}: expected one of {', '.join(UP_AXES)}")
    if model not in CONSTRAINED_MODELS or dimension == 3:
        return model
    if dimension != 2:
        raise InputError(f"--model {model} needs 2-D or 3-D points, got {dimension}-D")
    if up != "z":
        raise InputError(f"--up {up}: 2-D points are the horizontal plane, whose up axis is z")
    return "similarity" if model == "yaw-similarity" else "rigid"


def yaw_rotation(angle: float | FloatArray, up: str) -> FloatArray:
    """Rotation matrices (3x3, or (B, 3, 3) for an array of angles) about ``up``."""
    h1, h2, v = axes(up)
    a = np.asarray(angle, dtype=np.float64)
    out = np.zeros((*a.shape, 3, 3))
    c, s = np.cos(a), np.sin(a)
    out[..., h1, h1] = c
    out[..., h1, h2] = -s
    out[..., h2, h1] = s
    out[..., h2, h2] = c
    out[..., v, v] = 1.0
    return out


def yaw_angle(cross_hh: FloatArray) -> FloatArray:
    """Angles of the proper 2-D rotations maximising ``trace(R^T C)`` for (..., 2, 2) matrices C
    (Umeyama 1991, eq. (39)-(40) in 2-D, where the SVD reduces to one atan2)."""
    c = np.asarray(cross_hh)
    return np.arctan2(c[..., 1, 0] - c[..., 0, 1], c[..., 0, 0] + c[..., 1, 1])


def transform_from_constrained_moments(moments: Moments, model: str, up: str) -> Transform:
    """The least-squares yaw, yaw-similarity or planar transform from 3-D moments."""
    h1, h2, v = axes(up)
    h = [h1, h2]
    cross = moments.cross
    angle = float(yaw_angle(cross[np.ix_(h, h)]))
    rotation = yaw_rotation(angle, up)
    scale = 1.0
    if model == "yaw-similarity":
        # Umeyama (1991), eq. (42) with R restricted to yaw: trace(R^T C) / trace(Sigma_x).
        scale = float(np.sum(rotation * cross)) / float(np.trace(moments.cov_source))
    translation = moments.mean_target - scale * (rotation @ moments.mean_source)  # eq. (41)
    if model == "planar":
        translation[v] = 0.0
    return Transform(rotation, translation, scale)


def require_constrained_well_posed(model: str, moments: Moments, up: str) -> None:
    """Two pairs at least, and points that do not all lie on one vertical line (which leaves the yaw free)."""
    if moments.count < 2:
        raise DegenerateError(f"too few points: a 3-D {model} transform needs at least 2 pairs, got {moments.count}")
    spread_floor = _COINCIDENT_ULPS * np.finfo(float).eps * moments.magnitude
    h1, h2, _ = axes(up)
    h = [h1, h2]
    for name, cov in (("source", moments.cov_source), ("target", moments.cov_target)):
        if model == "yaw-similarity" and name == "source" and not float(np.trace(cov)) > 0:
            raise DegenerateError("coincident points: every source point is at the same place")
        horizontal = float(np.sqrt(max(np.trace(cov[np.ix_(h, h)]), 0.0)))
        if horizontal <= spread_floor:
            raise DegenerateError(
                f"the {name} points lie on one vertical line (horizontal spread {horizontal:.3g}): "
                "the rotation about the up axis is undetermined"
            )


def batched_fit(xs: FloatArray, ys: FloatArray, model: str, up: str) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Closed-form constrained fits of B (B, m, 3) samples: rotations (B, 3, 3), translations (B, 3), scales (B,)."""
    h1, h2, v = axes(up)
    b = xs.shape[0]
    mx = xs.mean(axis=1)
    my = ys.mean(axis=1)
    xc = xs - mx[:, None, :]
    yc = ys - my[:, None, :]
    cross = np.einsum("bmi,bmj->bij", yc, xc)
    h = np.array([h1, h2])
    angles = yaw_angle(cross[:, h[:, None], h[None, :]])
    rotations = yaw_rotation(angles, up)
    scales = np.ones(b)
    if model == "yaw-similarity":
        variance = np.einsum("bmi,bmi->b", xc, xc)
        with np.errstate(divide="ignore", invalid="ignore"):
            scales = np.einsum("bij,bij->b", rotations, cross) / variance
    translations = my - scales[:, None] * np.einsum("bij,bj->bi", rotations, mx)
    if model == "planar":
        translations[:, v] = 0.0
    return rotations, translations, scales


def horizontal_extent(points: FloatArray, up: str) -> FloatArray:
    """Largest horizontal distance between two points of each (B, m, 3) sample."""
    h1, h2, _ = axes(up)
    flat = points[:, :, [h1, h2]]
    m = flat.shape[1]
    best = np.zeros(flat.shape[0])
    for a in range(m):
        for c in range(a + 1, m):
            diff = flat[:, a] - flat[:, c]
            best = np.maximum(best, np.sqrt(np.einsum("bd,bd->b", diff, diff)))
    return best
