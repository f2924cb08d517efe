"""The ``check`` use case: how well does SOURCE (moved by a known transform) lie on TARGET? No estimation."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from ..core.geometry.sampling import bounding_diagonal
from ..core.geometry.spacing import median_spacing, residual_spacing
from ..core.geometry.transform import Transform
from ..core.statistics.metrics import ResidualStats, residual_stats
from ..errors import InputError
from ..io.clouds.cloud import Cloud
from ..io.clouds.formats import read_cloud
from ..io.files import InputInfo
from ..io.transforms import read_transform_noted
from ..version import __version__
from .gates import Gate, GateLimits, evaluate_gates
from .options import Distance
from .result import SCHEMA, transform_block


@dataclass(frozen=True)
class CheckResult:
    transform: Transform
    residuals: np.ndarray  # per source point: distance to the nearest target point (or a mesh's surface)
    inlier_mask: np.ndarray
    inlier_distance: float
    stats: ResidualStats
    gates: tuple[Gate, ...]
    inputs: tuple[InputInfo, ...]
    timing: dict[str, float]
    source_cloud: Cloud | None = None
    target_cloud: Cloud | None = None
    warnings: tuple[str, ...] = ()  # a --transform projected onto the nearest rotation, say
    verification: Any = None  # pipeline.verify.verification.Verification of the transform on the data
    measured_to: str = "points"  # "surface": to a mesh's triangles; "points": to the nearest target point

    @property
    def status(self) -> str:
        if not all(g.passed for g in self.gates):
            return "gate_failed"
        if self.verification is not None and not self.verification.confident:
            return "unverified"  # no gate failed, but the data do not support the transform
        return "ok"

    def to_dict(self) -> dict[str, Any]:
        t = self.transform
        total = int(self.inlier_mask.shape[0])
        count = int(np.count_nonzero(self.inlier_mask))
        document = {
            "schema": SCHEMA,
            "version": __version__,
            "status": self.status,
            "command": "check",
            "model": None,
            "dimension": t.dimension,
            "pairing": "nearest",
            "transform": transform_block(t),
            "residuals": self.stats.to_dict(),
            "inliers": {
                "count": count,
                "total": total,
                "ratio": count / total if total else None,
                "threshold": self.inlier_distance,
            },
            "conditioning": None,
            "ransac": None,
            "icp": None,
            "verification": None if self.verification is None else self.verification.to_dict(),
            "measured_to": self.measured_to,
            "gates": [g.to_dict() for g in self.gates],
            "inputs": [i.to_dict() for i in self.inputs],
            "timing_s": dict(self.timing),
        }
        if self.warnings:
            document["warnings"] = list(self.warnings)
        return document


def check(
    source: str,
    target: str,
    transform: str | None = None,
    inlier_distance: Distance | None = None,
    limits: GateLimits | None = None,
    nan: str = "error",
    source_viewpoint: str | None = None,
    target_viewpoint: str | None = None,
) -> CheckResult:
    """Nearest-neighbour residuals of ``source`` (moved by ``transform``, else as it is) on ``target``.

    The inlier distance defaults to three times the target's median point spacing; residual statistics
    are over the inliers, fitness (the inlier ratio) over all source points, as Open3D's evaluation.
    The viewpoints (``"X,Y,Z"``, each in its cloud's frame; default: a PCD's VIEWPOINT) feed the
    verification's free-space signal.
    """
    from .options import parse_viewpoint

    parse_viewpoint(source_viewpoint, "--source-viewpoint")  # refused before any work is done
    parse_viewpoint(target_viewpoint, "--target-viewpoint")
    started = time.perf_counter()
    with threadpool_limits(limits=1, user_api="blas"):
        src, dst = read_cloud(source, nan), read_cloud(target, nan)
        t, note = read_transform_noted(transform) if transform else (Transform.identity(src.dimension), None)
        if src.dimension != dst.dimension or t.dimension != src.dimension:
            named = f", {transform} is {t.dimension}-D" if transform else ""
            raise InputError(f"dimensions differ: {source} is {src.dimension}-D, {target} is {dst.dimension}-D{named}")
        read_done = time.perf_counter()
        diagonal = bounding_diagonal(dst.points)

        from ..core.registration.nearest import NearestTree, nearest_distances

        tree = NearestTree(dst.points)  # one tree: the default inlier distance and the residuals
        distance = inlier_distance.resolve(diagonal) if inlier_distance else 3.0 * median_spacing(dst.points, tree=tree)
        on_surface = dst.faces is not None and dst.dimension == 3 and dst.faces.shape[0] > 0
        if on_surface:  # a mesh: to its triangles (cloud-to-mesh, as CloudCompare's C2M), not its vertices
            residuals = surface_distances(dst.points, dst.faces, t.apply(src.points))
        else:
            residuals = nearest_distances(tree, t.apply(src.points), distance)
        inliers = residuals <= distance
        stats = residual_stats(residuals[inliers])
        views = (source_viewpoint, target_viewpoint)
        verification = _verification(src, dst, t, tree, distance, residuals, views, inlier_distance is None)
    gates = evaluate_gates(limits or GateLimits(), stats, inliers, diagonal, t)
    timing = {
        "read": read_done - started,
        "estimate": time.perf_counter() - read_done,
        "total": time.perf_counter() - started,
    }
    from ..io.clouds.survey_formats.las_crs import different_crs_warning

    notes = tuple(n for n in (note, different_crs_warning((src.info, dst.info))) if n)
    return CheckResult(
        t,
        residuals,
        inliers,
        distance,
        stats,
        gates,
        (src.info, dst.info),
        timing,
        src,
        dst,
        notes,
        verification,
        "surface" if on_surface else "points",
    )


def surface_distances(vertices: np.ndarray, faces: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """Each query's distance to the nearest point of the triangles (Open3D's RaycastingScene, exact). Both
    sides are shifted by the vertices' centre first: the scene works in float32, and UTM-sized coordinates
    would lose their centimetres."""
    import open3d as o3d

    centre = vertices.mean(axis=0)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.ascontiguousarray(vertices - centre, dtype=np.float32)),
        o3d.core.Tensor(np.ascontiguousarray(faces, dtype=np.uint32)),
    )
    found = scene.compute_distance(o3d.core.Tensor(np.ascontiguousarray(queries - centre, dtype=np.float32)))
    return found.numpy().astype(np.float64)


def _verification(
    src: Cloud,
    dst: Cloud,
    t: Transform,
    tree: Any,
    distance: float,
    residuals: np.ndarray,
    views: tuple[str | None, str | None] = (None, None),
    default_distance: bool = True,
) -> Any:
    """The registration's verification, on the given transform: does the data support it? Without an
    --inlier-distance it judges at the distance registration's last ICP level uses, max(3 spacings,
    half a voxel): on scans of uneven density (LiDAR rings) 3 median spacings is the densest part's noise."""
    from ..core.registration.nearest import nearest_distances
    from ..io.clouds.viewpoints import pcd_viewpoint
    from .clouds.voxels import automatic_voxel
    from .options import parse_viewpoint
    from .verify.verification import Evidence, verify

    if dst.count < 2 or src.count < 2:
        return None
    voxel, spacing = automatic_voxel(dst.points, tree)
    spacing = residual_spacing(dst.points, tree, spacing)  # the spacing a right pose's residuals see
    evidence = Evidence(
        source_viewpoint=parse_viewpoint(views[0] or pcd_viewpoint(src.info.path), "--source-viewpoint"),
        target_viewpoint=parse_viewpoint(views[1] or pcd_viewpoint(dst.info.path), "--target-viewpoint"),
    )
    if default_distance and max(0.5 * voxel, 3.0 * spacing) > distance:
        distance = max(0.5 * voxel, 3.0 * spacing)
        residuals = nearest_distances(tree, t.apply(src.points), distance)
    # a given pose, not an optimum of the fit: its normal offset is measured, not judged (verification.verify)
    return verify(
        src.points, dst.points, t, tree, distance, voxel, evidence, residuals, spacing=spacing, at_optimum=False
    )
