"""PLY: ascii, binary little and big endian; any vertex properties, any other elements.

Only the vertex element (and a triangle ``face`` element) is kept; other elements, such as the
``range_grid`` of the Stanford scans, are read past and checked for length where that is cheap.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from ....errors import InputError
from ...files import InputInfo
from ..cloud import Cloud
from .ascii_numbers import number_rows

_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
_NAMES = {
    "i1": "char",
    "u1": "uchar",
    "i2": "short",
    "u2": "ushort",
    "i4": "int",
    "u4": "uint",
    "f4": "float",
    "f8": "double",
}


@dataclass
class _Property:
    name: str
    dtype: str  # numpy code; for lists, the item type
    count_dtype: str | None = None  # set for list properties


@dataclass
class _Element:
    name: str
    count: int
    properties: list[_Property]

    @property
    def has_lists(self) -> bool:
        return any(p.count_dtype for p in self.properties)


_END_HEADER = re.compile(rb"(?m)^end_header[ \t]*\r?$")


def _header(path: str, data: bytes, size: int | None = None) -> tuple[str, list[_Element], int]:
    """(format, elements, offset of the body); ``size`` is the whole file's when ``data`` is its first bytes
    only (a memory-mapped read: io.clouds.streaming.binary_chunks)."""
    size = len(data) if size is None else size
    if not data.startswith(b"ply"):
        raise InputError(f"{path}: not a PLY file (it does not start with 'ply')")
    found = _END_HEADER.search(data)  # a whole line: a comment may well mention end_header
    if found is None:
        raise InputError(f"{path}: PLY header has no end_header line")
    end = found.start()
    newline = data.find(b"\n", end)  # not ``in data[end:]``: a copy of the whole body (10M points: 120 MB)
    body = newline + 1 if newline >= 0 else len(data)
    lines = data[:end].decode("ascii", errors="replace").splitlines()
    fmt = ""
    elements: list[_Element] = []
    for number, line in enumerate(lines, start=1):
        words = line.split()
        if not words or words[0] in ("ply", "comment", "obj_info"):
            continue
        if words[0] == "format":
            fmt = words[1] if len(words) > 1 else ""
        elif words[0] == "element" and len(words) == 3 and words[2].isdigit():
            elements.append(_Element(words[1], int(words[2]), []))
        elif words[0] == "property" and elements:
            try:
                if words[1] == "list":
                    elements[-1].properties.append(_Property(words[4], _TYPES[words[3]], _TYPES[words[2]]))
                else:
                    elements[-1].properties.append(_Property(words[2], _TYPES[words[1]]))
            except (KeyError, IndexError):
                raise InputError(f"{path}: header line {number}: cannot read property {line.strip()!r}") from None
        else:
            raise InputError(f"{path}: header line {number}: unexpected {line.strip()!r}")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InputError(f"{path}: unknown PLY format {fmt!r}")
    _check_layout(path, elements, size - body, fmt == "ascii")
    return fmt, elements, body


def _check_layout(path: str, elements: list[_Element], body_bytes: int, ascii: bool) -> None:
    """Unique names, and counts the body can hold: every element record takes at least one byte (ascii:
    a value and a line end; binary: its fixed fields and list counts), so a count past the bytes left is
    refused before anything is allocated or walked."""
    names = [e.name for e in elements]
    for name in names:
        if names.count(name) > 1:
            raise InputError(f"{path}: PLY header declares the element {name!r} twice")
    for element in elements:
        props = [p.name for p in element.properties]
        for name in props:
            if props.count(name) > 1:
                raise InputError(f"{path}: PLY element {element.name!r} declares the property {name!r} twice")
        if element.name == "vertex" and element.has_lists:
            listed = next(p.name for p in element.properties if p.count_dtype)
            raise InputError(f"{path}: PLY vertex property {listed!r} is a list; vertex properties must be scalars")
        if element.name == "face" and element.has_lists:
            for p in element.properties:
                if p.count_dtype and np.dtype(p.dtype).kind not in "iu":
                    raise InputError(
                        f"{path}: PLY face property {p.name!r} holds {_NAMES[p.dtype]} values; "
                        "vertex indices must be integers"
                    )
        if element.count and not element.properties:
            raise InputError(f"{path}: PLY element {element.name!r} has {element.count} records and no properties")
        smallest = 2 if ascii else sum(np.dtype(p.count_dtype or p.dtype).itemsize for p in element.properties)
        if element.count and element.count * max(smallest, 1) - (1 if ascii else 0) > body_bytes:
            held = (body_bytes + 1) // 2 if ascii else body_bytes // smallest
            raise InputError(
                f"{path}: truncated: the header promises {element.count} {element.name} records, "
                f"the file holds {'at most ' if ascii or element.has_lists else ''}{held}"
            )


def _fixed_dtype(element: _Element, order: str) -> np.dtype:
    return np.dtype([(p.name, order + p.dtype) for p in element.properties])


def _read_binary_element(path: str, data: bytes, offset: int, element: _Element, order: str):  # type: ignore[no-untyped-def]
    """(array or None, new offset). Elements with lists are parsed when every list has the same
    length (triangle faces), otherwise skipped record by record."""
    if not element.has_lists:
        dtype = _fixed_dtype(element, order)
        size = element.count * dtype.itemsize
        if offset + size > len(data):
            held = (len(data) - offset) // max(dtype.itemsize, 1)
            raise InputError(
                f"{path}: truncated: the header promises {element.count} {element.name} records, the file holds {held}"
            )
        return np.frombuffer(data, dtype=dtype, count=element.count, offset=offset), offset + size
    if len(element.properties) == 1 and element.count:
        prop = element.properties[0]
        first = np.frombuffer(data, dtype=order + prop.count_dtype, count=1, offset=offset)  # type: ignore[operator]
        if first.size == 1 and int(first[0]) >= 0:
            k = int(first[0])
            dtype = np.dtype([("n", order + prop.count_dtype), ("v", order + prop.dtype, (k,))])  # type: ignore[operator]
            size = element.count * dtype.itemsize
            if offset + size <= len(data):
                records = np.frombuffer(data, dtype=dtype, count=element.count, offset=offset)
                if np.all(records["n"] == k):
                    if element.name == "face":
                        return _triangles(_face_lists(path, records["v"], k)), offset + size
                    return records["v"], offset + size
    polygons: list[np.ndarray] = []
    keep = element.name == "face" and len(element.properties) == 1  # mixed triangles and quads, say
    for record in range(element.count):  # ragged lists: walk them
        for prop in element.properties:
            if prop.count_dtype:
                if offset >= len(data):
                    raise InputError(f"{path}: truncated inside the {element.name} element")
                n = int(np.frombuffer(data, dtype=order + prop.count_dtype, count=1, offset=offset)[0])
                if n < 0:
                    raise InputError(f"{path}: {element.name} record {record + 1}: negative list length {n}")
                offset += np.dtype(prop.count_dtype).itemsize
                if keep:
                    if offset + n * np.dtype(prop.dtype).itemsize > len(data):
                        raise InputError(f"{path}: truncated inside the {element.name} element")
                    indices = np.frombuffer(data, dtype=order + prop.dtype, count=n, offset=offset)
                    polygons.append(_face_lists(path, indices.reshape(1, -1), n, record))
                offset += n * np.dtype(prop.dtype).itemsize
            else:
                offset += np.dtype(prop.dtype).itemsize
            if offset > len(data):  # every walk is bounded by the bytes left
                raise InputError(f"{path}: truncated inside the {element.name} element")
    if offset > len(data):
        raise InputError(f"{path}: truncated inside the {element.name} element")
    return (_fans(polygons) if keep else None), offset


def _face_lists(path: str, indices: np.ndarray, k: int, record: int = 0) -> np.ndarray:
    """Faces of ``k`` vertex indices each, checked: a face has at least 3 vertices."""
    if k < 3:
        raise InputError(f"{path}: face {record + 1} has {k} vertex indices (a face needs at least 3)")
    return indices


def _triangles(polygons: np.ndarray) -> np.ndarray:
    """(F, k) polygons as triangles, a fan from each polygon's first vertex: quads and n-gons stay
    surfaces on output instead of being dropped."""
    polygons = np.asarray(polygons, dtype=np.int64)
    k = polygons.shape[1]
    if k == 3:
        return polygons
    fan = [np.column_stack([polygons[:, 0], polygons[:, j], polygons[:, j + 1]]) for j in range(1, k - 1)]
    return np.stack(fan, axis=1).reshape(-1, 3)


def _fans(polygons: list[np.ndarray]) -> np.ndarray:
    pieces = [_triangles(p.reshape(1, -1)) for p in polygons]
    return np.vstack(pieces) if pieces else np.empty((0, 3), dtype=np.int64)


def _ascii_rows(path: str, lines: list[bytes], start: int, element: _Element, first_line: int) -> Any:
    """Rows ``start ..`` of the body for ``element``; ``first_line`` is the file line of body row 0."""
    rows = lines[start : start + element.count]
    if len(rows) < element.count:
        raise InputError(
            f"{path}: truncated: the header promises {element.count} {element.name} records, the file holds {len(rows)}"
        )
    if element.has_lists:
        if element.name == "face" and len(element.properties) == 1:
            tokens = [row.split() for row in rows]
            try:
                if tokens and all(len(t) == 4 and t[0] == b"3" for t in tokens):
                    return np.array([t[1:] for t in tokens], dtype=np.int64)
                faces = []
                for i, t in enumerate(tokens):
                    n = int(t[0]) if t else 0
                    if n < 3 or len(t) != n + 1:
                        line = first_line + start + i
                        raise InputError(
                            f"{path}: line {line}: a face needs a count of at least 3 and that many vertex numbers"
                        )
                    faces.append(np.array(t[1:], dtype=np.int64))
                return _fans(faces)
            except (ValueError, OverflowError):
                raise InputError(f"{path}: a face of the PLY file is not a list of vertex numbers") from None
        return None
    width = len(element.properties)
    table = number_rows(b"\n".join(rows), element.count, width)
    if table is not None:
        return _as_records(table, element)
    values = b" ".join(rows).split()
    if len(values) != width * element.count:
        for i, row in enumerate(rows):
            if len(row.split()) != width:
                raise InputError(
                    f"{path}: line {first_line + start + i}: expected {width} values, found {len(row.split())}"
                )
    try:
        flat = np.array(values, dtype=np.float64)
    except ValueError:
        for i, row in enumerate(rows):
            for j, token in enumerate(row.split()):
                try:
                    float(token)
                except ValueError:
                    raise InputError(
                        f"{path}: line {first_line + start + i}, column {j + 1}: "
                        f"expected a number, found {token.decode(errors='replace')!r}"
                    ) from None
        raise
    return _as_records(flat.reshape(element.count, width), element)


def _skippable(text: bytes, cursor: int, element: _Element) -> bool:
    """Whether ``element``'s rows, from body line ``cursor``, are a list element the reader discards (not a
    face list) and the body surely holds them all: then ``_ascii_rows`` would return None, and splitting the
    body into lines only for that costs more than the vertices' parse (a bunny scan's 204,800 range_grid
    rows). Each b"\\n" ends one line of ``splitlines``, so that many newlines are at least that many lines."""
    if not element.has_lists or element.name in ("vertex", "face"):
        return False
    return text.count(b"\n") >= cursor + element.count


def _leading_vertices(body: bytes, element: _Element) -> dict[str, np.ndarray] | None:
    """The first ``element.count`` rows of ``body`` as records, or None when they are not clean numbers."""
    table = number_rows(body, element.count, len(element.properties))
    return None if table is None else _as_records(table, element)


def _as_records(table: np.ndarray, element: _Element) -> dict[str, np.ndarray]:
    """Each property's column in its declared type (a dict reads like the binary path's records)."""
    fields = _fixed_dtype(element, "<")
    return {prop.name: table[:, i].astype(fields[prop.name]) for i, prop in enumerate(element.properties)}


def read_ply(path: str, data: bytes, digest: str) -> Cloud:
    fmt, elements, body = _header(path, data)
    names = [e.name for e in elements]
    if "vertex" not in names:
        raise InputError(f"{path}: PLY file has no vertex element")
    vertex_el = elements[names.index("vertex")]
    props = [p.name for p in vertex_el.properties]
    if not {"x", "y", "z"} <= set(props):
        raise InputError(f"{path}: PLY vertices have no x, y, z properties (found {', '.join(props)})")
    vertices = faces = None
    extras: dict[str, object] = {}
    if fmt == "ascii":
        first_line = data[:body].count(b"\n") + 1
        # The vertex rows first in the body (the usual layout) go straight to numpy's parser; the body is
        # split into lines only when another element or a problem needs them.
        text = data[body:]
        leading = elements[0] is vertex_el and not vertex_el.has_lists and b"\n\n" not in text
        lines: list[bytes] | None = None
        cursor = 0
        for element in elements:
            rows = _leading_vertices(text, element) if leading and cursor == 0 else None
            if rows is None and not (lines is None and _skippable(text, cursor, element)):
                lines = text.splitlines() if lines is None else lines
                rows = _ascii_rows(path, lines, cursor, element, first_line)
            if element.name == "vertex":
                vertices = rows
                extras["lines"] = first_line + cursor + np.arange(element.count)
                extras["columns"] = [props.index(a) + 1 for a in ("x", "y", "z")]
            elif element.name == "face" and rows is not None:
                faces = rows
            cursor += element.count
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        offset = body
        for element in elements:
            array, offset = _read_binary_element(path, data, offset, element, order)
            if element.name == "vertex":
                vertices = array
            elif element.name == "face" and array is not None and array.ndim == 2 and array.shape[1] == 3:
                faces = np.asarray(array, dtype=np.int64)
    assert vertices is not None
    if vertex_el.count == 0:
        raise InputError(f"{path}: the PLY file has no vertices")
    points = np.empty((vertex_el.count, 3))  # each column converted into place: no float64 temporaries
    for k, axis in enumerate(("x", "y", "z")):
        points[:, k] = vertices[axis]
    if faces is not None and faces.size == 0:
        faces = None
    if faces is not None:
        lowest, highest = int(faces.min()), int(faces.max())
        if lowest < 0:
            raise InputError(f"{path}: a face names vertex {lowest}; vertex numbers start at 0")
        if highest >= points.shape[0]:
            raise InputError(f"{path}: a face names vertex {highest}, but the file has {points.shape[0]} vertices")
    attributes = {
        p.name: np.ascontiguousarray(vertices[p.name]).astype(np.dtype(p.dtype).newbyteorder("="))
        for p in vertex_el.properties
        if p.name not in ("x", "y", "z") and not p.count_dtype
    }
    coordinate = np.dtype(next(p.dtype for p in vertex_el.properties if p.name == "x"))
    info = InputInfo(path, f"ply ({fmt})", int(points.shape[0]), digest)
    return Cloud(points, attributes, faces, info, coordinate, extras)


def ply_holds(values: np.ndarray) -> bool:
    """PLY vertex properties are numeric scalars."""
    return values.ndim == 1 and values.dtype.kind in "biuf"


def ply_bytes(cloud: Cloud) -> bytes:
    """Binary little-endian PLY with every vertex attribute and, for meshes, the faces."""
    coordinate = cloud.coordinate_dtype if cloud.coordinate_dtype.kind == "f" else np.dtype(np.float64)
    fields = [(a, "<" + coordinate.str[1:]) for a in ("x", "y", "z")]
    scalar = {k: v for k, v in cloud.attributes.items() if ply_holds(v)}
    fields += [(k, "<" + _numeric_code(v.dtype)) for k, v in scalar.items()]
    record = np.empty(cloud.count, dtype=fields)
    for i, a in enumerate(("x", "y", "z")):
        record[a] = cloud.points[:, i]
    for k, v in scalar.items():
        record[k] = v
    header = [
        "ply",
        "format binary_little_endian 1.0",
        "comment written by pointalign",
        f"element vertex {cloud.count}",
    ]
    header += [f"property {_NAMES[np.dtype(code).str[1:]]} {name}" for name, code in fields]
    faces = cloud.faces
    if faces is not None:
        header += [f"element face {faces.shape[0]}", "property list uchar int vertex_indices"]
    header.append("end_header")
    parts = [("\n".join(header) + "\n").encode(), record.tobytes()]
    if faces is not None:
        face_record = np.empty(faces.shape[0], dtype=[("n", "u1"), ("v", "<i4", (3,))])
        face_record["n"] = 3
        face_record["v"] = faces
        parts.append(face_record.tobytes())
    return b"".join(parts)


def _numeric_code(dtype: np.dtype) -> str:
    code = dtype.str[1:]
    if code in _NAMES:
        return code
    return "f8" if dtype.kind == "f" else ("i4" if dtype.kind in "bi" else "u4")
