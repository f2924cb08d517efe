"""An E57 file's header and XML section checked before libE57Format sees them (ASTM E2807).

libE57Format parses the whole XML section (Xerces) when the file is opened, in time that grows with its
nesting (30,000 levels: 12 s; 100,000: no end), and pye57 allocates every point a scan's XML declares
before reading one; a pose it cannot parse (``inf``, ``abc``) it reads as 0. So, from the file's bytes:
the header's page size must be E57's; the XML section is at most ``MAX_XML_BYTES`` and ``MAX_XML_DEPTH``
levels deep (refused as soon as a level too many opens: expat streams, nothing recurses), with no DTD;
each scan's pose holds finite numbers and a rotation quaternion that is not zero; and each scan's declared
point count fits the file at the bits its record prototype takes. The reader then checks that the binary
section really held that many points (``checked_count``).

The file is a sequence of 1024-byte pages, each 1020 bytes of the logical stream and a CRC-32C that
libE57Format verifies; the header (48 bytes) gives the XML section's physical offset and logical length.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from xml.etree import ElementTree

from ....errors import InputError

MAX_XML_BYTES = 64 << 20  # the XML of thousands of scans is a few megabytes
MAX_XML_DEPTH = 64  # a standard E57 tree is about 8 deep (images2D's representations the deepest)
PAGE = 1024
_PAYLOAD = PAGE - 4
_HEADER = struct.Struct("<8sIIQQQQ")  # signature, major, minor, physical length, xml offset, xml length, page size


@dataclass(frozen=True)
class ScanDeclared:
    """What one scan's XML says: how messages name it (``scan 2 ('north')``) and its point count."""

    label: str
    points: int


def _logical(path: str, data: bytes, physical: int, length: int) -> bytes:
    """``length`` bytes of the logical stream from ``physical``, each page's checksum left out."""
    out = bytearray()
    at = physical
    while len(out) < length:
        end = at - at % PAGE + _PAYLOAD
        take = min(end - at, length - len(out))
        chunk = data[at : at + take]
        if len(chunk) < take:
            raise InputError(f"{path}: the E57 XML section runs past the end of the file (truncated)")
        out += chunk
        at = end + 4
    return bytes(out)


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _child(node: ElementTree.Element, name: str) -> ElementTree.Element | None:
    return next((c for c in node if _local(c.tag) == name), None)


def _xml(path: str, data: bytes) -> ElementTree.Element:
    if len(data) < _HEADER.size or not data.startswith(b"ASTM-E57"):
        raise InputError(f"{path}: not an E57 file (it does not start with 'ASTM-E57')")
    _, _, _, _, offset, xml_length, page = _HEADER.unpack_from(data)
    if page != PAGE:
        raise InputError(f"{path}: the E57 header says pages of {page} bytes (E57 pages are {PAGE})")
    if xml_length > MAX_XML_BYTES:
        raise InputError(f"{path}: the E57 XML section is {xml_length} bytes, more than {MAX_XML_BYTES} bytes")
    if offset % PAGE >= _PAYLOAD or offset < _HEADER.size:
        raise InputError(f"{path}: the E57 XML section ({xml_length} bytes at {offset}) lies outside the file")
    text = _logical(path, data, offset, xml_length)
    if b"<!DOCTYPE" in text or b"<!ENTITY" in text:
        raise InputError(f"{path}: the E57 XML section declares a DTD or entities (refused)")
    parser = ElementTree.XMLPullParser(events=("start", "end"))
    depth, root = 0, None
    try:
        for at in range(0, len(text), 1 << 16):
            parser.feed(text[at : at + (1 << 16)])
            for event, element in parser.read_events():
                depth += 1 if event == "start" else -1
                if depth > MAX_XML_DEPTH:
                    raise InputError(f"{path}: the E57 XML section nests more than {MAX_XML_DEPTH} levels (refused)")
                root = element if root is None else root
        parser.close()
    except ElementTree.ParseError as exc:
        raise InputError(f"{path}: the E57 XML section is not well-formed ({exc})") from None
    except LookupError as exc:  # expat asks Python for the declaration's encoding: an unknown name
        raise InputError(f"{path}: the E57 XML section declares an encoding Python does not know ({exc})") from None
    assert root is not None  # close() raised otherwise
    return root


def _number(path: str, scan: str, where: str, node: ElementTree.Element | None) -> float:
    """A Float or Integer node's value (empty: 0, as E57 defines), refused unless a finite number."""
    if node is None:
        return 0.0
    text = (node.text or "").strip()
    try:
        value = float(text) if text else 0.0
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise InputError(f"{path}: {scan}: the pose's {where} is {text!r}, not a finite number")
    return value


def _check_pose(path: str, scan: str, pose: ElementTree.Element | None) -> None:
    if pose is None:
        return
    translation = _child(pose, "translation")
    if translation is not None:
        for axis in "xyz":
            _number(path, scan, f"translation {axis}", _child(translation, axis))
    rotation = _child(pose, "rotation")
    if rotation is not None:
        q = [_number(path, scan, f"rotation {axis}", _child(rotation, axis)) for axis in "wxyz"]
        if not any(q):
            raise InputError(f"{path}: {scan}: the pose's rotation quaternion is zero, not a rotation")


def _bits(node: ElementTree.Element) -> int:
    """Bits one record takes in the binary section, at least (a prototype node's fields, summed)."""
    kind = node.get("type", "")
    if kind == "Float":
        return 32 if node.get("precision") == "single" else 64
    if kind in ("Integer", "ScaledInteger"):
        try:
            low, high = int(node.get("minimum", -(2**63))), int(node.get("maximum", 2**63 - 1))
        except ValueError:
            return 0  # libE57Format names the damage
        return max(high - low, 0).bit_length()
    return sum(_bits(child) for child in node)  # a Structure (or Vector) of fields


def check_e57(path: str, data: bytes) -> list[ScanDeclared]:
    """The scans an E57 file declares, its header and XML checked (InputError naming the file and scan)."""
    root = _xml(path, data)
    data3d = _child(root, "data3D")
    scans: list[ScanDeclared] = []
    for index, node in enumerate(data3d if data3d is not None else []):
        name_node = _child(node, "name")
        name = (name_node.text or "").strip() if name_node is not None else ""
        scan = f"scan {index + 1}" + (f" ({name!r})" if name else "")
        _check_pose(path, scan, _child(node, "pose"))
        points = _child(node, "points")
        if points is None:
            raise InputError(f"{path}: {scan} has no points")
        try:
            count = int(points.get("recordCount", ""))
        except ValueError:
            raise InputError(f"{path}: {scan}: recordCount {points.get('recordCount')!r} is not a count") from None
        prototype = _child(points, "prototype")
        bits = _bits(prototype) if prototype is not None else 0
        if count < 0 or count * max(bits, 1) > 8 * len(data):
            raise InputError(
                f"{path}: {scan} declares {count} points of {bits} bits, more than the file's {len(data)} bytes hold"
            )
        scans.append(ScanDeclared(scan, count))
    return scans


def checked_count(path: str, scan: ScanDeclared, read: int) -> None:
    """The points libE57Format read from a scan's binary section are the ones its XML declared (it reads
    what the section holds and leaves the rest of pye57's buffers as they were allocated)."""
    if read != scan.points:
        raise InputError(
            f"{path}: {scan.label}: the XML declares {scan.points} points, its binary section holds {read}"
        )
