"""What the two-cloud pipeline computes of one cloud alone, computed once per scan for ``register``.

``align A B`` shifts each cloud into a local frame (a point near its centroid at the origin), measures the
target's point spacing and automatic voxel, downsamples both clouds onto a voxel grid, estimates the grids'
normals and their FPFH descriptors. Of a pair, none of this depends on the other cloud once the voxel is
fixed: ``register`` fixes one voxel for the whole set (the reference scan's), prepares every scan once
(``prepare_scan``) and gives each pair's registration ``PreparedPair``, whose grids answer from the two
scans' caches. Ten scans and 45 pairs: ten feature computations instead of ninety. What a pair computes
itself (matches, RANSAC, ICP, the verification of each pose) is untouched.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...clouds.voxels import Grids, automatic_voxel


@dataclass(frozen=True)
class ScanFeatures:
    """One scan in its local frame (``points - origin``, as pipeline/clouds/registration.py makes it) and its grid."""

    origin: np.ndarray
    local: np.ndarray
    spacing: float  # median point spacing
    auto_voxel: float  # the scan's own automatic voxel (as a target of align)
    voxel: float  # the registration's voxel (common to the set)
    down: np.ndarray  # grid centroids at ``voxel``
    cell: np.ndarray  # each point's centroid
    normals: np.ndarray | None  # of the centroids (None: the grid left too few cells for the features)
    fpfh: np.ndarray | None
    engine: str  # the FPFH engine ("numpy" or "open3d")
    # What the scan's edges compute of it as a target and can share (edge_icp.py: its tree, its normals).
    shared: dict[Any, Any] = field(default_factory=dict, compare=False, repr=False)


def scan_geometry(points: np.ndarray) -> tuple[float, float]:
    """(automatic voxel, spacing) of a scan as the target of ``align``: in its local frame, as there."""
    from ....core.registration.nearest import NearestTree
    from ...clouds.registration import _reference

    local = points - _reference(points)
    return automatic_voxel(local, NearestTree(local))


def pair_voxel(voxel: float, target: ScanFeatures) -> float:
    """A pair's voxel: the set's, unless it is finer than the target's point spacing (a sparser scan than
    the reference: its grid would have no neighbours), then the target's own automatic voxel, as ``align``."""
    return voxel if voxel >= target.spacing else target.auto_voxel


def prepare_scan(
    points: np.ndarray, voxel: float, engine: str, geometry: tuple[float, float] | None = None
) -> ScanFeatures:
    """The scan's local frame, spacing, automatic voxel (``geometry``: as ``scan_geometry`` gave them),
    grid at ``voxel``, normals and FPFH, each computed by the same functions, in the same order, as
    pipeline/clouds/registration.py and global_registration.py do."""
    from ...clouds.global_registration import MIN_FEATURE_POINTS, _features
    from ...clouds.registration import _reference

    origin = _reference(points)
    local = points - origin
    auto_voxel, spacing = geometry if geometry is not None else scan_geometry(points)
    grids = Grids(local, local, spacing, features=engine == "numpy")
    down, cell = grids.get("target", voxel)
    normals = features = None
    if down.shape[0] >= MIN_FEATURE_POINTS and voxel >= spacing:  # else the pair's own checks say why
        down, features = _features(grids, "target", voxel, engine)
        normals = grids.normals("target", voxel)
    return ScanFeatures(origin, local, spacing, auto_voxel, voxel, down, cell, normals, features, engine)


class _PreparedGrids(Grids):
    """The pair's grids: at the set's voxel, each cloud's grid, normals and FPFH come from its scan."""

    def __init__(self, source: ScanFeatures, target: ScanFeatures, matches: Any = None) -> None:
        super().__init__(source.local, target.local, target.spacing, features=target.engine == "numpy")
        self.scans = {"source": source, "target": target}
        self.matches = matches

    def _scan(self, cloud: str, voxel: float) -> ScanFeatures | None:
        scan = self.scans[cloud]
        return scan if voxel == scan.voxel else None

    def get(self, cloud: str, voxel: float) -> tuple[np.ndarray, np.ndarray]:
        scan = self._scan(cloud, voxel)
        return (scan.down, scan.cell) if scan is not None else super().get(cloud, voxel)

    def normals(self, cloud: str, voxel: float) -> np.ndarray:
        scan = self._scan(cloud, voxel)
        if scan is not None and scan.normals is not None:
            return scan.normals
        return super().normals(cloud, voxel)

    def known_features(self, cloud: str, voxel: float, engine: str) -> tuple[np.ndarray, np.ndarray] | None:
        """(centroids, FPFH) of ``cloud`` at ``voxel`` when its scan has them (global_registration asks)."""
        scan = self._scan(cloud, voxel)
        if scan is None or scan.fpfh is None or scan.engine != engine:
            return None
        return scan.down, scan.fpfh

    def known_matches(self, source_features: np.ndarray, target_features: np.ndarray) -> Any:
        """(forward, mutual) descriptor matches of the two scans' own FPFH, when register has them."""
        if source_features is self.scans["source"].fpfh and target_features is self.scans["target"].fpfh:
            return self.matches
        return None


@dataclass(frozen=True)
class PreparedPair:
    """What pipeline/clouds/registration.py's ``register(..., prepared=)`` takes instead of computing it."""

    source: ScanFeatures
    target: ScanFeatures
    matches: Any = None  # core.registration.features.descriptor_matches of their FPFH, when already computed
    # The symmetry's turned rivals of the final pose (pipeline/verify/symmetry.py); False for a pair started
    # from the pose the verified edges around it predict, which is kept only where its ICP stays at it.
    turned_rivals: bool = True

    @property
    def origins(self) -> tuple[np.ndarray, np.ndarray]:
        return self.source.origin, self.target.origin

    @property
    def local(self) -> tuple[np.ndarray, np.ndarray]:
        return self.source.local, self.target.local

    @property
    def target_geometry(self) -> tuple[float, float]:
        return self.target.auto_voxel, self.target.spacing

    def target_tree(self) -> Any:
        from ....core.registration.nearest import NearestTree

        return NearestTree(self.target.local)

    def grids(self) -> Grids:
        return _PreparedGrids(self.source, self.target, self.matches)
