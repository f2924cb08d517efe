"""A small COPC file written for the tests (laspy reads COPC but cannot write it; PDAL/untwine are not
installed): LAS 1.4 point format 6, the COPC info VLR first, one LAZ chunk per octree node (lazrs's
variable-size chunks) and the hierarchy as an EVLR, as the COPC 1.0 specification lays them out.
The root node holds every ``stride``-th point, the eight level-1 nodes the rest by octant."""

from __future__ import annotations

import io
import struct
from pathlib import Path

import laspy
import lazrs
import numpy as np


def write_copc(path: Path, points: np.ndarray, stride: int = 8) -> tuple[int, int]:
    """Write ``points`` as a two-level COPC; (points in the root node, points in all)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    center, halfsize = (lo + hi) / 2.0, float((hi - lo).max()) / 2.0 + 1e-3
    root = np.zeros(len(points), dtype=bool)
    root[::stride] = True
    octant = ((points > center) * np.array([1, 2, 4])).sum(axis=1)
    nodes = [((0, 0, 0, 0), np.flatnonzero(root))]
    for k in range(8):
        members = np.flatnonzero(~root & (octant == k))
        if members.size:
            nodes.append(((1, k & 1, (k >> 1) & 1, (k >> 2) & 1), members))
    order = np.concatenate([m for _, m in nodes])

    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = np.full(3, 0.001)
    header.offsets = np.floor(lo)
    header.vlrs.append(laspy.VLR(user_id="copc", record_id=1, description="copc info", record_data=bytes(160)))
    las = laspy.LasData(header)
    las.x, las.y, las.z = points[order, 0], points[order, 1], points[order, 2]
    las.intensity = (np.arange(len(points)) % 60000).astype(np.uint16)[order]
    plain = io.BytesIO()
    las.write(plain)
    data = bytearray(plain.getvalue())
    offset_to_points = struct.unpack_from("<I", data, 96)[0]
    record = struct.unpack_from("<H", data, 105)[0]
    records = bytes(data[offset_to_points : offset_to_points + record * len(points)])

    vlr = lazrs.LazVlr.new_for_compression(6, 0, use_variable_size_chunks=True)
    laszip = struct.pack("<H16sHH32s", 0, b"laszip encoded", 22204, len(vlr.record_data()), b"lazrs")
    laszip += bytes(vlr.record_data())
    head = data[:offset_to_points] + laszip
    head[104] |= 0x80  # compressed
    struct.pack_into("<I", head, 96, len(head))  # offset to point data
    struct.pack_into("<I", head, 100, struct.unpack_from("<I", head, 100)[0] + 1)  # number of VLRs
    with open(path, "w+b") as handle:
        handle.write(head)
        compressor = lazrs.LasZipCompressor(handle, vlr)
        start = 0
        for number, (_, members) in enumerate(nodes):
            if number:
                compressor.finish_current_chunk()
            compressor.compress_many(records[start * record : (start + members.size) * record])
            start += members.size
        compressor.done()
        handle.seek(len(head))
        sizes = lazrs.read_chunk_table(handle, vlr)
        entries = b""
        position = len(head) + 8
        for (key, members), (count, size) in zip(nodes, sizes, strict=True):
            assert count == members.size
            entries += struct.pack("<4iQii", *key, position, size, count)
            position += size
        handle.seek(0, io.SEEK_END)
        evlr_start = handle.tell()
        handle.write(struct.pack("<H16sHQ32s", 0, b"copc", 1000, len(entries), b"copc hierarchy") + entries)
        spacing = 2 * halfsize / 128
        info = struct.pack("<3d2d2Q2d", *center, halfsize, spacing, evlr_start + 60, len(entries), 0.0, 0.0)
        info += bytes(160 - len(info))
        handle.seek(235)
        handle.write(struct.pack("<QI", evlr_start, 1))
        copc_at = struct.unpack_from("<H", head, 94)[0] + 54  # the first VLR's data, after its 54-byte header
        handle.seek(copc_at)
        handle.write(info)
    return int(root.sum()), len(points)
