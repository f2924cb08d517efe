"""``info`` on a trajectory file: format, poses, time span and rate, path length, bounds."""

from __future__ import annotations

from typing import Any

import numpy as np


def describe_trajectory(path: str, nan: str = "error") -> dict[str, Any] | None:
    """The ``info`` dictionary of a trajectory file, or None when the file is not sniffed as one."""
    from ...io.trajectories.formats import read_trajectory, sniff_trajectory

    fmt = sniff_trajectory(path)
    if fmt is None:
        return None
    trajectory = read_trajectory(path, fmt, None, nan)
    p = trajectory.positions
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    document: dict[str, Any] = {
        "path": path,
        "kind": "trajectory",
        "format": fmt,
        "poses": trajectory.count,
        "bounds": {"min": p.min(axis=0).tolist(), "max": p.max(axis=0).tolist()},
        "path_length": float(steps.sum()),
    }
    t = trajectory.timestamps
    if t is not None:
        span = float(t.max() - t.min())
        document["time"] = {
            "start": float(t.min()),
            "end": float(t.max()),
            "duration_s": span,
            "rate_hz": (trajectory.count - 1) / span if span > 0 else None,
            "sorted": bool(np.all(np.diff(t) >= 0)),
        }
    if trajectory.extra_names:
        document["extra_columns"] = list(trajectory.extra_names)
    document["dropped_rows"] = trajectory.dropped
    document["sha256"] = trajectory.info.sha256
    return document
