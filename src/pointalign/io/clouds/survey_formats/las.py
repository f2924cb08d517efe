"""LAS and LAZ through laspy (the ``las`` extra: ``pip install 'pointalign[las]'``)."""

from __future__ import annotations

import io

import numpy as np

from ....errors import InputError, MissingDependencyError
from ...files import InputInfo
from ..cloud import Cloud
from .las_crs import crs_label, declared_crs
from .las_guard import check_las_header, decompress_laz, is_compressed


def _laspy():  # type: ignore[no-untyped-def]
    try:
        import laspy
    except ImportError:
        raise MissingDependencyError("LAS/LAZ files need laspy: pip install 'pointalign[las]'") from None
    return laspy


def read_las(path: str, data: bytes, digest: str, extension: str) -> Cloud:
    laspy = _laspy()
    declared, uncompressed = check_las_header(path, data, extension.upper())
    if is_compressed(data):
        data = decompress_laz(path, data, uncompressed, declared)
    try:
        las = laspy.read(io.BytesIO(data))
    except Exception as exc:  # laspy raises its own and numpy's errors on damaged files
        raise InputError(f"{path}: cannot read the {extension.upper()} file ({type(exc).__name__}: {exc})") from None
    if len(las.points) == 0:
        raise InputError(f"{path}: the {extension.upper()} file has no points")
    points = np.empty((len(las.points), 3))  # each scaled column converted into place: one column at a time
    for k, column in enumerate((las.x, las.y, las.z)):
        points[:, k] = np.asarray(column)
    attributes = {
        name: np.asarray(las[name]).copy() for name in las.point_format.dimension_names if name not in ("X", "Y", "Z")
    }
    crs = declared_crs(las.header)
    info = InputInfo(path, extension, int(points.shape[0]), digest, crs)
    extras = {"las_header": las.header, "info": las_info(las.header, crs)}
    return Cloud(points, attributes, None, info, np.dtype(np.float64), extras)


def las_info(header, crs: dict | None) -> dict:  # type: ignore[no-untyped-def,type-arg]
    """What ``info`` shows of a LAS header: the CRS, the point format and version, the scales and offsets."""
    return {
        "crs": None if crs is None else {"label": crs_label(crs), **crs},
        "las": {
            "point_format": int(header.point_format.id),
            "version": str(header.version),
            "scale": [float(v) for v in header.scales],
            "offset": [float(v) for v in header.offsets],
        },
    }


def _header(laspy, cloud: Cloud):  # type: ignore[no-untyped-def]
    """The input's LAS point format when the cloud came from a LAS file, else 6 (7 with colours)."""
    template = cloud.extras.get("las_header")
    if template is not None:
        header = laspy.LasHeader(point_format=template.point_format, version=template.version)
        header.scales = template.scales
        _forward(header, template)
    else:
        header = laspy.LasHeader(
            point_format=7 if {"red", "green", "blue"} <= set(cloud.attributes) else 6, version="1.4"
        )
        header.scales = np.full(3, _scale(cloud.points))
    return header


# Records laspy writes itself from the point format and the compression: forwarding them would duplicate them.
# A COPC input's octree records (its info and hierarchy) describe its own LAZ chunks: never forwarded.
_MANAGED_VLRS = ("ExtraBytesVlr", "LaszipVlr", "CopcInfoVlr", "CopcHierarchyVlr")
# The coordinate system's records (LAS 1.4 R15, section 2.5): OGC WKT, GeoTIFF keys, doubles and ascii params.
_CRS_RECORDS = (2111, 2112, 34735, 34736, 34737)


def _forward(header, template) -> None:  # type: ignore[no-untyped-def]
    """What PDAL's writers.las ``forward=all`` carries from the input: the CRS and every other VLR and EVLR,
    the global encoding (its WKT bit says which CRS records hold), the file source, project id, system and
    software identifiers and the creation date."""
    header.vlrs = [v for v in template.vlrs if type(v).__name__ not in _MANAGED_VLRS]
    if template.evlrs:
        header.evlrs = type(template.evlrs)(v for v in template.evlrs if type(v).__name__ not in _MANAGED_VLRS)
    header.global_encoding.value = template.global_encoding.value
    for name in ("file_source_id", "uuid", "system_identifier", "generating_software", "creation_date"):
        setattr(header, name, getattr(template, name))


def las_crs(cloud: Cloud) -> str | None:
    """A short name of the CRS a LAS input declares (its WKT's first name, or "GeoTIFF keys"), else None."""
    template = cloud.extras.get("las_header")
    if template is None:
        return None
    records = [*template.vlrs, *(template.evlrs or [])]
    crs = [v for v in records if v.user_id == "LASF_Projection" and v.record_id in _CRS_RECORDS]
    if not crs:
        return None
    wkt = next((getattr(v, "string", None) for v in crs if v.record_id in (2111, 2112)), None)
    if wkt:
        name = wkt.split('"')[1] if wkt.count('"') >= 2 else wkt[:60]
        return name
    return "GeoTIFF keys"


def _scale(points: np.ndarray) -> float:
    """LAS stores int32 multiples of a scale: the finest power of ten at which the cloud's extent fits
    (a quarter of the int32 range, for moved points), never coarser than 1 mm. A fixed 1 mm would
    quantise a small object's scan to its own point spacing."""
    extent = float(np.ptp(points, axis=0).max()) if points.size else 0.0
    finest = 10.0 ** np.ceil(np.log10(max(extent, 1e-3) / 2**29))
    return float(min(1e-3, max(finest, 1e-9)))


def _written(name: str, values: np.ndarray, dimensions: set[str]) -> bool:
    return name in dimensions and name not in ("X", "Y", "Z") and values.ndim == 1 and values.dtype.kind in "biuf"


def las_unwritten(cloud: Cloud) -> list[str]:
    """The cloud's attributes that the LAS point format written has no dimension for."""
    dimensions = set(_header(_laspy(), cloud).point_format.dimension_names)
    return [name for name, values in cloud.attributes.items() if not _written(name, values, dimensions)]


def las_bytes(cloud: Cloud, extension: str) -> bytes:
    laspy = _laspy()
    header = _header(laspy, cloud)
    header.offsets = np.floor(cloud.points.min(axis=0))  # moved points may leave the old offsets' int32 range
    las = laspy.LasData(header)
    las.x, las.y, las.z = cloud.points[:, 0], cloud.points[:, 1], cloud.points[:, 2]
    dimensions = set(las.point_format.dimension_names)
    for name, values in cloud.attributes.items():
        if _written(name, values, dimensions):
            # LAS colours are 16-bit: 8-bit channels (PLY, PCD) are stretched, 255 -> 65535, as
            # CloudCompare writes them; viewers would otherwise show them nearly black.
            stretch = name in ("red", "green", "blue") and values.dtype == np.uint8
            las[name] = values.astype(np.uint16) * 257 if stretch else values
    buffer = io.BytesIO()
    las.write(buffer, do_compress=extension == "laz")
    return buffer.getvalue()
