"""LAS/LAZ header numbers checked against the file before a decoder sees them, and LAZ decoded in a
child process: a damaged chunk table makes lazrs (Rust) try to allocate tens of gigabytes and abort
the whole process (SIGABRT, no message), which no ``except`` can catch. In a child, an abort or an
exhausted address space is one file's error (exit 2), and a batch goes on with its other rows."""

from __future__ import annotations

import math
import resource
import struct
import sys

from ....errors import InputError

_HEADER = struct.Struct("<4s20xBB68xHIIBHI20x3d3d")  # LAS 1.0-1.4 public header, fields used here
# The records are decoded in chunks of DECODE_CHUNK points and written out as they come: a header and a
# chunk table that agree on a lie (3e8 points, a chunk "of" 3e8 in a 6 KB file) cost the points the data
# really hold, not the points claimed, and the decoder says how many it had when the data ran out.
_DECODE = (
    "import io, sys, laspy\n"
    "copc = ('CopcInfoVlr', 'CopcHierarchyVlr')\n"  # a COPC's octree records describe its LAZ chunks only
    "def kept(records):\n"
    "    return type(records)(v for v in records if type(v).__name__ not in copc)\n"
    "out, decoded = io.BytesIO(), 0\n"
    "with laspy.open(io.BytesIO(sys.stdin.buffer.read())) as reader:\n"
    "    header = reader.header\n"
    "    header.vlrs = kept(header.vlrs)\n"
    "    if header.evlrs:\n"
    "        header.evlrs = kept(header.evlrs)\n"
    "    with laspy.open(out, mode='w', header=header, do_compress=False, closefd=False) as writer:\n"
    "        try:\n"
    "            for points in reader.chunk_iterator({CHUNK}):\n"
    "                writer.write_points(points)\n"
    "                decoded += len(points)\n"
    "        except Exception:\n"
    "            sys.stderr.write(f'{DECODED} {decoded}\\n')\n"
    "            raise\n"
    "sys.stdout.buffer.write(out.getbuffer())\n"
)
_DECODED = "pointalign-decoded-points"  # the child's last count before the data ran out, on its stderr
DECODE_CHUNK = 65_536  # 2 MB of records or less at a time; laspy's per-chunk cost is negligible at this size
_GIB = 1 << 30


def check_las_header(path: str, data: bytes, kind: str) -> tuple[int, int]:
    """(points, bytes of the uncompressed point records) the header declares, refused when they cannot
    be true of ``data``: offsets past the end, a zero or non-finite scale, more point records than bytes."""
    if len(data) < _HEADER.size:
        raise InputError(f"{path}: cannot read the {kind} file (truncated: {len(data)} bytes, shorter than its header)")
    (signature, major, minor, header_size, offset, vlrs, _, record, legacy) = _HEADER.unpack_from(data)[:9]
    scales = _HEADER.unpack_from(data)[9:12]
    if signature != b"LASF":
        raise InputError(f"{path}: not a {kind} file (it does not start with 'LASF')")
    points = legacy
    if (major, minor) >= (1, 4) and len(data) >= 255:
        points = struct.unpack_from("<Q", data, 247)[0] or legacy
        evlr_start, evlrs = struct.unpack_from("<QI", data, 235)
        if evlrs and (evlr_start > len(data) or evlrs * 60 > len(data) - evlr_start):
            raise InputError(
                f"{path}: {kind} header: {evlrs} extended VLRs at byte {evlr_start} cannot fit in "
                f"the {len(data)}-byte file"
            )
    if not header_size <= offset <= len(data):
        raise InputError(f"{path}: {kind} header: point data offset {offset} is outside the {len(data)}-byte file")
    if vlrs * 54 > offset - header_size:
        raise InputError(f"{path}: {kind} header: {vlrs} VLRs cannot fit before the point data at byte {offset}")
    if not all(math.isfinite(s) and s != 0 for s in scales):
        raise InputError(f"{path}: {kind} header: scale factors {scales} (each must be a non-zero number)")
    compressed = is_compressed(data)
    if record == 0 and points:
        raise InputError(f"{path}: {kind} header: point record length 0")
    if not compressed and points * record > len(data) - offset:
        held = (len(data) - offset) // max(record, 1)
        raise InputError(f"{path}: truncated: the header promises {points} points, the file holds {held}")
    if compressed:
        _check_chunk_table(path, data, offset, kind)
        capacity = _chunk_capacity(data, header_size, offset, vlrs)
        if capacity is not None and points > capacity:
            raise InputError(
                f"{path}: {kind} header: {points} points, but its chunk table holds at most {capacity}"
            )
    return points, points * record


def is_compressed(data: bytes) -> bool:
    """LAZ sets bit 7 (or 6) of the point format byte."""
    return len(data) > 104 and bool(data[104] & 0xC0)


def _check_chunk_table(path: str, data: bytes, offset: int, kind: str) -> None:
    """LAZ point data starts with the chunk table's offset; the table starts with its version and number of
    chunks. Each chunk holds at least one byte, so there are no more chunks than bytes of point data."""
    if offset + 8 > len(data):
        raise InputError(f"{path}: truncated: no LAZ chunk table offset after the header")
    table = struct.unpack_from("<q", data, offset)[0]
    if table == -1:  # written by a stream that could not seek back: lazrs finds the table at the end
        return
    if not offset + 8 <= table <= len(data) - 8:
        raise InputError(f"{path}: {kind} chunk table offset {table} is outside the {len(data)}-byte file")
    chunks = struct.unpack_from("<I", data, table + 4)[0]
    if chunks > table - offset - 8 + 1:
        raise InputError(f"{path}: {kind} chunk table declares {chunks} chunks in {table - offset - 8} bytes of points")


class _View:
    """A file-like window on bytes or an mmap, read without copying the whole file (for lazrs)."""

    def __init__(self, data: bytes) -> None:
        self.data, self.position = memoryview(data), 0

    def seek(self, position: int, whence: int = 0) -> int:
        base = (0, self.position, len(self.data))[whence]
        self.position = max(0, base + position)
        return self.position

    def tell(self) -> int:
        return self.position

    def read(self, size: int = -1) -> bytes:
        end = len(self.data) if size is None or size < 0 else min(len(self.data), self.position + size)
        block = bytes(self.data[self.position : end])
        self.position = max(self.position, end)
        return block

    def readinto(self, buffer) -> int:  # type: ignore[no-untyped-def]
        block = self.read(len(buffer))
        buffer[: len(block)] = block
        return len(block)


def _chunk_capacity(data: bytes, header_size: int, offset: int, vlrs: int) -> int | None:
    """The most points the LAZ chunk table can hold (its chunks' point counts; a fixed-size chunk counts
    as full), so that a header claiming 3e8 points in a small file is refused before a decoder allocates
    them; None when the table cannot be read here (it is then the decoder's to refuse)."""
    try:
        import lazrs
    except ImportError:
        return None
    position, laszip = header_size, None
    for _ in range(vlrs):
        if position + 54 > offset:
            break
        user, record_id, length = struct.unpack_from("<2x16sHH", data, position)
        if user.rstrip(b"\0") == b"laszip encoded" and record_id == 22204:
            laszip = bytes(data[position + 54 : position + 54 + length])
            break
        position += 54 + length
    if laszip is None:
        return None
    try:
        view = _View(data)
        view.seek(offset)
        table = lazrs.read_chunk_table(view, lazrs.LazVlr(laszip))
    except Exception:  # lazrs's own errors on a damaged table: left to the decoder, which names them
        return None
    if table is None:
        return None
    return int(sum(int(count) for count, _ in table))


def _limit(address_space: int):  # type: ignore[no-untyped-def]
    def apply() -> None:
        _, hard = resource.getrlimit(resource.RLIMIT_AS)
        limit = address_space if hard == resource.RLIM_INFINITY else min(address_space, hard)
        resource.setrlimit(resource.RLIMIT_AS, (limit, hard))

    return apply


def decompress_laz(path: str, data: bytes, uncompressed: int, declared: int) -> bytes:
    """The LAS bytes of a LAZ file of ``declared`` points, decoded by laspy/lazrs in a child process with a
    bounded address space."""
    import subprocess  # here, not at the top: every cloud read imports this module, few decode a LAZ file

    # The decoder needs the records, laspy's arrays and a copy or two of them, plus the interpreter.
    address_space = max(2 * _GIB, 2 * _GIB + 6 * uncompressed + 2 * len(data))
    try:
        done = subprocess.run(
            [sys.executable, "-c", _DECODE.replace("{DECODED}", _DECODED).replace("{CHUNK}", str(DECODE_CHUNK))],
            input=data,
            capture_output=True,
            preexec_fn=_limit(address_space),
            check=False,
        )
    except OSError as exc:
        raise InputError(f"{path}: cannot start the LAZ decoder ({exc.strerror or exc})") from None
    if done.returncode != 0:
        said = done.stderr.decode(errors="replace")
        lines = [line for line in said.strip().splitlines() if not line.startswith(_DECODED)]
        decoded = [int(line.split()[1]) for line in said.splitlines() if line.startswith(_DECODED + " ")]
        if decoded and decoded[-1] < declared:  # a lie that header and chunk table told together
            reason = lines[-1] if lines else "no message"
            raise InputError(
                f"{path}: LAZ header: {declared} points, but its compressed data end before that "
                f"(after fewer than {decoded[-1] + DECODE_CHUNK}; {reason})"
            )
        if done.returncode < 0 or not lines:
            reason = f"the decoder was killed by signal {-done.returncode}" if done.returncode < 0 else "no message"
            reason += f"; the header declares {declared} points"
        else:
            reason = lines[-1]
            if "memory" in done.stderr.decode(errors="replace").lower():
                reason = f"the decoder ran out of memory: {reason}"
        raise InputError(f"{path}: cannot read the LAZ file, it is damaged ({reason})")
    return done.stdout
