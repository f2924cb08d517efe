"""Small E57 files for tests, and hostile ones made from them by rewriting their XML section.

ASTM E2807 lays a file out in pages of 1024 bytes: 1020 bytes of the logical stream, then the CRC-32C
(Castagnoli) of those bytes, big-endian. The 48-byte header at the start holds the file's physical length,
the XML section's physical offset and logical length, and the page size. pye57 (libE57Format) writes the
XML last, so a rewritten XML replaces the end of the logical stream and the file is paged anew.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from functools import cache
from pathlib import Path

import numpy as np

PAGE = 1024
PAYLOAD = PAGE - 4
_HEADER = struct.Struct("<8sIIQQQQ")  # signature, major, minor, file length, xml offset, xml length, page size


@cache
def _table() -> tuple[int, ...]:
    rows = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0x82F63B78 if c & 1 else c >> 1
        rows.append(c)
    return tuple(rows)


def crc32c(data: bytes) -> int:
    table, crc = _table(), 0xFFFFFFFF
    for byte in data:
        crc = table[(crc ^ byte) & 0xFF] ^ (crc >> 8)
    return crc ^ 0xFFFFFFFF


def logical_offset(physical: int) -> int:
    return physical // PAGE * PAYLOAD + physical % PAGE


def physical_offset(logical: int) -> int:
    return logical // PAYLOAD * PAGE + logical % PAYLOAD


def write_e57(path: Path, scans: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]) -> Path:
    """An E57 file of ``scans``: (name, points (N, 3), quaternion w x y z, translation)."""
    import pye57

    e57 = pye57.E57(str(path), mode="w")
    for name, points, rotation, translation in scans:
        data = {f"cartesian{a}": np.ascontiguousarray(points[:, k]) for k, a in enumerate("XYZ")}
        e57.write_scan_raw(data, name=name, rotation=rotation, translation=translation)
    e57.close()
    return path


def xml_of(data: bytes) -> str:
    _, _, _, _, offset, length, _ = _HEADER.unpack_from(data)
    logical = b"".join(data[k : k + PAYLOAD] for k in range(0, len(data), PAGE))
    start = logical_offset(offset)
    return logical[start : start + length].decode("utf-8")


def with_xml(data: bytes, edit: Callable[[str], str]) -> bytes:
    """The E57 file ``data`` with its XML section replaced by ``edit(xml)``, paged and checksummed anew."""
    signature, major, minor, _, offset, length, page = _HEADER.unpack_from(data)
    logical = bytearray(b"".join(data[k : k + PAYLOAD] for k in range(0, len(data), PAGE)))
    start = logical_offset(offset)
    assert start + length <= len(logical)
    xml = edit(logical[start : start + length].decode("utf-8")).encode("utf-8")
    logical[start:] = xml
    logical += bytes(-len(logical) % PAYLOAD)
    pages = len(logical) // PAYLOAD
    _HEADER.pack_into(logical, 0, signature, major, minor, pages * PAGE, offset, len(xml), page)
    out = bytearray()
    for k in range(pages):
        payload = bytes(logical[k * PAYLOAD : (k + 1) * PAYLOAD])
        out += payload + crc32c(payload).to_bytes(4, "big")
    return bytes(out)
