"""The voxel of a registration (chosen from the target's cell count) and the clouds' voxel grids."""

from __future__ import annotations

from typing import Any

import numpy as np

from ...core.geometry.cells import OccupiedCells
from ...core.geometry.sampling import bounding_diagonal, voxel_downsample
from ...core.geometry.spacing import median_spacing
from ...core.registration.features import Neighbourhood, estimate_normals, narrower, neighbourhoods
from ...core.registration.nearest import NearestTree

TARGET_CELLS = 2500  # automatic voxel: about this many occupied cells in the downsampled target
_VOXEL_SAMPLE = 200_000  # at most about this many points count the cells of a candidate voxel
MOST_CELLS = 4 * TARGET_CELLS  # the relief bound never leaves more cells than this: the features' cost stays bounded
_RELIEF_SAMPLE = 50_000  # at most about this many (strided) points measure the cloud's thinnest extent


def automatic_voxel(cloud: np.ndarray, tree: NearestTree | None = None) -> tuple[float, float]:
    """(voxel, spacing): the voxel that leaves about ``TARGET_CELLS`` occupied cells of ``cloud``
    (a bisection on the cell count, which follows the surface's area whatever its shape: an object
    of 0.2 m, a street of 70 m), never finer than 2.5 point spacings, and never coarser than
    the cloud's thinnest extent (``relief_bound``)."""
    spacing = median_spacing(cloud, tree=tree)
    diagonal = bounding_diagonal(cloud)
    low, high = max(2.5 * spacing, diagonal * 1e-4), diagonal / 10.0
    if cloud.shape[0] <= TARGET_CELLS or low >= high:
        return max(low, min(high, diagonal / 60.0)), spacing
    # Cells are counted on a strided sample: at ~2500 cells each holds hundreds of points of a big scan,
    # so a sample of 200k occupies the same cells, and the seven counts cost 0.15 s instead of 1 s at 1M.
    # Only the count is needed: core.geometry.cells counts the cells voxel_downsample would make (0.04 s, not
    # 0.1, at 1M).
    sample = OccupiedCells(cloud[:: max(1, cloud.shape[0] // _VOXEL_SAMPLE)])
    floor = low
    for _ in range(7):  # geometric bisection: cells fall as the voxel grows; 7 halvings of the log range
        middle = float(np.sqrt(low * high))
        cells = sample.count(middle)
        low, high = (middle, high) if cells > TARGET_CELLS else (low, middle)
    voxel = float(np.sqrt(low * high))
    return max(floor, relief_bound(cloud, voxel, sample)), spacing


def relief_bound(cloud: np.ndarray, voxel: float, sample: OccupiedCells) -> float:
    """``voxel``, or the cloud's thinnest extent when that is finer: the standard deviation along its smallest
    principal axis (a strided sample's covariance).

    A cell count alone ties the voxel to the cloud's area: an airborne tile of 500 m at 1 m gets 11 m, wider than
    the spread of its whole relief (terrain, buildings, trees: 6.6-7 m), so the grid is one sheet of cells and the
    features, which describe the surface across 2 and 5 voxels, see no structure. A voxel no wider than the
    thinnest extent keeps at least one cell per standard deviation of it. It depends on the scene, not on the
    sampling: a densified or very dense scan keeps its voxel (a bound from the point spacing would shrink the
    voxel of every dense scan, its features' cost and its last ICP distance with it). Every real scan of
    ../shared/realdata has its thinnest extent 1.24-7.5 voxels wide (the office keypoints 1.24, the Velodyne
    scans 1.8), so its voxel is unchanged (docs/align.md). The finer voxel never leaves more than ``MOST_CELLS``
    cells (a bisection between the two), so the features' cost stays bounded on very large tiles."""
    probe = cloud[:: max(1, cloud.shape[0] // _RELIEF_SAMPLE)]
    if probe.shape[0] < 4:
        return voxel
    thinnest = float(np.sqrt(max(np.linalg.eigvalsh(np.cov(probe.T))[0], 0.0)))
    if not thinnest > 0 or thinnest >= voxel:
        return voxel
    if sample.count(thinnest) <= MOST_CELLS:
        return thinnest
    low, high = thinnest, voxel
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
        # the spacing a right pose's residuals see (core.geometry.spacing.residual_spacing; the registration sets it)
        self.residual_spacing = spacing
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
