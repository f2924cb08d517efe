"""E57 (ASTM E2807, the terrestrial-scanner exchange format) through pye57 (libE57Format).

Reading: every scan of the file (or the one ``--e57-scan N`` picks), merged into one cloud. By default each
scan's pose (its rotation and translation in the file) is applied, so that every point is in the file's
common frame, as CloudCompare and PDAL's ``readers.e57`` read it; ``--e57-pose keep`` keeps the points in
the scan's own frame (one scan only: several scans in their own frames do not make one cloud) and writes the
pose back unchanged. Spherical scans are converted to Cartesian coordinates; invalid points are dropped.
Attributes: ``intensity``, ``red``/``green``/``blue``, ``row``/``column`` (the scan grid) and, for files of
several scans, ``scan`` (the 0-based scan of each point).

Writing: one E57 scan per value of ``scan`` (one scan when there is none), each with the original scan's
name and, under ``keep``, its pose. pye57 stores coordinates as 32-bit floats, so points in the common
frame are written relative to their scan's centre (a whole number of units), which goes into the scan's
pose as its translation: precision follows the scan's extent, not its distance from the origin (UTM).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from typing import Any

import numpy as np

from ....errors import InputError, MissingDependencyError, one_line
from ...files import InputInfo
from ..cloud import Cloud
from .e57_guard import ScanDeclared, check_e57, checked_count
from .las_crs import crs_label, text_crs

POSES = ("apply", "keep")
_options: dict[str, Any] = {"pose": "apply", "scan": None}
_SPHERICAL = ("Range", "Azimuth", "Elevation")
_FIELDS = {  # E57 field -> attribute name
    "intensity": "intensity",
    "colorRed": "red",
    "colorGreen": "green",
    "colorBlue": "blue",
    "rowIndex": "row",
    "columnIndex": "column",
}


def set_e57_options(pose: str = "apply", scan: int | None = None) -> None:
    """How E57 files are read: ``pose`` apply (the file's frame) or keep (the scan's); ``scan`` 1-based."""
    if pose not in POSES:
        raise InputError(f"--e57-pose must be apply or keep, got {pose!r}")
    _options["pose"], _options["scan"] = pose, scan


def _pye57():  # type: ignore[no-untyped-def]
    try:
        import pye57
    except ImportError:
        raise MissingDependencyError("E57 files need pye57: pip install 'pointalign[e57]'") from None
    return pye57


def _on_disk(path: str, data: bytes) -> tuple[str, bool]:
    """A file name libE57Format can open: ``path`` itself, or a temporary copy of standard input."""
    if path != "-" and os.path.isfile(path):
        return path, False
    fd, temporary = tempfile.mkstemp(suffix=".e57", prefix=".pointalign-")
    with os.fdopen(fd, "wb") as handle:
        handle.write(data)
    return temporary, True


def _quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """The rotation of a unit quaternion (w, x, y, z), normalised first (E57 stores it as written)."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def read_e57(path: str, data: bytes, digest: str) -> Cloud:
    pye57 = _pye57()
    declared = check_e57(path, data)  # before libE57Format parses the XML, and pye57 allocates its points
    disk, temporary = _on_disk(path, data)
    try:
        try:
            e57 = pye57.E57(disk, mode="r")
        except Exception as exc:  # libE57Format raises its own errors on damaged files
            raise InputError(f"{path}: cannot read the E57 file ({type(exc).__name__}: {exc})") from None
        try:
            return _read_scans(path, e57, digest, declared)
        except InputError:
            raise
        except Exception as exc:
            raise InputError(f"{path}: cannot read the E57 file ({type(exc).__name__}: {exc})") from None
        finally:
            e57.close()
    finally:
        if temporary:
            os.unlink(disk)


def _read_scans(path: str, e57: Any, digest: str, declared: list[ScanDeclared]) -> Cloud:
    count = e57.scan_count
    if count != len(declared):  # libE57Format and the guard read one XML: a disagreement is a bug
        raise InputError(f"{path}: the E57 XML declares {len(declared)} scans, libE57Format reads {count}")
    if count == 0:
        raise InputError(f"{path}: the E57 file holds no scans")
    wanted = _options["scan"]
    if wanted is not None and not 1 <= wanted <= count:
        raise InputError(f"{path}: --e57-scan {wanted}: the file holds {count} scan{'s' * (count != 1)}")
    indices = [wanted - 1] if wanted is not None else list(range(count))
    keep = _options["pose"] == "keep"
    if keep and len(indices) > 1:
        raise InputError(
            f"{path}: --e57-pose keep reads one scan in its own frame and the file holds {count}: "
            "pick one with --e57-scan N, or apply the poses (the default)"
        )
    parts: list[dict[str, np.ndarray]] = []
    scans: list[dict[str, Any]] = []
    for index in indices:
        header = e57.get_header(index)
        scan = _read_points(path, e57, header, declared[index])
        if "cartesianX" in scan:
            xyz = np.column_stack([scan.pop("cartesianX"), scan.pop("cartesianY"), scan.pop("cartesianZ")])
        else:  # a spherical scan: range, azimuth, elevation
            from pye57.utils import convert_spherical_to_cartesian

            rae = np.column_stack(
                [scan.pop("sphericalRange"), scan.pop("sphericalAzimuth"), scan.pop("sphericalElevation")]
            )
            xyz = convert_spherical_to_cartesian(rae)
        rotation, translation = np.eye(3), np.zeros(3)
        if header.has_pose():
            rotation, translation = _quaternion_matrix(header.rotation), np.asarray(header.translation, float)
        if not keep:
            xyz = xyz @ rotation.T + translation
        part = {"points": np.asarray(xyz, dtype=np.float64)}
        for field, name in _FIELDS.items():
            if field in scan:
                part[name] = np.asarray(scan[field])
        part["scan"] = np.full(xyz.shape[0], index, dtype=np.uint16)
        parts.append(part)
        name = header["name"].value() if header.node.isDefined("name") else f"scan {index}"
        scans.append(
            {
                "index": index,
                "name": name,
                "points": int(xyz.shape[0]),
                "pose": {"rotation": rotation.tolist(), "translation": translation.tolist()},
            }
        )
    points = np.vstack([p["points"] for p in parts])
    if points.shape[0] == 0:
        raise InputError(f"{path}: the E57 file has no valid points")
    names = [n for n in parts[0] if n != "points" and all(n in p for p in parts)]
    attributes = {n: np.concatenate([p[n] for p in parts]) for n in names}
    if len(indices) == 1:
        attributes.pop("scan", None)
    extras = {
        "e57_scans": scans,
        "e57_pose": _options["pose"],
        "info": {"scans": [{k: s[k] for k in ("name", "points")} for s in scans], "e57_pose": _options["pose"]},
    }
    crs = _declared_crs(e57)
    extras["info"]["crs"] = None if crs is None else {"label": crs_label(crs), **crs}
    info = InputInfo(path, "e57", int(points.shape[0]), digest, crs)
    return Cloud(points, attributes, None, info, extras=extras)


def _declared_crs(e57: Any) -> dict[str, Any] | None:
    """The file's ``coordinateMetadata`` (E57 standard 8.4.1: WKT or an EPSG code), when it says anything."""
    try:
        text = str(e57.root["coordinateMetadata"].value())
    except Exception:  # an optional element: absent in many files
        return None
    return text_crs(text, "e57")


def _read_points(path: str, e57: Any, header: Any, declared: ScanDeclared) -> dict[str, np.ndarray]:
    """The fields pointalign keeps of one scan (pye57's read_scan, without the transform), refused unless the
    binary section held every point the XML declares (pye57 leaves the rest of its buffers uninitialised)."""
    fields = set(header.point_fields)
    cartesian = "cartesianX" in fields
    wanted = [f"cartesian{a}" for a in "XYZ"] if cartesian else [f"spherical{a}" for a in _SPHERICAL]
    wanted += [f for f in _FIELDS if f in fields]
    if not {"colorRed", "colorGreen", "colorBlue"} <= fields:
        wanted = [f for f in wanted if not f.startswith("color")]
    if not {"rowIndex", "columnIndex"} <= fields:
        wanted = [f for f in wanted if f not in ("rowIndex", "columnIndex")]
    invalid = "cartesianInvalidState" if cartesian else "sphericalInvalidState"
    wanted += [invalid] if invalid in fields else []
    missing = [f for f in wanted[:3] if f not in fields]
    if missing:
        raise InputError(f"{path}: {declared.label} has no {', '.join(missing)} field")
    data, buffers = e57.make_buffers(wanted, declared.points)
    reader = header.points.reader(buffers)
    try:
        read = reader.read()
    finally:
        reader.close()
    checked_count(path, declared, read)
    if invalid in data:
        valid = ~data.pop(invalid).astype(bool)
        data = {name: values[valid] for name, values in data.items()}
    return data


def e57_holds(values: np.ndarray) -> bool:
    return values.ndim == 1 and values.dtype.kind in "biuf"


def e57_unwritten(cloud: Cloud) -> list[str]:
    """E57 has fields for intensity, colours, the scan grid and the scan: nothing else of a cloud."""
    known = {*_FIELDS.values(), "scan"}
    return [name for name, values in cloud.attributes.items() if name not in known or not e57_holds(values)]


def _matrix_quaternion(rotation: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    return np.array([w, x, y, z])


def e57_bytes(cloud: Cloud) -> bytes:
    pye57 = _pye57()
    scans = {s["index"]: s for s in cloud.extras.get("e57_scans", [])}
    keep = cloud.extras.get("e57_pose") == "keep"
    groups = cloud.attributes.get("scan")
    values = [None] if groups is None else sorted(int(v) for v in np.unique(groups))
    fd, temporary = tempfile.mkstemp(suffix=".e57", prefix=".pointalign-")
    os.close(fd)
    try:
        return _write_through(pye57, temporary, lambda e57: _write_scans(e57, cloud, scans, keep, groups, values))
    finally:
        if os.path.lexists(temporary):  # pye57 removes it itself when its writer fails to start
            os.unlink(temporary)


def _write_through(pye57: Any, temporary: str, write: Callable[[Any], None]) -> bytes:
    """The bytes of an E57 file that ``write`` fills, made by libE57Format in ``temporary``. Its failure (a
    full disk, a full temporary folder, no permission) is the user's to fix: bad input naming the folder,
    never a truncated file, and no "Exception ignored" from pye57's destructor closing the file again."""
    failure = (pye57.libe57.E57Exception, OSError)
    try:
        e57 = pye57.E57(temporary, mode="w")
        try:
            write(e57)
        finally:
            try:
                e57.close()
            finally:
                e57.__dict__.pop("image_file", None)  # closed or broken: never closed again
        with open(temporary, "rb") as handle:
            return handle.read()
    except failure as exc:
        reason = one_line(str(exc)).split("\\n")[0].split("****")[0].strip()
        raise InputError(
            f"cannot write the E57 file through the temporary folder {os.path.dirname(temporary)} ({reason}); "
            "is that disk full? (TMPDIR chooses the folder)"
        ) from None


def _write_scans(
    e57: Any, cloud: Cloud, scans: dict[int, Any], keep: bool, groups: Any, values: list[int | None]
) -> None:
    for value in values:
        mask = slice(None) if value is None else groups == value
        points = cloud.points[mask]
        original = scans.get(value if value is not None else next(iter(scans), -1), {})
        rotation, translation = np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3)
        if keep and original:  # the scan's own frame: its coordinates as read, its pose as it was
            rotation = _matrix_quaternion(np.array(original["pose"]["rotation"]))
            translation = np.array(original["pose"]["translation"])
        elif points.size:  # the common frame: local coordinates, the offset in the pose
            translation = np.round((points.min(axis=0) + points.max(axis=0)) / 2)
            points = points - translation
        data: dict[str, np.ndarray] = {
            "cartesianX": np.ascontiguousarray(points[:, 0], dtype=np.float64),
            "cartesianY": np.ascontiguousarray(points[:, 1], dtype=np.float64),
            "cartesianZ": np.ascontiguousarray(points[:, 2], dtype=np.float64),
        }
        for field, name in _FIELDS.items():
            column = cloud.attributes.get(name)
            if column is not None and e57_holds(column):
                data[field] = np.ascontiguousarray(column[mask])
        if not {"colorRed", "colorGreen", "colorBlue"} <= set(data):
            for field in ("colorRed", "colorGreen", "colorBlue"):
                data.pop(field, None)
        if not {"rowIndex", "columnIndex"} <= set(data):
            data.pop("rowIndex", None)
            data.pop("columnIndex", None)
        name = str(original.get("name", f"pointalign scan {value or 0}"))
        e57.write_scan_raw(data, name=name, rotation=rotation, translation=translation)
