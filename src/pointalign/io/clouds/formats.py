"""One entry point for every cloud format: the extension chooses the reader and the writer."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ...errors import InputError
from ..columns import NAN_POLICIES
from ..files import COORDINATE_LIMIT, check_magnitude, extension, read_bytes
from .cloud import Cloud
from .point_formats.mesh import MESH_EXTENSIONS, mesh_bytes, mesh_unwritten, read_mesh
from .point_formats.pcd import pcd_bytes, pcd_holds, read_pcd
from .point_formats.ply import ply_bytes, ply_holds, read_ply
from .point_formats.text_cloud import (
    TEXT_EXTENSIONS,
    npy_cloud_bytes,
    npy_holds,
    read_npy_cloud,
    read_text_cloud,
    text_cloud_bytes,
)
from .survey_formats.las import las_bytes, las_unwritten, read_las

_HASHING = "<hashing>"  # the readers' digest until the hash is done (read_cloud puts the hash in its place)
CLOUD_EXTENSIONS = ("ply", "pcd", *TEXT_EXTENSIONS, "npy", *MESH_EXTENSIONS, "las", "laz", "e57")


def _unsupported(path: str, ext: str) -> InputError:
    return InputError(
        f"{path}: unsupported cloud file type '.{ext}' (use {', '.join('.' + e for e in CLOUD_EXTENSIONS)})"
    )


def read_cloud(path: str, nan: str = "error") -> Cloud:
    """Read any supported cloud; refuse empty, truncated or non-finite clouds (InputError, exit 2)."""
    if nan not in NAN_POLICIES:
        raise InputError(f"--nan must be one of {', '.join(NAN_POLICIES)}, got {nan!r}")
    ext = extension(path)
    if ext not in CLOUD_EXTENSIONS:
        raise _unsupported(path, ext)
    data, digest = read_bytes(path)
    if not data:
        raise InputError(f"{path}: the file is empty")
    # The file's SHA-256 is computed on a thread (io.files.Digest) while the reader parses: asked for after.
    if ext == "ply":
        cloud = read_ply(path, data, _HASHING)
    elif ext == "pcd":
        cloud = read_pcd(path, data, _HASHING)
    elif ext in TEXT_EXTENSIONS:
        cloud = read_text_cloud(path, data, _HASHING, ext)
    elif ext == "npy":
        cloud = read_npy_cloud(path, data, _HASHING)
    elif ext in MESH_EXTENSIONS:
        cloud = read_mesh(path, data, _HASHING, ext)
    elif ext == "e57":
        from .survey_formats.e57 import read_e57

        cloud = read_e57(path, data, _HASHING)
    else:
        cloud = read_las(path, data, _HASHING, ext)
    cloud = _finite(cloud, nan)
    if cloud.info.sha256 == _HASHING:
        cloud = replace(cloud, info=replace(cloud.info, sha256=digest.hexdigest()))
    return cloud


def _finite(cloud: Cloud, nan: str) -> Cloud:
    if _plainly_finite(cloud.points):
        return cloud
    finite = np.isfinite(cloud.points).all(axis=1)
    check_magnitude(cloud.info.path, np.where(np.isfinite(cloud.points), cloud.points, 0.0), "point")
    if finite.all():
        return cloud
    if nan == "drop":
        kept = replace(cloud.select(finite), dropped=int((~finite).sum()))
        if kept.count == 0:
            raise InputError(f"{cloud.info.path}: no points left after dropping {int((~finite).sum())} non-finite ones")
        return kept
    row = int(np.flatnonzero(~finite)[0])
    lines, columns = cloud.extras.get("lines"), cloud.extras.get("columns")
    where = f"line {int(lines[row])}" if lines is not None else f"point {row + 1}"
    if lines is not None and columns is not None:  # readers of text formats know where x, y, z stand
        where += f", column {columns[int(np.flatnonzero(~np.isfinite(cloud.points[row]))[0])]}"
    raise InputError(
        f"{cloud.info.path}: {where}: coordinates ({', '.join(repr(float(v)) for v in cloud.points[row])}) are not "
        "finite (use --nan drop to skip such points)"
    )


def cloud_bytes(path: str, cloud: Cloud) -> bytes:
    """The bytes of ``cloud`` in the format ``path``'s extension names."""
    ext = extension(path)
    if cloud.dimension != 3 and ext not in (*TEXT_EXTENSIONS, "npy"):
        raise InputError(
            f"{path}: {ext.upper()} holds 3-D points and this cloud is {cloud.dimension}-D: "
            "write .csv, .xyz, .txt or .npy"
        )
    if ext == "ply":
        return ply_bytes(cloud)
    if ext == "pcd":
        return pcd_bytes(cloud)
    if ext in TEXT_EXTENSIONS:
        return text_cloud_bytes(cloud, ext)
    if ext == "npy":
        return npy_cloud_bytes(cloud)
    if ext in MESH_EXTENSIONS:
        try:
            return mesh_bytes(cloud, ext)
        except InputError as exc:  # name the output the problem is about
            raise exc if str(exc).startswith(path) else InputError(f"{path}: {exc}") from None
    if ext in ("las", "laz"):
        return las_bytes(cloud, ext)
    if ext == "e57":
        from .survey_formats.e57 import e57_bytes

        try:
            return e57_bytes(cloud)
        except InputError as exc:  # name the output the problem is about
            raise exc if str(exc).startswith(path) else InputError(f"{path}: {exc}") from None
    raise _unsupported(path, ext)


def unwritten_attributes(path: str, cloud: Cloud) -> list[str]:
    """The attributes of ``cloud`` that the format of ``path`` has no place for, so that a caller can say
    so. Text keeps everything; PLY keeps numeric scalars, PCD and NPY numeric scalars and vectors; meshes
    keep colours; LAS keeps the dimensions of its point format."""
    ext = extension(path)
    if ext in MESH_EXTENSIONS:
        return mesh_unwritten(cloud, ext)
    if ext in ("las", "laz"):
        return las_unwritten(cloud)
    if ext == "e57":
        from .survey_formats.e57 import e57_unwritten

        return e57_unwritten(cloud)
    if ext in TEXT_EXTENSIONS:
        return []
    holds = {"ply": ply_holds, "pcd": pcd_holds, "npy": npy_holds}[ext]
    return [name for name, values in cloud.attributes.items() if not holds(values)]


def _plainly_finite(points: np.ndarray) -> bool:
    """Every coordinate finite and within ``COORDINATE_LIMIT``, told by each column's extremes (a NaN or an
    infinity makes its column's min or max one): two reads of the points, where the full checks below make
    three point-sized temporaries (10M points: 0.05 s against 1 s)."""
    if points.size == 0 or points.dtype.kind != "f":
        return False
    for k in range(points.shape[1]):
        column = points[:, k]
        low, high = float(column.min()), float(column.max())
        if not (np.isfinite(low) and np.isfinite(high) and max(-low, high) <= COORDINATE_LIMIT):
            return False
    return True
