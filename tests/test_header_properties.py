"""Property tests of the header parsers (issue #11): any header either parses to a consistent layout or
raises InputError; nothing else escapes, and nothing is allocated past what the file can hold."""

from __future__ import annotations

import struct

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pointalign.errors import InputError
from pointalign.io.clouds.point_formats.pcd import _dtype, _parse_header, read_pcd
from pointalign.io.clouds.point_formats.ply import _TYPES, _header, read_ply
from pointalign.io.clouds.survey_formats.las_guard import check_las_header

SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
COUNTS = st.one_of(st.integers(-3, 40), st.sampled_from([2**31, 2**32 - 1, 10**11, 2**63, 10**20]))
TYPE_NAMES = st.sampled_from([*_TYPES, "list", "bogus", ""])
NAMES = st.sampled_from(["x", "y", "z", "vertex", "face", "n", "vertex_indices", "intensity", "_"])


@st.composite
def ply_files(draw):
    lines = ["ply", "format " + draw(st.sampled_from(["ascii", "binary_little_endian", "binary_big_endian", "x"]))]
    lines += ["comment " + draw(st.sampled_from(["", "end_header", "hello"]))] * draw(st.integers(0, 1))
    for _ in range(draw(st.integers(0, 3))):
        lines.append(f"element {draw(NAMES)} {draw(COUNTS)}")
        for _ in range(draw(st.integers(0, 5))):
            if draw(st.booleans()):
                lines.append(f"property {draw(TYPE_NAMES)} {draw(NAMES)}")
            else:
                lines.append(f"property list {draw(TYPE_NAMES)} {draw(TYPE_NAMES)} {draw(NAMES)}")
    lines.append("end_header")
    body = draw(st.one_of(st.binary(max_size=200), st.sampled_from([b"0 0 0\n1 1 1\n3 0 1 0\n", b"\xff" * 64])))
    return ("\n".join(lines) + "\n").encode() + body


@SETTINGS
@given(ply_files())
def test_any_ply_header_parses_consistently_or_raises_input_error(data):
    try:
        fmt, elements, body = _header("f.ply", data)
    except InputError:
        return
    assert fmt in ("ascii", "binary_little_endian", "binary_big_endian")
    assert 0 <= body <= len(data)
    names = [e.name for e in elements]
    assert len(names) == len(set(names))
    for element in elements:
        props = [p.name for p in element.properties]
        assert len(props) == len(set(props)) and element.count >= 0
        assert element.count <= len(data) - body + 1  # every record takes at least a byte
        if element.name == "vertex":
            assert not element.has_lists


@SETTINGS
@given(ply_files())
def test_any_ply_file_reads_or_raises_input_error(data):
    try:
        cloud = read_ply("f.ply", data, "")
    except InputError:
        return
    assert cloud.points.shape == (cloud.count, 3) and cloud.count >= 1
    if cloud.faces is not None:
        assert cloud.faces.shape[1] == 3 and cloud.faces.min() >= 0 and cloud.faces.max() < cloud.count


PCD_NUMBER = st.one_of(st.integers(-2, 12), st.sampled_from([999999999999, 2**32, 10**11]))


@st.composite
def pcd_files(draw):
    n = draw(st.integers(1, 5))
    fields = draw(st.lists(st.sampled_from(["x", "y", "z", "i", "rgb", "_"]), min_size=n, max_size=n))
    if draw(st.booleans()):
        fields = ["x", "y", "z", *fields[3:]]
    width = len(fields) + draw(st.integers(-1, 1))
    sizes = [str(draw(st.sampled_from([1, 2, 4, 8, 3, 0]))) for _ in range(width)]
    types = [draw(st.sampled_from(["F", "I", "U", "Q"])) for _ in range(width)]
    counts = [str(draw(PCD_NUMBER)) for _ in range(width)]
    points = draw(PCD_NUMBER)
    w = draw(st.one_of(st.just(points), PCD_NUMBER))
    mode = draw(st.sampled_from(["ascii", "binary", "binary_compressed", "other"]))
    header = (
        f"VERSION 0.7\nFIELDS {' '.join(fields)}\nSIZE {' '.join(sizes)}\nTYPE {' '.join(types)}\n"
        f"COUNT {' '.join(counts)}\nWIDTH {w}\nHEIGHT 1\nPOINTS {points}\nDATA {mode}\n"
    ).encode()
    body = draw(st.one_of(st.binary(max_size=300), st.just(b"0 0 0\n1 2 3\n4 5 6\n")))
    return header + body


@SETTINGS
@given(pcd_files())
def test_any_pcd_header_parses_consistently_or_raises_input_error(data):
    try:
        header, offset = _parse_header("f.pcd", data)
        dtype, count = _dtype("f.pcd", header, len(data))
    except InputError:
        return
    assert 0 < offset <= len(data)
    assert 0 <= count <= len(data)
    assert dtype.names is not None and len(set(dtype.names)) == len(dtype.names)
    for name in ("x", "y", "z"):
        if name in dtype.names:
            assert dtype[name].shape == ()


@SETTINGS
@given(pcd_files())
def test_any_pcd_file_reads_or_raises_input_error(data):
    try:
        cloud = read_pcd("f.pcd", data, "")
    except InputError:
        return
    assert cloud.points.shape == (cloud.count, 3) and cloud.count >= 1


LAS_NUMBER = st.one_of(st.integers(0, 400), st.sampled_from([2**16 - 1, 2**32 - 1, 10**9]))


@st.composite
def las_headers(draw):
    data = bytearray(b"LASF" + bytes(371))
    data[24], data[25] = 1, draw(st.integers(0, 5))
    struct.pack_into("<H", data, 94, draw(st.sampled_from([227, 375, 0, 1000])))
    struct.pack_into("<I", data, 96, draw(LAS_NUMBER))
    struct.pack_into("<I", data, 100, draw(LAS_NUMBER))
    data[104] = draw(st.sampled_from([0, 1, 6, 0x86, 0x40]))
    struct.pack_into("<H", data, 105, draw(st.sampled_from([0, 20, 30, 34])))
    struct.pack_into("<I", data, 107, draw(LAS_NUMBER))
    struct.pack_into(
        "<3d", data, 131, *draw(st.lists(st.sampled_from([0.0, 0.001, -1.0, np.nan, np.inf]), min_size=3, max_size=3))
    )
    struct.pack_into("<QI", data, 235, draw(LAS_NUMBER), draw(st.integers(0, 3)))
    struct.pack_into("<Q", data, 247, draw(LAS_NUMBER))
    return bytes(data) + draw(st.binary(max_size=200))


@SETTINGS
@given(las_headers())
def test_any_las_header_is_consistent_or_raises_input_error(data):
    try:
        _, size = check_las_header("f.las", data, "LAS")
    except InputError:
        return
    offset = struct.unpack_from("<I", data, 96)[0]
    assert offset <= len(data)
    assert all(np.isfinite(s) and s != 0 for s in struct.unpack_from("<3d", data, 131))
    if not data[104] & 0xC0:
        assert size <= len(data) - offset
