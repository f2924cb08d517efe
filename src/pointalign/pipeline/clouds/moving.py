"""Moving a cloud by a transform for output, without losing the precision its file held.

A float32 cloud in local coordinates (a scan around the origin, spacing ~1e-6 at 100 m) moved into UTM or ECEF
(4e6 m) would, written back as float32, be rounded to a quarter of a metre. The input's own resolution is the
float32 step at its largest coordinate (the finest the file could hold it); the moved cloud keeps float32 unless
float32 would round the moved coordinates more than ``WIDEN_FACTOR`` times as coarsely (a move from ±0.2 m to
±0.35 m doubles the step, 1.5e-8 m: kept; a move into UTM multiplies it by 2^25: widened). Widened (or asked with
``--precision double``), it is written in float64, and a note says so.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ...core.geometry.transform import Transform
from ...errors import InputError
from ...io.clouds.cloud import Cloud
from ...io.files import extension

PRECISIONS = ("auto", "double")
WIDEN_FACTOR = 4  # float32 steps are powers of two: 2 and 4 times the input's step keep float32, 8 widens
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


def coarser(held: float, needed: float) -> bool:
    """Whether ``needed`` (the float32 step at the moved coordinates) loses more than the input's own resolution
    ``held`` several times over: the rule for widening to float64 and for the float32-format notes."""
    return needed > WIDEN_FACTOR * held


def move_cloud(cloud: Cloud, transform: Transform, output_path: str, precision: str = "auto") -> Moved:
    """``cloud`` moved by ``transform`` (normals turned), with the coordinate type its output should have."""
    moved = _typed(cloud, transform, output_path, precision)
    note = pcd_layout_note(moved.cloud.coordinate_dtype, output_path)
    return Moved(moved.cloud, (*moved.notes, note)) if note else moved


def pcd_layout_note(coordinate: np.dtype, output_path: str) -> str | None:
    """A float64 PCD is written ascii (io.clouds.point_formats.pcd): say why, since a user may expect binary."""
    if extension(output_path) != "pcd" or (coordinate.kind == "f" and coordinate.itemsize < 8):
        return None
    return (
        f"{output_path}: float64 coordinates written as ascii PCD, which Open3D's legacy and tensor readers both read "
        "(Open3D 0.20's legacy open3d.io.read_point_cloud reads binary and binary_compressed float64 PCD "
        "as all zeros); write .ply or .las for a binary file that keeps them"
    )


def _typed(cloud: Cloud, transform: Transform, output_path: str, precision: str) -> Moved:
    if precision not in PRECISIONS:
        raise InputError(f"--precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    points = transform.apply(cloud.points)
    moved = cloud.moved(points, transform.rotation)
    crs = (
        tuple(cloud.extras.get("notes", ()))  # what the reader had to say (a mesh's loose vertices)
        + _crs_notes(cloud, transform, output_path)
        + _single_precision_note(cloud.points, points, output_path)
        + _faceless_obj_note(cloud, output_path)
    )
    dtype = cloud.coordinate_dtype
    if dtype.kind != "f" or dtype.itemsize >= 8 or extension(output_path) not in _TYPED_COORDINATES:
        return Moved(moved, crs)
    wide = replace(moved, coordinate_dtype=np.dtype(np.float64))
    if precision == "double":
        return Moved(wide, (f"{output_path}: coordinates written as float64 (--precision double)", *crs))
    held, needed = _resolution(cloud.points, dtype), _resolution(points, dtype)
    if not coarser(held, needed):
        return Moved(moved, crs)
    note = (
        f"{output_path}: coordinates written as float64, not the input's {dtype.name}: {dtype.name} would round "
        f"the moved coordinates by up to {needed / 2:.3g} (the input held them to {held / 2:.3g}); "
        "--precision double always writes float64"
    )
    return Moved(wide, (note, *crs))


# Formats whose main readers hold the coordinates in float32 whatever the file holds, and who does so
# (measured with Open3D 0.20: tests/test_interop.py).
_FLOAT32_READERS = {
    "obj": "Open3D's read_triangle_mesh reads OBJ vertices as float32",
    "xyz": "Open3D's tensor reader (open3d.t.io) reads XYZ as float32",
}


def _single_precision_note(before: np.ndarray, after: np.ndarray, output_path: str) -> tuple[str, ...]:
    """STL, GLB and glTF store float32 vertices whatever the input held (and Open3D reads OBJ and XYZ as float32):
    say so when the move makes float32 round the coordinates more coarsely than it would have rounded the input's."""
    ext = extension(output_path)
    if ext not in _SINGLE_PRECISION and ext not in _FLOAT32_READERS:
        return ()
    single = np.dtype(np.float32)
    held, needed = _resolution(before, single), _resolution(after, single)
    if not coarser(held, needed):
        return ()
    if ext in _FLOAT32_READERS:
        return (
            f"{output_path}: written at full precision, but {_FLOAT32_READERS[ext]}, which rounds the moved "
            f"coordinates by up to {needed / 2:.3g} (the input's by {held / 2:.3g}): write .ply or .las for "
            "readers that keep them",
        )
    return (
        f"{output_path}: {ext.upper()} stores float32 coordinates, which round the moved ones by up to "
        f"{needed / 2:.3g} (the input's by {held / 2:.3g}): write .ply or .pcd to keep them",
    )


def _faceless_obj_note(cloud: Cloud, output_path: str) -> tuple[str, ...]:
    if extension(output_path) != "obj" or cloud.faces is not None:
        return ()
    return (
        f"{output_path}: an OBJ of vertices without faces: trimesh reads it, Open3D's read_triangle_mesh reads "
        "no vertices from it; write .ply for both",
    )


def is_translation(transform: Transform) -> bool:
    d = transform.dimension
    return transform.scale == 1.0 and bool(np.allclose(transform.rotation, np.eye(d), rtol=0.0, atol=1e-12))


def _crs_notes(cloud: Cloud, transform: Transform, output_path: str) -> tuple[str, ...]:
    """A LAS input's CRS is forwarded to a LAS output (as PDAL's forward=all does); a move that rotates or
    scales takes the points out of it, and other formats have no place for it: say so."""
    from ...io.clouds.survey_formats.las import las_crs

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
