"""The spacing of a cloud: the median distance from a point to its nearest DISTINCT neighbour.

Its own module because it needs the k-d tree (core.registration.nearest), which itself needs ``sampling.extent``.
Merged and exported scans often store points twice (PCL's NDT room scans store every point twice), or nearly
so (a copy jittered by rounding): the nearest neighbour of such a point is its copy, at 0 or 1e-9, and a
spacing of 0 made an automatic voxel of 0. Neighbours closer than ``DISTINCT`` of the cloud's diagonal are
the same point: no scan is that dense (a surface sampled at 1e-6 of its extent holds 1e12 points).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..registration.nearest import NearestTree
from ..statistics.plain_order import median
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
    return median(spacing[found])


_ACROSS_SAMPLE = 2000  # probes of the spacing across lines
_ACROSS_NEIGHBOURS = 48  # neighbours searched for one off the line (beyond: the 48th's distance, a lower bound)
_OFF_LINE = float(np.cos(np.radians(45.0)))  # a neighbour more than 45 degrees off the line through the nearest
# A right pose's median residual over the spacing across lines (measured: 0.36-0.54 on the ring LiDAR pairs of
# ../shared/realdata at strides 1-4 and random halves, at their reference poses; docs/verification.md).
ACROSS_SHARE = 0.5


def across_spacing(points: FloatArray, tree: Any = None, sample: int = _ACROSS_SAMPLE) -> float:
    """Median distance from a point to its nearest distinct neighbour lying more than 45 degrees off the line
    through its nearest one: the gap between the lines of a sampling made of lines (LiDAR rings, profiles).

    A ring LiDAR is dense along a ring (the median spacing) and sparse across rings; the nearest neighbours
    all lie on the point's own ring, and the first one off that line is on the next ring. An even sampling
    (a scanner's grid, random points) has one within 1.3-1.9 median spacings. Probes with no such neighbour
    among their ``_ACROSS_NEIGHBOURS`` count at their farthest one (a lower bound)."""
    if points.shape[0] < 3:
        return 0.0
    if tree is None:
        tree = NearestTree(points)
    probe = points[:: max(1, points.shape[0] // sample)]
    distances, index = tree.neighbourhoods(probe, _ACROSS_NEIGHBOURS + 1, None)
    distinct = distances > DISTINCT * bounding_diagonal(points)
    seen = distinct.any(axis=1)
    if not seen.any():
        return 0.0
    distances, index, distinct, probe = distances[seen], index[seen], distinct[seen], probe[seen]
    rows = np.arange(distances.shape[0])
    offsets = points[index] - probe[:, None, :]
    lengths = np.linalg.norm(offsets, axis=2)
    units = offsets / np.where(lengths > 0, lengths, 1.0)[:, :, None]
    line = units[rows, np.argmax(distinct, axis=1)]  # the first distinct neighbour: the point's own line
    off = distinct & (np.abs(np.einsum("mkd,md->mk", units, line)) < _OFF_LINE)
    gap = np.where(off.any(axis=1), distances[rows, np.argmax(off, axis=1)], distances[:, -1])
    return median(gap)


def residual_spacing(points: FloatArray, tree: Any = None, spacing: float | None = None) -> float:
    """The spacing a right pose's residuals see on ``points`` (the target): the median spacing, or the share
    ``ACROSS_SHARE`` of the spacing across lines when that is wider (ring LiDAR: the residuals of a right pose
    follow the gap between rings, not the spacing along one). An even sampling keeps its median spacing:
    half its spacing across lines is 0.63-0.94 of it on every real scan of ../shared/realdata but the LiDAR
    ones (3.8). A 2-D cloud is a curve, its own line: the residuals of a right pose lie along it, within the
    median spacing (a 2-D laser scan has no neighbour off its line but across its gaps)."""
    if points.shape[1] != 3:
        return median_spacing(points, tree=tree) if spacing is None else spacing
    if tree is None:
        tree = NearestTree(points)
    if spacing is None:
        spacing = median_spacing(points, tree=tree)
    return max(spacing, ACROSS_SHARE * across_spacing(points, tree))
