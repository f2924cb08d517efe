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
    for k in _NEIGHBOURS:
        distances, _ = tree.neighbourhoods(probe, k + 1, None)
        beyond = distances > same  # sorted: the first True is the nearest distinct neighbour
        found = beyond.any(axis=1)
        if found.mean() >= 0.5 or k == _NEIGHBOURS[-1] or distances.shape[1] < k + 1:
            break
    if not found.any():
        return 0.0
    first = np.argmax(beyond[found], axis=1)
    return float(np.median(distances[found][np.arange(first.shape[0]), first]))


_SURFACE_NEIGHBOURS = 8
_CELL_SAMPLE = 200_000  # the probes' cells are found on at most about this many (strided) points


def _one_per_cell(points: FloatArray, cell: float) -> FloatArray:
    """The first point (in order) of each occupied cell of a ``cell``-wide grid."""
    cells = np.floor((points - points.min(axis=0)) / cell).astype(np.int64)
    size = cells.max(axis=0) + 1
    if float(np.prod(size.astype(float))) >= 2.0**62:  # too many cells for one integer key
        first = np.unique(cells, axis=0, return_index=True)[1]
    else:  # the cells' row-major key, as np.ravel_multi_index: one sort of N integers
        keys = cells[:, 0].copy()
        for axis in range(1, cells.shape[1]):
            keys *= size[axis]
            keys += cells[:, axis]
        first = np.unique(keys, return_index=True)[1]
    return points[np.sort(first)]


def surface_spacing(points: FloatArray, cell: float, tree: Any = None, sample: int = _SPACING_SAMPLE) -> float:
    """The spacing of a surface's sampling as the surface sees it: the side of the area each point covers,
    from the disc holding its 8 nearest distinct neighbours (pi r_8^2 / 8, the k-nearest-neighbour density
    estimate of Loftsgaarden & Quesenberry 1965), the median over probes spread evenly over the occupied
    space (one point per occupied cell of ``cell``, at most ``sample`` of them).

    Unlike ``median_spacing`` (which probes points, so a LiDAR scan's dense near field and the tight step
    along its rings outvote everything else) this measures the sampling where the surface is: the probes weigh
    the sparse far rings as much as the dense near field, and eight neighbours reach past the step along a ring
    (on small_gicp's Velodyne scan 9x the median nearest spacing; on evenly sampled scans about 1x). 0 when no
    probe has 8 distinct neighbours."""
    if points.shape[0] <= _SURFACE_NEIGHBOURS or not cell > 0:
        return 0.0
    if tree is None:
        tree = NearestTree(points)
    probe = _one_per_cell(points[:: max(1, points.shape[0] // _CELL_SAMPLE)], cell)
    probe = probe[:: max(1, -(-probe.shape[0] // sample))]
    same = DISTINCT * bounding_diagonal(points)
    distances, _ = tree.neighbourhoods(probe, _SURFACE_NEIGHBOURS * 2 + 1, None)
    distinct = np.where(distances > same, distances, np.inf)
    distinct.sort(axis=1)  # copies (inf) last: the 8th column is the 8th distinct neighbour
    reach = distinct[:, _SURFACE_NEIGHBOURS - 1]
    reach = reach[np.isfinite(reach)]
    if reach.size == 0:
        return 0.0
    return float(np.median(reach) * np.sqrt(np.pi / _SURFACE_NEIGHBOURS))
