"""FPFH descriptors from Open3D's own ``compute_fpfh_feature`` (``--fpfh open3d``), for users who want
the reference implementation; the default is core.registration.features.fpfh, the same algorithm in numpy, which
spares the 1.2 s import of open3d."""

from __future__ import annotations

import numpy as np

from ...errors import MissingDependencyError


def open3d_fpfh(points: np.ndarray, normals: np.ndarray, radius: float, max_nn: int) -> np.ndarray:
    """(N, 33) descriptors of ``points`` with the given ``normals`` (Open3D's columns, as rows)."""
    try:
        import open3d as o3d
    except ImportError:
        raise MissingDependencyError("--fpfh open3d needs open3d: pip install open3d") from None
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    cloud.normals = o3d.utility.Vector3dVector(normals)
    search = o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=max_nn)
    return np.asarray(o3d.pipelines.registration.compute_fpfh_feature(cloud, search).data).T.copy()
