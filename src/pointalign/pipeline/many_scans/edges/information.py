"""The information matrix of a registered pair: how firmly its correspondences fix each of the six pose
parameters, the weight of its edge in the pose graph (used by the edges and by the edge ICP alike)."""

from __future__ import annotations

import numpy as np


def information_matrix(source: np.ndarray, target: np.ndarray, transform: np.ndarray, distance: float) -> np.ndarray:
    """The 6x6 information of a registration from its correspondences, as Open3D's
    ``get_information_matrix_from_point_clouds``: for every source point (moved) with a target point within
    ``distance``, G^T G with G = [-[p]x | I] at the target point p (rotation first, then translation)."""
    from scipy.spatial import cKDTree

    moved = source @ transform[:3, :3].T + transform[:3, 3]
    found, index = cKDTree(target).query(moved, k=1, distance_upper_bound=distance)
    p = target[index[np.isfinite(found)]]
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    zero, one = np.zeros_like(x), np.ones_like(x)
    rows = np.stack(
        [
            np.stack([zero, z, -y, one, zero, zero], axis=1),
            np.stack([-z, zero, x, zero, one, zero], axis=1),
            np.stack([y, -x, zero, zero, zero, one], axis=1),
        ],
        axis=1,
    ).reshape(-1, 6)
    return rows.T @ rows
