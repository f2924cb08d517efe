"""The voxel of a registration (chosen from the target's cell count) and the clouds' voxel grids."""

from __future__ import annotations

from typing import Any

import numpy as np

from ...core.cells import OccupiedCells
from ...core.features import Neighbourhood, estimate_normals, narrower, neighbourhoods
from ...core.nearest import NearestTree
from ...core.sampling import bounding_diagonal, voxel_downsample
from ...core.spacing import median_spacing, surface_spacing

TARGET_CELLS = 2500  # automatic voxel: about this many occupied cells in the downsampled target
_VOXEL_SAMPLE = 200_000  # at most about this many points count the cells of a candidate voxel
SURFACE_SPACINGS = 6.0  # the automatic voxel is at most this many surface spacings (core.spacing.surface_spacing)
MOST_CELLS = 4 * TARGET_CELLS  # ... unless that leaves more cells than this: the features' cost stays bounded
_SURFACE_PROBES = 5000  # the surface spacing's probes: within 1 % of 20k on the bunny, the LiDAR, the tile


def automatic_voxel(cloud: np.ndarray, tree: NearestTree | None = None) -> tuple[float, float]:
    """(voxel, spacing): the voxel that leaves about ``TARGET_CELLS`` occupied cells of ``cloud``
    (a bisection on the cell count, which follows the surface's area whatever its shape: an object
    of 0.2 m, a street of 70 m), never finer than 2.5 point spacings, and never coarser than
    ``SURFACE_SPACINGS`` surface spacings (``spacing_bound``)."""
    spacing = median_spacing(cloud, tree=tree)
    diagonal = bounding_diagonal(cloud)
    low, high = max(2.5 * spacing, diagonal * 1e-4), diagonal / 10.0
    if cloud.shape[0] <= TARGET_CELLS or low >= high:
        return max(low, min(high, diagonal / 60.0)), spacing
    # Cells are counted on a strided sample: at ~2500 cells each holds hundreds of points of a big scan,
    # so a sample of 200k occupies the same cells, and the seven counts cost 0.15 s instead of 1 s at 1M.
    # Only the count is needed: core.cells counts the cells voxel_downsample would make (0.04 s, not 0.1, at 1M).
    sample = OccupiedCells(cloud[:: max(1, cloud.shape[0] // _VOXEL_SAMPLE)])
    floor = low
    for _ in range(7):  # geometric bisection: cells fall as the voxel grows; 7 halvings of the log range
        middle = float(np.sqrt(low * high))
        cells = sample.count(middle)
        low, high = (middle, high) if cells > TARGET_CELLS else (low, middle)
    voxel = float(np.sqrt(low * high))
    return max(floor, spacing_bound(cloud, voxel, sample, tree)), spacing


def spacing_bound(cloud: np.ndarray, voxel: float, sample: OccupiedCells, tree: NearestTree | None) -> float:
    """``voxel``, or ``SURFACE_SPACINGS`` surface spacings when that is finer: the scale comes from the points.

    A cell count alone ties the voxel to the cloud's extent: an evenly sampled surface of N points at spacing s
    gets about s sqrt(N / 2500), so a 500 m airborne tile at 1 m gets 10-13 m and its buildings and trees, the
    structure the features must see, vanish inside the cells. Every real scan in ../shared/realdata (object
    scans, streets, rooms, Velodyne rings, keypoints) lands at 1.5-5.3 surface spacings with 2500 cells, so the
    bound changes none of them (docs/align.md has the table). The surface spacing is measured with probes one per
    cell of half the voxel (evenly over the occupied space, not over the points). The finer voxel never leaves
    more than ``MOST_CELLS`` cells (a bisection between the two), so the features' cost stays bounded on big tiles."""
    surface = surface_spacing(cloud, 0.5 * voxel, tree=tree, sample=_SURFACE_PROBES)
    bound = SURFACE_SPACINGS * surface
    if not bound > 0 or bound >= voxel:
        return voxel
    if sample.count(bound) <= MOST_CELLS:
        return bound
    low, high = bound, voxel
    for _ in range(7):
        middle = float(np.sqrt(low * high))
        low, high = (middle, high) if sample.count(middle) > MOST_CELLS else (low, middle)
    return float(np.sqrt(low * high))


NORMALS = (2.0, 30)  # normals: neighbours within 2 voxels, at most 30 (Open3D's tutorial pipeline)
FEATURES = (5.0, 100)  # FPFH: within 5 voxels, at most 100


class Grids:
    """Voxel grids of the source and the target, each made once, and their normals: the features and the
    coarse ICP use the same grid (0.25 s saved on two 1M-point clouds) and the target grid's normals.
    With ``features`` (numpy FPFH will run on the grids) one neighbourhood search per grid serves both the
    normals and the FPFH; without, the normals search only their own, smaller neighbourhoods."""

    def __init__(self, source: np.ndarray, target: np.ndarray, spacing: float, features: bool = False) -> None:
        self.clouds = {"source": source, "target": target}
        self.spacing = spacing  # the target's median point spacing
        self.features = features
        self._made: dict[tuple[str, float], tuple[np.ndarray, np.ndarray | None]] = {}
        self._normals: dict[tuple[str, float], np.ndarray] = {}
        self._found: dict[tuple[str, float], Neighbourhood] = {}

    KEEPS_CELLS = ("target",)  # the clouds whose point-to-centroid index is kept (the fine ICP's finer target grid)

    def get(self, cloud: str, voxel: float) -> tuple[np.ndarray, Any]:
        """(centroids, index of each point's centroid) of ``cloud`` ('source' or 'target') at ``voxel``.

        Only the target's index is kept with its grid: the source's (10M points: 38 MB, at the peak of the
        run) is None here (typed Any: the target's is an array); sampling.voxel_downsample makes it again."""
        key = (cloud, voxel)
        if key not in self._made:
            centroids, cells = voxel_downsample(self.clouds[cloud], voxel)
            self._made[key] = (centroids, cells if cloud in self.KEEPS_CELLS else None)
        return self._made[key]

    def neighbourhood(self, cloud: str, voxel: float) -> Neighbourhood:
        """The FPFH's neighbourhoods (``FEATURES``) of the grid's centroids."""
        key = (cloud, voxel)
        if key not in self._found:
            self._found[key] = neighbourhoods(self.get(cloud, voxel)[0], FEATURES[0] * voxel, FEATURES[1])
        return self._found[key]

    def normals(self, cloud: str, voxel: float) -> np.ndarray:
        """Normals (``NORMALS``) of the grid's centroids, computed once."""
        key = (cloud, voxel)
        if key not in self._normals:
            radius, count = NORMALS[0] * voxel, NORMALS[1]
            down = self.get(cloud, voxel)[0]
            found = narrower(self.neighbourhood(cloud, voxel), radius, count) if self.features else None
            self._normals[key] = estimate_normals(down, radius, count, found=found)
        return self._normals[key]
