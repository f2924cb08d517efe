"""The spacing of a cloud: the median distance from a point to its nearest neighbour.

Its own module because it needs the k-d tree (core.nearest), which itself needs ``sampling.extent``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .nearest import NearestTree
from .transform import FloatArray

_SPACING_SAMPLE = 20_000


def median_spacing(points: FloatArray, sample: int = _SPACING_SAMPLE, tree: Any = None) -> float:
    """Median distance from a point to its nearest neighbour, on a strided sample of at most
    ``sample`` points (the neighbours are searched among all points)."""
    if points.shape[0] < 2:
        return 0.0
    if tree is None:
        tree = NearestTree(points)
    probe = points[:: max(1, points.shape[0] // sample)]
    distances, _ = tree.neighbourhoods(probe, 2, None)
    return float(np.median(distances[:, 1]))
