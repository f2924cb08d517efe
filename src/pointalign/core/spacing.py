"""The spacing of a cloud: the median distance from a point to its nearest DISTINCT neighbour.

Its own module because it needs the k-d tree (core.nearest), which itself needs ``sampling.extent``.
Merged and exported scans often store points twice (PCL's NDT room scans store every point twice), or nearly
so (a copy jittered by rounding): the nearest neighbour of such a point is its copy, at 0 or 1e-9, and a
spacing of 0 made an automatic voxel of 0. Neighbours closer than ``DISTINCT`` of the cloud's diagonal are
the same point: no scan is that dense (a surface sampled at 1e-6 of its extent holds 1e12 points).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .nearest import NearestTree
from .sampling import bounding_diagonal
from .transform import FloatArray

_SPACING_SAMPLE = 20_000
DISTINCT = 1e-6  # points nearer than this fraction of the diagonal are copies of one point
_NEIGHBOURS = (8, 64)  # neighbours searched per probe: a few copies first, many copies if most probes saw only copies


def median_spacing(points: FloatArray, sample: int = _SPACING_SAMPLE, tree: Any = None) -> float:
    """Median distance from a point to its nearest distinct neighbour (farther than ``DISTINCT`` of the
    diagonal), on a strided sample of at most ``sample`` points (neighbours are searched among all points).
    Probes whose searched neighbours are all copies are left out; 0 when every probe is (all points one)."""
    if points.shape[0] < 2:
        return 0.0
    if tree is None:
        tree = NearestTree(points)
    same = DISTINCT * bounding_diagonal(points)
    probe = points[:: max(1, points.shape[0] // sample)]
    # Most probes have no copy: their nearest distinct neighbour is the second point of a 2-nearest search
    # (itself first), a third of the 9-nearest search's CPU. Only the others are searched wider, so every
    # probe's distance is the one the wider search alone gives (the same median).
    spacing = np.full(probe.shape[0], np.inf)
    first_two = tree.neighbourhoods(probe, 2, None)[0]
    beyond = first_two > same
    plain = beyond[:, -1] if first_two.shape[1] else np.zeros(probe.shape[0], dtype=bool)
    spacing[plain] = first_two[plain, np.argmax(beyond[plain], axis=1)]
    rest = np.flatnonzero(~plain)
    for k in _NEIGHBOURS:
        if rest.size:
            distances, _ = tree.neighbourhoods(probe[rest], k + 1, None)
            beyond = distances > same  # sorted: the first True is the nearest distinct neighbour
            seen = beyond.any(axis=1)
            spacing[rest[seen]] = distances[seen, np.argmax(beyond[seen], axis=1)]
            wide = distances.shape[1] < k + 1
            rest = rest[~seen]
        else:
            wide = False
        found = np.isfinite(spacing)
        if found.mean() >= 0.5 or k == _NEIGHBOURS[-1] or wide:
            break
    if not found.any():
        return 0.0
    return float(np.median(spacing[found]))
