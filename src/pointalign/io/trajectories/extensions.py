"""The file extensions a trajectory may have: a cloud or mesh file (.ply, .las, ...) is never sniffed as one,
and ``align`` of two clouds does not import the trajectory reader to learn it."""

from __future__ import annotations

import os

TRAJECTORY_EXTENSIONS = frozenset({"", "txt", "csv", "tum", "kitti", "traj", "log", "pose", "poses"})


def may_be_trajectory(path: str) -> bool:
    """Whether the extension of ``path`` is one a trajectory file may have (its content decides)."""
    return os.path.splitext(path)[1].lower().lstrip(".") in TRAJECTORY_EXTENSIONS
