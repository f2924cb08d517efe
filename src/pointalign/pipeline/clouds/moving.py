"""Moving a cloud by a transform for output, without losing the precision its file held.

A float32 cloud in local coordinates (a scan around the origin, spacing ~1e-6 at 100 m) moved into UTM or ECEF
(4e6 m) would, written back as float32, be rounded to a quarter of a metre. The moved cloud keeps float32 only
while float32 holds the moved coordinates as finely as it held the input's; otherwise (or when asked with
``--precision double``) it is written in float64, and a note says so.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ...core.transform import Transform
from ...errors import InputError
from ...io.clouds.cloud import Cloud
from ...io.files import extension

PRECISIONS = ("auto", "double")
# Formats whose writers store the coordinates in the cloud's coordinate_dtype (the others write float64,
# full-precision text, or LAS integers at a scale chosen for the extent).
_TYPED_COORDINATES = ("ply", "pcd")
_SINGLE_PRECISION = ("stl", "glb", "gltf")  # mesh formats whose vertices are float32 by definition


@dataclass(frozen=True)
class Moved:
    cloud: Cloud
    notes: tuple[str, ...]  # coordinates widened to float64; a CRS that the move makes untrue, or drops


def _resolution(points: np.ndarray, dtype: np.dtype) -> float:
    """The spacing of ``dtype`` numbers at the cloud's largest coordinate: the finest step it can store there."""
    largest = float(np.max(np.abs(points))) if points.size else 0.0
    return float(np.spacing(dtype.type(largest)))


def move_cloud(cloud: Cloud, transform: Transform, output_path: str, precision: str = "auto") -> Moved:
    """``cloud`` moved by ``transform`` (normals turned), with the coordinate type its output should have."""
    if precision not in PRECISIONS:
        raise InputError(f"--precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    points = transform.apply(cloud.points)
    moved = cloud.moved(points, transform.rotation)
    crs = (
        tuple(cloud.extras.get("notes", ()))  # what the reader had to say (a mesh's loose vertices)
        + _crs_notes(cloud, transform, output_path)
        + _single_precision_note(cloud.points, points, output_path)
    )
    dtype = cloud.coordinate_dtype
    if dtype.kind != "f" or dtype.itemsize >= 8 or extension(output_path) not in _TYPED_COORDINATES:
        return Moved(moved, crs)
    wide = replace(moved, coordinate_dtype=np.dtype(np.float64))
    if precision == "double":
        return Moved(wide, (f"{output_path}: coordinates written as float64 (--precision double)", *crs))
    held, needed = _resolution(cloud.points, dtype), _resolution(points, dtype)
    if needed <= held:
        return Moved(moved, crs)
    note = (
        f"{output_path}: coordinates written as float64, not the input's {dtype.name}: {dtype.name} would round "
        f"the moved coordinates by up to {needed / 2:.3g} (the input held them to {held / 2:.3g}); "
        "--precision double always writes float64"
    )
    return Moved(wide, (note, *crs))


def _single_precision_note(before: np.ndarray, after: np.ndarray, output_path: str) -> tuple[str, ...]:
    """STL, GLB and glTF store float32 vertices whatever the input held: say so when the move makes float32
    round the coordinates more coarsely than it would have rounded the input's."""
    ext = extension(output_path)
    if ext not in _SINGLE_PRECISION:
        return ()
    single = np.dtype(np.float32)
    held, needed = _resolution(before, single), _resolution(after, single)
    if needed <= held:
        return ()
    return (
        f"{output_path}: {ext.upper()} stores float32 coordinates, which round the moved ones by up to "
        f"{needed / 2:.3g} (the input's by {held / 2:.3g}): write .ply or .pcd to keep them",
    )


def is_translation(transform: Transform) -> bool:
    d = transform.dimension
    return transform.scale == 1.0 and bool(np.allclose(transform.rotation, np.eye(d), rtol=0.0, atol=1e-12))


def _crs_notes(cloud: Cloud, transform: Transform, output_path: str) -> tuple[str, ...]:
    """A LAS input's CRS is forwarded to a LAS output (as PDAL's forward=all does); a move that rotates or
    scales takes the points out of it, and other formats have no place for it: say so."""
    from ...io.clouds.las import las_crs

    crs = las_crs(cloud)
    if crs is None:
        return ()
    if extension(output_path) not in ("las", "laz"):
        fmt = extension(output_path).upper()
        return (f"{output_path}: {fmt} has no place for the input's CRS ({crs}): not written",)
    if is_translation(transform):
        return ()
    return (
        f"{output_path}: the input's CRS ({crs}) is kept in the header, but the transform rotates"
        f"{' and scales' if transform.scale != 1.0 else ''} the points ({transform.rotation_angle_deg:.4g}°): "
        "unless it is a correction within that CRS, the header no longer describes them",
    )
