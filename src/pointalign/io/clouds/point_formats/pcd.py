"""PCD (Point Cloud Library): ascii, binary and binary_compressed (LZF), any fields."""

from __future__ import annotations

import struct

import numpy as np

from ....errors import InputError
from ...files import InputInfo
from ..cloud import Cloud, eight_bit_colours
from .ascii_numbers import number_rows

_TYPE = {
    ("F", 4): "f4",
    ("F", 8): "f8",
    ("I", 1): "i1",
    ("I", 2): "i2",
    ("I", 4): "i4",
    ("I", 8): "i8",
    ("U", 1): "u1",
    ("U", 2): "u2",
    ("U", 4): "u4",
    ("U", 8): "u8",
}
_HEADER_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")


# LZF's densest code is a 3-byte back reference that copies 264 bytes: no stream expands more than 88-fold.
LZF_MAX_RATIO = 88


def lzf_decompress(data: bytes, expected: int) -> bytes:
    """LZF (liblzf) decompression, as PCL writes binary_compressed data, of exactly ``expected`` bytes.

    liblzf itself (the python-lzf package) when it is importable; this loop otherwise. Either stops as
    soon as the output would pass ``expected``: a damaged or hostile stream costs no more than that."""
    try:
        import lzf
    except ImportError:
        return _lzf_python(data, expected)
    out = lzf.decompress(data, expected) if expected else b""
    if out is None or len(out) != expected:
        raise ValueError(f"corrupt LZF stream, or one that does not expand to the {expected} bytes the header says")
    return bytes(out)


def _lzf_python(data: bytes, expected: int) -> bytes:
    """The pure-Python LZF decoder, the fallback of ``lzf_decompress``."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        if len(out) > expected:
            raise ValueError(f"LZF data expands past the {expected} bytes the header says")
        ctrl = data[i]
        i += 1
        if ctrl < 32:  # a literal run of ctrl + 1 bytes
            out += data[i : i + ctrl + 1]
            i += ctrl + 1
        else:  # a back reference
            length = ctrl >> 5
            if length == 7:
                length += data[i]
                i += 1
            start = len(out) - ((ctrl & 0x1F) << 8) - data[i] - 1
            i += 1
            if start < 0:
                raise ValueError("corrupt LZF stream (reference before the start)")
            size, distance = length + 2, len(out) - start
            if distance >= size:
                out += out[start : start + size]
            else:  # the copy overlaps itself: it repeats the last `distance` bytes
                out += (out[start:] * (size // distance + 1))[:size]
    if len(out) != expected:
        raise ValueError(f"LZF data expands to {len(out)} bytes, the header says {expected}")
    return bytes(out)


def _parse_header(path: str, data: bytes) -> tuple[dict[str, list[str]], int]:
    header: dict[str, list[str]] = {}
    offset = 0
    for number in range(1, 64):
        end = data.find(b"\n", offset)
        if end < 0:
            raise InputError(f"{path}: PCD header ends before its DATA line")
        line = data[offset:end].decode("ascii", errors="replace").strip()
        offset = end + 1
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        if key.upper() not in _HEADER_KEYS:
            raise InputError(f"{path}: PCD header line {number}: unexpected {line!r}")
        header[key.upper()] = values
        if key.upper() == "DATA":
            return header, offset
    raise InputError(f"{path}: not a PCD file (no DATA line in its header)")


def _check_numbers(
    path: str, fields: list[str], counts: list[int], width: int | None, height: int, points: int, size: int
) -> None:
    """Header numbers that can be true of a file of ``size`` bytes: every field named once, counts of at
    least 1 (x, y and z exactly 1), WIDTH x HEIGHT = POINTS, and no more values than the file has bytes."""
    named = [f for f in fields if f != "_"]
    for name in named:
        if named.count(name) > 1:
            raise InputError(f"{path}: PCD header names the field {name!r} twice")
    for name, count in zip(fields, counts, strict=False):
        if count < 1 or count > size:
            raise InputError(f"{path}: PCD field {name!r} has COUNT {count} (expected 1 or more, within the file)")
        if name in ("x", "y", "z") and count != 1:
            raise InputError(f"{path}: PCD field {name!r} has COUNT {count}; a coordinate has COUNT 1")
    if points < 0 or (width is not None and width < 0) or height < 0:
        raise InputError(f"{path}: PCD header: negative WIDTH, HEIGHT or POINTS")
    if width is not None and width * height != points:
        raise InputError(f"{path}: PCD header: WIDTH {width} x HEIGHT {height} is not POINTS {points}")
    if points > size:
        raise InputError(f"{path}: truncated: the header promises {points} points in a file of {size} bytes")


def _dtype(path: str, header: dict[str, list[str]], size: int) -> tuple[np.dtype, int]:
    try:
        fields = header["FIELDS"]
        sizes = [int(s) for s in header["SIZE"]]
        types = header["TYPE"]
        counts = [int(c) for c in header.get("COUNT", ["1"] * len(fields))]
        width = int(header["WIDTH"][0]) if "WIDTH" in header else None
        height = int(header["HEIGHT"][0]) if "HEIGHT" in header else 1
        points = int(header["POINTS"][0]) if "POINTS" in header else None
        if points is None:
            points = width * height if width is not None else int(header["POINTS"][0])
    except (KeyError, ValueError, IndexError):
        raise InputError(f"{path}: PCD header lacks FIELDS, SIZE, TYPE or POINTS") from None
    _check_numbers(path, fields, counts, width, height, points, size)
    if not (len(fields) == len(sizes) == len(types) == len(counts)):
        raise InputError(f"{path}: PCD header: FIELDS, SIZE, TYPE and COUNT have different lengths")
    spec = []
    for name, size, kind, count in zip(fields, sizes, types, counts, strict=True):
        code = _TYPE.get((kind.upper(), size))
        if code is None:
            raise InputError(f"{path}: PCD field {name!r} has unsupported TYPE {kind} SIZE {size}")
        name = name if name != "_" else f"_pad{len(spec)}"
        spec.append((name, "<" + code, (count,)) if count > 1 else (name, "<" + code))
    return np.dtype(spec), points


def read_pcd(path: str, data: bytes, digest: str) -> Cloud:
    header, offset = _parse_header(path, data)
    dtype, count = _dtype(path, header, len(data))
    mode = header["DATA"][0].lower() if header.get("DATA") else ""
    if not {"x", "y", "z"} <= set(dtype.names or ()):
        raise InputError(f"{path}: PCD fields have no x, y, z (found {', '.join(dtype.names or ())})")
    extras: dict[str, object] = {}
    if mode == "ascii":
        records, extras = _read_ascii(path, data, offset, count, dtype)
    elif mode == "binary":
        if offset + count * dtype.itemsize > len(data):
            held = (len(data) - offset) // dtype.itemsize
            raise InputError(f"{path}: truncated: the header promises {count} points, the file holds {held}")
        records = np.frombuffer(data, dtype=dtype, count=count, offset=offset)
    elif mode == "binary_compressed":
        if offset + 8 > len(data):
            raise InputError(f"{path}: truncated: no compressed block after the header")
        compressed, uncompressed = struct.unpack("<II", data[offset : offset + 8])
        if uncompressed != count * dtype.itemsize:
            raise InputError(
                f"{path}: binary_compressed data declares {uncompressed} bytes, {count} points take "
                f"{count * dtype.itemsize}"
            )
        if uncompressed > compressed * LZF_MAX_RATIO + 32:
            raise InputError(
                f"{path}: binary_compressed data: {compressed} compressed bytes cannot expand to {uncompressed}"
            )
        block = data[offset + 8 : offset + 8 + compressed]
        if len(block) < compressed:
            raise InputError(f"{path}: truncated: the compressed block is {len(block)} of {compressed} bytes")
        try:
            raw = lzf_decompress(block, uncompressed)
        except (ValueError, IndexError) as exc:
            raise InputError(f"{path}: damaged binary_compressed data ({exc})") from None
        records = np.empty(count, dtype=dtype)
        position = 0
        for name in dtype.names:  # type: ignore[union-attr]
            field = dtype[name]
            size = field.itemsize * count
            if position + size > len(raw):
                raise InputError(f"{path}: binary_compressed data is shorter than {count} points")
            records[name] = np.frombuffer(raw, dtype=field, count=count, offset=position)
            position += size
    else:
        raise InputError(f"{path}: unknown PCD DATA type {mode!r}")
    if count == 0:
        raise InputError(f"{path}: the PCD file has no points")
    columns = [records[a] for a in ("x", "y", "z")]
    if all(column.ndim == 1 for column in columns):  # each column converted into place: no float64 temporaries
        points = np.empty((count, 3))
        for k, column in enumerate(columns):
            points[:, k] = column
    else:
        points = np.column_stack([column.astype(np.float64) for column in columns])
    attributes = {
        name: np.ascontiguousarray(records[name])
        for name in dtype.names  # type: ignore[union-attr]
        if name not in ("x", "y", "z") and not name.startswith("_pad")
    }
    _unpack_colour(attributes)
    coordinate = np.dtype(dtype["x"].str[1:])
    return Cloud(points, attributes, None, InputInfo(path, f"pcd ({mode})", count, digest), coordinate, extras)


def _read_ascii(
    path: str, data: bytes, offset: int, count: int, dtype: np.dtype
) -> tuple[np.ndarray, dict[str, object]]:
    """Records of an ascii body and where each point stands (``lines``, ``columns``) for messages."""
    first_line = data[:offset].count(b"\n") + 1
    widths = _widths(dtype)
    width = sum(widths)
    starts = dict(zip(dtype.names, np.cumsum([0, *widths[:-1]]), strict=True))  # type: ignore[arg-type]
    columns = [int(starts[a]) + 1 for a in "xyz"]
    body = data[offset:]
    blank_lines = b"\n\n" in body or b"\n\r\n" in body or b"\n \n" in body
    table = None if blank_lines else number_rows(body, count, width)
    if table is not None:  # the common, clean file: numpy's C parser, every row on its own line
        return _records(table, dtype, count), {"lines": first_line + np.arange(count), "columns": columns}
    numbered = [(n, line.split()) for n, line in enumerate(body.splitlines(), first_line) if line.strip()]
    if len(numbered) < count:
        raise InputError(f"{path}: truncated: the header promises {count} points, the file holds {len(numbered)}")
    numbered = numbered[:count]
    for line, row in numbered:
        if len(row) != width:
            raise InputError(f"{path}: line {line}: expected {width} values, found {len(row)}")
    try:
        table = np.array([row for _, row in numbered], dtype=np.float64)
    except ValueError:
        raise _not_a_number(path, numbered) from None
    return _records(table, dtype, count), {"lines": np.array([line for line, _ in numbered]), "columns": columns}


def _widths(dtype: np.dtype) -> list[int]:
    return [int(np.prod(dtype[n].shape or (1,))) for n in dtype.names]  # type: ignore[union-attr]


def _records(table: np.ndarray, dtype: np.dtype, count: int) -> np.ndarray:
    records = np.empty(count, dtype=dtype)
    column = 0
    for name, k in zip(dtype.names, _widths(dtype), strict=True):  # type: ignore[arg-type]
        records[name] = table[:, column] if k == 1 else table[:, column : column + k]
        column += k
    return records


def _not_a_number(path: str, numbered: list[tuple[int, list[bytes]]]) -> InputError:
    for line, row in numbered:
        for column, token in enumerate(row, start=1):
            try:
                float(token)
            except ValueError:
                found = token.decode(errors="replace")
                return InputError(f"{path}: line {line}, column {column}: expected a number, found {found!r}")
    return InputError(f"{path}: PCD ascii data holds a value that is not a number")


_CHANNELS = ("red", "green", "blue")


def _unpack_colour(attributes: dict[str, np.ndarray]) -> None:
    """PCL packs a colour into one 4-byte field, ``rgb`` (usually typed float) or ``rgba``, as 0xAARRGGBB.
    Open3D and CloudCompare unpack it into channels, and so does this, so that colours reach PLY or LAS."""
    for name in ("rgb", "rgba"):
        packed = attributes.get(name)
        if packed is None or packed.ndim != 1 or packed.dtype.itemsize != 4 or any(c in attributes for c in _CHANNELS):
            continue
        word = np.ascontiguousarray(packed).view(np.uint32)
        del attributes[name]
        for channel, shift in zip(_CHANNELS, (16, 8, 0), strict=True):
            attributes[channel] = ((word >> shift) & 255).astype(np.uint8)
        if name == "rgba":
            attributes["alpha"] = (word >> 24).astype(np.uint8)
        return


def _packed_colour(cloud: Cloud) -> tuple[str, np.ndarray] | None:
    """The colour channels as PCL's packed field: ``rgb`` float bits, or ``rgba`` uint32 with alpha; None
    when they are not 8-bit colours (they are then kept as fields of their own)."""
    colours = eight_bit_colours(cloud.attributes)
    if colours is None:
        return None
    r, g, b = (colours[:, k].astype(np.uint32) for k in range(3))
    word = (r << 16) | (g << 8) | b
    if colours.shape[1] == 4:
        return "rgba", word | (colours[:, 3].astype(np.uint32) << 24)
    return "rgb", word.view(np.float32)


def pcd_holds(values: np.ndarray) -> bool:
    """PCD fields are numeric, one value or a fixed COUNT of them per point."""
    return values.dtype.kind in "biuf" and values.ndim in (1, 2)


def pcd_bytes(cloud: Cloud) -> bytes:
    """PCD with x, y, z and every numeric attribute: binary, except when the coordinates are float64, which are
    written ``DATA ascii`` (shortest round-trip text), the one float64 layout that Open3D's legacy reader
    (``open3d.io.read_point_cloud``, 0.20) reads: it returns binary and binary_compressed float64 PCD as zeros."""
    coordinate = cloud.coordinate_dtype if cloud.coordinate_dtype.kind == "f" else np.dtype(np.float64)
    spec = [(a, "<" + coordinate.str[1:]) for a in ("x", "y", "z")]
    kept = {k: v for k, v in cloud.attributes.items() if pcd_holds(v)}
    colour = _packed_colour(cloud)
    if colour is not None:  # the channels travel as one packed field, as PCL and Open3D write them
        kept = {k: v for k, v in kept.items() if k not in (*_CHANNELS, "alpha")}
        kept[colour[0]] = colour[1]
    for name, values in kept.items():
        code = "<" + values.dtype.str[1:]
        spec.append((name, code, (values.shape[1],)) if values.ndim == 2 else (name, code))
    records = np.empty(cloud.count, dtype=spec)
    for i, a in enumerate(("x", "y", "z")):
        records[a] = cloud.points[:, i]
    for name, values in kept.items():
        records[name] = values
    fields, sizes, types, counts = [], [], [], []
    for name in records.dtype.names:  # type: ignore[union-attr]
        base = records.dtype[name].base
        fields.append(name)
        sizes.append(str(base.itemsize))
        types.append({"f": "F", "i": "I", "u": "U", "b": "U"}[base.kind])
        counts.append(str(int(np.prod(records.dtype[name].shape or (1,)))))
    header = (
        "# .PCD v0.7 - Point Cloud Data file format (written by pointalign)\nVERSION 0.7\n"
        f"FIELDS {' '.join(fields)}\nSIZE {' '.join(sizes)}\nTYPE {' '.join(types)}\nCOUNT {' '.join(counts)}\n"
        f"WIDTH {cloud.count}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {cloud.count}\n"
    )
    if coordinate.itemsize == 8:
        return header.encode() + b"DATA ascii\n" + _ascii_body(records)
    return header.encode() + b"DATA binary\n" + records.tobytes()


def _ascii_body(records: np.ndarray) -> bytes:
    """One line a point, fields in header order, each number in the shortest text that reads back to it."""
    import io

    import polars as pl

    columns: dict[str, np.ndarray] = {}
    for name in records.dtype.names:  # type: ignore[union-attr]
        values = records[name]
        if values.ndim == 1:
            columns[name] = values
        else:
            for k in range(values.shape[1]):
                columns[f"{name}_{k}"] = values[:, k]
    buffer = io.BytesIO()
    pl.DataFrame(columns).write_csv(buffer, separator=" ", include_header=False)
    return buffer.getvalue()
