"""The ``info`` use case: what a file holds (pairs or a cloud), its size, bounds, spacing, attributes."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..core.geometry.spacing import median_spacing
from ..errors import InputError, NotPairsLayoutError
from ..io.clouds.formats import read_cloud
from ..io.files import extension
from ..io.image import is_image, read_image
from ..io.pairs.correspondences import read_pairs


def _bounds(points: np.ndarray) -> dict[str, list[float]]:
    return {"min": points.min(axis=0).tolist(), "max": points.max(axis=0).tolist()}


def _spacing(points: np.ndarray) -> float | None:
    return median_spacing(points) if points.shape[0] >= 2 else None


def _attributes(cloud: Any) -> list[dict[str, Any]]:
    out = []
    for name, values in cloud.attributes.items():
        entry: dict[str, Any] = {"name": name, "dtype": str(values.dtype)}
        if values.ndim == 2:
            entry["count"] = int(values.shape[1])
        out.append(entry)
    return out


def describe(path: str, nan: str = "error") -> dict[str, Any]:
    """A dictionary for ``info``: a correspondence file when it has pair columns, else a cloud."""
    from .trajectories.info import describe_trajectory

    trajectory = describe_trajectory(path, nan)  # TUM, KITTI, EuRoC: poses, not points
    if trajectory is not None:
        return trajectory
    if is_image(path):  # what --pairing phase registers: pixels, not points
        image = read_image(path)
        rows, columns = image.pixels.shape
        return {
            "path": path,
            "kind": "image",
            "format": image.info.format,
            "pixels": image.info.points,
            "width": int(columns),
            "height": int(rows),
            "intensity": {"min": float(image.pixels.min()), "max": float(image.pixels.max())},
            "sha256": image.info.sha256,
        }
    pairs_error: InputError | None = None
    if extension(path) in ("csv", "txt", "tsv", "npy"):
        try:
            pairs = read_pairs(path, nan=nan)
        except InputError as exc:
            pairs_error = exc
        else:
            return {
                "path": path,
                "kind": "pairs",
                "format": pairs.info.format,
                "points": pairs.info.points,
                "dimension": int(pairs.source.shape[1]),
                "bounds": {"source": _bounds(pairs.source), "target": _bounds(pairs.target)},
                "median_spacing": {"source": _spacing(pairs.source), "target": _spacing(pairs.target)},
                "attributes": [{"name": "weight"}] * (pairs.weights is not None)
                + [{"name": "id"}] * (pairs.ids is not None),
                "dropped_rows": pairs.dropped,
                "sha256": pairs.info.sha256,
            }
    try:
        cloud = read_cloud(path, nan)
    except InputError:
        # Not laid out as pairs: the file is a cloud, and the cloud's error says what is wrong with it.
        if pairs_error is not None and not isinstance(pairs_error, NotPairsLayoutError):
            raise pairs_error from None
        raise
    document = {
        "path": path,
        "kind": "cloud",
        "format": cloud.info.format,
        "points": cloud.count,
        "dimension": cloud.dimension,
        "bounds": _bounds(cloud.points),
        "median_spacing": _spacing(cloud.points),
        "attributes": _attributes(cloud),
        "dropped_rows": cloud.dropped,
        "sha256": cloud.info.sha256,
    }
    if cloud.faces is not None:
        document["faces"] = int(cloud.faces.shape[0])
    document.update(cloud.extras.get("info", {}))  # what only the format knows (an E57 file's scans)
    return document
