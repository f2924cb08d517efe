"""The one transform type: ``y = scale * rotation @ x + translation``, points as rows."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Transform:
    """A similarity transform in d dimensions that maps source points into the target frame.

    ``rotation`` is a proper rotation (det = +1), ``scale`` > 0. The shape of this object never
    depends on how it was estimated.
    """

    rotation: FloatArray
    translation: FloatArray
    scale: float = 1.0
    _matrix: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        rotation = np.array(self.rotation, dtype=np.float64)
        translation = np.array(self.translation, dtype=np.float64).reshape(-1)
        d = translation.shape[0]
        if rotation.shape != (d, d):
            raise ValueError(f"rotation must be {d}x{d} to match a {d}-vector translation, got {rotation.shape}")
        if not (self.scale > 0 and math.isfinite(self.scale)):
            raise ValueError(f"scale must be a positive finite number, got {self.scale}")
        rotation.setflags(write=False)
        translation.setflags(write=False)
        matrix = np.eye(d + 1)
        matrix[:d, :d] = self.scale * rotation
        matrix[:d, d] = translation
        matrix.setflags(write=False)
        object.__setattr__(self, "rotation", rotation)
        object.__setattr__(self, "translation", translation)
        object.__setattr__(self, "scale", float(self.scale))
        object.__setattr__(self, "_matrix", matrix)

    @classmethod
    def identity(cls, dimension: int = 3) -> Transform:
        return cls(np.eye(dimension), np.zeros(dimension), 1.0)

    @classmethod
    def from_matrix(cls, matrix: ArrayLike) -> Transform:
        """Split a homogeneous (d+1)x(d+1) matrix into scale, rotation and translation.

        Raises ValueError when the linear part is not a positive multiple of a proper rotation.
        """
        m = np.asarray(matrix, dtype=np.float64)
        if m.ndim != 2 or m.shape[0] != m.shape[1] or m.shape[0] < 2:
            raise ValueError(f"expected a square (d+1)x(d+1) matrix, got shape {m.shape}")
        d = m.shape[0] - 1
        if not np.allclose(m[d, :d], 0.0, atol=1e-9) or not math.isclose(m[d, d], 1.0, abs_tol=1e-9):
            raise ValueError("the last row of a homogeneous matrix must be (0, ..., 0, 1)")
        linear = m[:d, :d]
        det = float(np.linalg.det(linear))
        if not det > 0:
            raise ValueError(f"the linear part has determinant {det:.6g}: not a rotation (a reflection or singular)")
        scale = det ** (1.0 / d)
        rotation = linear / scale
        if not np.allclose(rotation @ rotation.T, np.eye(d), atol=1e-6):
            raise ValueError("the linear part is not a scaled rotation (it shears or scales axes unequally)")
        return cls(rotation, m[:d, d], scale)

    @property
    def dimension(self) -> int:
        return int(self.translation.shape[0])

    @property
    def matrix(self) -> FloatArray:
        """The homogeneous (d+1)x(d+1) matrix, row-major, read-only."""
        return self._matrix

    def apply(self, points: ArrayLike) -> FloatArray:
        """Map (N, d) source points into the target frame."""
        p = np.asarray(points, dtype=np.float64)
        linear = self.scale * self.rotation
        return p @ linear.T + self.translation

    def inverse(self) -> Transform:
        """The transform that maps target points back to the source frame."""
        rotation_t = self.rotation.T
        inv_scale = 1.0 / self.scale
        return Transform(rotation_t, -inv_scale * (rotation_t @ self.translation), inv_scale)

    def compose(self, other: Transform) -> Transform:
        """``self.compose(other)`` applies ``other`` first, then ``self``."""
        if other.dimension != self.dimension:
            raise ValueError(f"cannot compose a {self.dimension}-D with a {other.dimension}-D transform")
        rotation = self.rotation @ other.rotation
        translation = self.scale * (self.rotation @ other.translation) + self.translation
        return Transform(rotation, translation, self.scale * other.scale)

    @property
    def rotation_angle_deg(self) -> float:
        """Angle of the rotation in degrees: signed in 2-D, in [0, 180] in 3-D and above."""
        r = self.rotation
        if self.dimension == 2:
            return math.degrees(math.atan2(r[1, 0], r[0, 0]))
        if self.dimension == 3:
            skew = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
            # atan2 of sin and cos stays accurate near 0 and 180 degrees, unlike acos of the trace.
            return math.degrees(math.atan2(0.5 * float(np.linalg.norm(skew)), 0.5 * (float(np.trace(r)) - 1.0)))
        # N-D: the angle of the largest plane rotation, from the eigenvalues e^{+-i theta}.
        angles = np.abs(np.angle(np.linalg.eigvals(r)))
        return math.degrees(float(angles.max()))

    @property
    def rotation_axis(self) -> FloatArray | None:
        """Unit axis of a 3-D rotation (None in other dimensions or for the identity)."""
        if self.dimension != 3:
            return None
        r = self.rotation
        skew = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
        norm = float(np.linalg.norm(skew))
        if norm > 1e-6:
            return skew / norm
        if float(np.trace(r)) > 3.0 - 1e-9:
            return None
        # Near 180 degrees the skew part vanishes; R + I = 2 a a^T gives the axis.
        sym = 0.5 * (r + np.eye(3))
        column = sym[:, int(np.argmax(np.diag(sym)))]
        return column / float(np.linalg.norm(column))


def rotation_difference_deg(a: Transform, b: Transform) -> float:
    """Angle of the rotation that takes ``b``'s rotation to ``a``'s, in degrees (unsigned)."""
    delta = Transform(a.rotation @ b.rotation.T, np.zeros(a.dimension))
    return abs(delta.rotation_angle_deg)
