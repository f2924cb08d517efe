"""Two big clouds' float64 points, held as the float32 numbers they were read from while the registration runs.

The registration works on local copies of the clouds (each shifted near its centroid:
pipeline/clouds/registration.py), so during it the points as read are only kept for the result
(``AlignResult.source_points``, ``-o``, the report). A
cloud read from float32 coordinates (binary PLY and PCD, the usual scanner output) holds float64 numbers that
are all float32 numbers: kept as float32 they take half the bytes and come back as the very same float64 values.
Two 10M-point clouds: 229 MB less through the whole registration, where the peak of a run is.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ...io.clouds.cloud import Cloud

HELD_FROM = 1_000_000  # points: a smaller cloud keeps its float64 points (a few MB are not worth the copies)
_CHUNK = 1 << 18  # rows narrowed and compared at once: the temporaries stay a few MB


def float32_copy(points: np.ndarray) -> np.ndarray | None:
    """``points`` as float32 when every value is a float32 number (so the copy gives back the same float64
    values), else None."""
    if points.dtype != np.float64 or points.ndim != 2:
        return None
    narrow = np.empty(points.shape, dtype=np.float32)
    for start in range(0, points.shape[0], _CHUNK):
        block = points[start : start + _CHUNK]
        narrow[start : start + _CHUNK] = block
        if not np.array_equal(narrow[start : start + _CHUNK], block):
            return None
    return narrow


class HeldCloud:
    """One cloud during the registration: its points handed over once (``take``), then given back (``cloud``)."""

    def __init__(self, cloud: Cloud) -> None:
        self._narrow = float32_copy(cloud.points) if cloud.count >= HELD_FROM else None
        self._points: np.ndarray | None = cloud.points
        # held narrow, the cloud keeps everything but its points (its attributes are the same arrays; not a
        # view of the points either: a view would keep them)
        self._cloud = cloud if self._narrow is None else replace(cloud, points=np.empty((0, cloud.dimension)))

    @property
    def points(self) -> np.ndarray:
        assert self._points is not None, "the points were handed over"
        return self._points

    def take(self) -> np.ndarray:
        """The float64 points; held narrow, this holder lets go of them (the caller's reference is the last)."""
        points = self.points
        if self._narrow is not None:
            self._points = None
        return points

    def cloud(self) -> Cloud:
        """The cloud as read: the same float64 values."""
        if self._narrow is None:
            return self._cloud
        return replace(self._cloud, points=self._narrow.astype(np.float64))


class HeldPair:
    """The source and target clouds of a registration, taken out of the caller's hands."""

    def __init__(self, source: Cloud, target: Cloud) -> None:
        self.source, self.target = HeldCloud(source), HeldCloud(target)

    def clouds(self) -> tuple[Cloud, Cloud]:
        return self.source.cloud(), self.target.cloud()
