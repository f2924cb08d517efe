"""Is the geometry good enough to fix the transform? A unitless verdict from singular values."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import DegenerateError
from ..geometry.moments import Moments

# Below this ratio of the (d-1)-th to the largest singular value a set is called collinear (in 3-D;
# "lies in fewer than d-1 dimensions" in general). The second moments are formed from a Gram
# matrix, so ratios resolve to about sqrt(eps) = 1.5e-8; 1e-6 leaves a margin above that floor.
RANK_RATIO_MIN = 1e-6
# A set whose RMS spread is below this many float64 ulps of its coordinates is one point repeated.
_COINCIDENT_ULPS = 64.0


@dataclass(frozen=True)
class Conditioning:
    """Singular values of the centred, weighted source and target sets, and the weaker set's ratio.

    ``ratio`` is ``s[d-2] / s[0]`` (the second-largest over the largest in 3-D), the smaller of the
    two sets; it is unitless, so km, m and um give the same verdict. 1 in 2-D unless coincident.
    """

    source_singular_values: tuple[float, ...]
    target_singular_values: tuple[float, ...]
    ratio: float

    def to_dict(self) -> dict[str, object]:
        return {
            "source_singular_values": list(self.source_singular_values),
            "target_singular_values": list(self.target_singular_values),
            "ratio": self.ratio,
        }


def _singular_values(cov: np.ndarray, weight_sum: float) -> np.ndarray:
    eig = np.linalg.eigvalsh(cov * weight_sum)[::-1]
    return np.sqrt(np.clip(eig, 0.0, None))


def _rank_ratio(s: np.ndarray) -> float:
    if s[0] <= 0:
        return 0.0
    return float(s[max(len(s) - 2, 0)] / s[0])


def measure(moments: Moments) -> Conditioning:
    sx = _singular_values(moments.cov_source, moments.weight_sum)
    sy = _singular_values(moments.cov_target, moments.weight_sum)
    return Conditioning(
        source_singular_values=tuple(float(v) for v in sx),
        target_singular_values=tuple(float(v) for v in sy),
        ratio=min(_rank_ratio(sx), _rank_ratio(sy)),
    )


def image_conditioning(source: np.ndarray, target: np.ndarray) -> Conditioning:
    """The singular values of two images' pixel positions weighted by intensity: how far the content
    spreads along its two main directions."""

    def values(image: np.ndarray) -> np.ndarray:
        rows, cols = np.indices(image.shape)
        w = image.ravel()
        total = float(w.sum())
        if total <= 0:
            return np.zeros(2)
        xy = np.column_stack([cols.ravel(), rows.ravel()]).astype(np.float64)
        centred = xy - (w @ xy) / total
        cov = (centred * w[:, None]).T @ centred / total
        return _singular_values(cov, total)

    sx, sy = values(source), values(target)
    return Conditioning(tuple(float(v) for v in sx), tuple(float(v) for v in sy), min(_rank_ratio(sx), _rank_ratio(sy)))


def minimal_pairs(model: str, dimension: int) -> int:
    """Pairs in a minimal sample: 1 for a translation, d for a rotation (3 in 3-D, 2 in 2-D), 2 for a
    rotation about the up axis (yaw, yaw-similarity, planar)."""
    if model in ("yaw", "yaw-similarity", "planar"):
        return 2
    return 1 if model == "translation" else max(dimension, 2)


def require_well_posed(model: str, moments: Moments, conditioning: Conditioning) -> None:
    """Raise DegenerateError when the points cannot determine a ``model`` transform."""
    d = len(conditioning.source_singular_values)
    needed = minimal_pairs(model, d)
    if moments.count < needed:
        what = "pair" if needed == 1 else "pairs"
        raise DegenerateError(
            f"too few points: a {d}-D {model} transform needs at least {needed} {what}, got {moments.count}"
        )
    if model == "translation":
        return
    spread_floor = _COINCIDENT_ULPS * np.finfo(float).eps * moments.magnitude * np.sqrt(moments.weight_sum)
    for name, s in (("source", conditioning.source_singular_values), ("target", conditioning.target_singular_values)):
        if s[0] <= spread_floor:
            raise DegenerateError(f"coincident points: every {name} point is at the same place")
        ratio = _rank_ratio(np.asarray(s))
        if d >= 3 and ratio < RANK_RATIO_MIN:
            shape = "collinear" if d == 3 else f"in fewer than {d - 1} dimensions"
            raise DegenerateError(
                f"{shape} points: the {name} set has conditioning ratio {ratio:.3g} (< {RANK_RATIO_MIN:g}), "
                "so the rotation about its line is undetermined"
            )
