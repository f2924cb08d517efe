"""Hostile and broken input files (issue #11): every reader bounded, every failure exit 2 naming the file."""

from __future__ import annotations

import json
import os
import struct

import numpy as np
import pytest

from pointalign.io.clouds.point_formats.pcd import _lzf_python, lzf_decompress

from .conftest import SAMPLE_DATA, run_process

XYZ = b"property float x\nproperty float y\nproperty float z\n"


def _refused(cli, path, fragment: str) -> None:
    run = cli("info", path)
    assert run.code == 2, (run.code, run.err)
    assert str(path) in run.err and fragment.lower() in run.err.lower(), run.err
    assert "Traceback" not in run.err


# -- 3: non-regular inputs ------------------------------------------------------------------------------------


@pytest.mark.parametrize("what", ["device", "symlink", "fifo"])
@pytest.mark.parametrize("use", ["cloud", "pairs", "transform", "manifest"])
def test_non_regular_inputs_are_refused(cli, tmp_path, what, use):
    name = {"cloud": "c.ply", "pairs": "p.csv", "transform": "T.txt", "manifest": "m.csv"}[use]
    path = tmp_path / name
    if what == "device":
        path = "/dev/zero"
    elif what == "symlink":
        os.symlink("/dev/zero", path)
    else:
        os.mkfifo(path)  # no writer: reading it would block for ever
    good = SAMPLE_DATA / "scan_a.ply"
    args = {
        "cloud": ("align", path, good),
        "pairs": ("align", path),
        "transform": ("apply", path, good, "-o", tmp_path / "out.ply"),
        "manifest": ("batch", path),
    }[use]
    run = cli(*args)
    assert run.code == 2, run.err
    if what != "device" or use not in ("cloud", "transform"):  # /dev/zero's missing extension is refused first
        assert "not a regular file" in run.err, run.err
    assert not (tmp_path / "out.ply").exists()


def test_gltf_buffer_that_is_a_device_is_refused(cli, tmp_path):
    os.symlink("/dev/zero", tmp_path / "buffer.bin")
    gltf = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": "buffer.bin", "byteLength": 36}],
        "bufferViews": [{"buffer": 0, "byteLength": 36}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "max": [1, 1, 1], "min": [0, 0, 0]}
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "mode": 0}]}],
        "nodes": [{"mesh": 0}],
        "scenes": [{"nodes": [0]}],
    }
    import json

    path = tmp_path / "m.gltf"
    path.write_text(json.dumps(gltf))
    run = cli("info", path)
    assert run.code == 2, run.err
    assert "regular file" in run.err or "escapes" in run.err, run.err


# -- 2, 7, 8, 14: PLY ---------------------------------------------------------------------------------------


def _ply(fmt: str, header: bytes, body: bytes) -> bytes:
    return b"ply\nformat " + fmt.encode() + b" 1.0\n" + header + b"end_header\n" + body


def test_ply_negative_list_counts_do_not_hang(cli, tmp_path):
    path = tmp_path / "hang.ply"
    header = b"element vertex 1\n" + XYZ + b"element face 4000000000\nproperty list char uchar vertex_indices\n"
    path.write_bytes(_ply("binary_little_endian", header, struct.pack("<3f", 0, 0, 0) + b"\xff" * 100))
    _refused(cli, path, "face")


@pytest.mark.parametrize(
    ("name", "header", "body", "fragment"),
    [
        ("dup.ply", b"element vertex 1\n" + XYZ + b"property float x\n", b"0 0 0 0\n", "twice"),
        ("listvertex.ply", b"element vertex 1\n" + XYZ + b"property list uchar int n\n", b"0 0 0 0\n", "list"),
        ("huge.ply", b"element vertex 100000000000\n" + XYZ, b"0 0 0\n", "promises 100000000000"),
        (
            "floatface.ply",
            b"element vertex 3\n" + XYZ + b"element face 1\nproperty list uchar float vertex_indices\n",
            b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
            "integers",
        ),
        (
            "bigindex.ply",
            b"element vertex 3\n" + XYZ + b"element face 1\nproperty list uchar int vertex_indices\n",
            b"0 0 0\n1 0 0\n0 1 0\n3 0 1 99999999999999999999\n",
            "vertex numbers",
        ),
        (
            "twoindex.ply",
            b"element vertex 3\n" + XYZ + b"element face 1\nproperty list uchar int vertex_indices\n",
            b"0 0 0\n1 0 0\n0 1 0\n2 0 1\n",
            "face",
        ),
        (
            "negativeface.ply",
            b"element vertex 3\n" + XYZ + b"element face 1\nproperty list uchar int vertex_indices\n",
            b"0 0 0\n1 0 0\n0 1 0\n3 0 -1 2\n",
            "vertex -1",
        ),
    ],
)
def test_malformed_ascii_ply_exit_2(cli, tmp_path, name, header, body, fragment):
    path = tmp_path / name
    path.write_bytes(_ply("ascii", header, body))
    _refused(cli, path, fragment)


@pytest.mark.parametrize("k", [0, 2])
def test_binary_faces_of_fewer_than_3_indices_exit_2(cli, tmp_path, k):
    path = tmp_path / "faces.ply"
    header = b"element vertex 3\n" + XYZ + b"element face 2\nproperty list uchar int vertex_indices\n"
    face = struct.pack("<B", k) + struct.pack(f"<{k}i", *range(k))
    path.write_bytes(_ply("binary_little_endian", header, np.eye(3, dtype="<f4").tobytes() + face * 2))
    _refused(cli, path, f"{k} vertex indices")


def test_ten_million_empty_faces_are_refused_quickly(cli, tmp_path):
    path = tmp_path / "empty_faces.ply"
    header = b"element vertex 3\n" + XYZ + b"element face 10000000\nproperty list uchar int vertex_indices\n"
    path.write_bytes(_ply("binary_little_endian", header, np.eye(3, dtype="<f4").tobytes() + b"\0" * 10_000_000))
    _refused(cli, path, "0 vertex indices")


def test_uint_list_count_of_0xffffffff_exit_2(cli, tmp_path):
    path = tmp_path / "ffff.ply"
    header = b"element vertex 3\n" + XYZ + b"element face 2\nproperty list uint int vertex_indices\n"
    body = np.eye(3, dtype="<f4").tobytes() + struct.pack("<I3i", 3, 0, 1, 2) + struct.pack("<I", 0xFFFFFFFF)
    path.write_bytes(_ply("binary_little_endian", header, body))
    _refused(cli, path, "truncated")


def test_end_header_in_a_comment_is_not_the_end(cli, tmp_path):
    path = tmp_path / "comment.ply"
    header = b"comment the end_header line follows\nelement vertex 3\n" + XYZ
    path.write_bytes(_ply("ascii", header, b"0 0 0\n1 0 0\n0 1 0\n"))
    run = cli("info", path, "--json")
    assert run.code == 0, run.err
    assert '"points": 3' in run.out


# -- 5, 8, 12: PCD ------------------------------------------------------------------------------------------


def _pcd(fields: str, size: str, kind: str, count: str, width: int, points: int, data: str, body: bytes) -> bytes:
    return (
        f"VERSION 0.7\nFIELDS {fields}\nSIZE {size}\nTYPE {kind}\nCOUNT {count}\nWIDTH {width}\nHEIGHT 1\n"
        f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\nDATA {data}\n"
    ).encode() + body


ROWS = b"0 0 0\n1 0 0\n0 1 0\n"


@pytest.mark.parametrize(
    ("name", "content", "fragment"),
    [
        ("negative.pcd", _pcd("x y z", "4 4 4", "F F F", "1 1 1", -3, -3, "ascii", ROWS), "negative"),
        ("count0.pcd", _pcd("x y z i", "4 4 4 4", "F F F F", "1 1 1 0", 3, 3, "ascii", ROWS), "COUNT 0"),
        ("countneg.pcd", _pcd("x y z i", "4 4 4 4", "F F F F", "1 1 1 -2", 3, 3, "ascii", ROWS), "COUNT -2"),
        ("counthuge.pcd", _pcd("x y z i", "4 4 4 4", "F F F F", "1 1 1 999999999999", 3, 3, "ascii", ROWS), "COUNT"),
        ("wh.pcd", _pcd("x y z", "4 4 4", "F F F", "1 1 1", 5, 3, "ascii", ROWS), "WIDTH 5"),
        ("x3.pcd", _pcd("x y z", "4 4 4", "F F F", "3 1 1", 3, 3, "ascii", ROWS), "COUNT 3"),
        ("dupfield.pcd", _pcd("x y z x", "4 4 4 4", "F F F F", "1 1 1 1", 3, 3, "ascii", ROWS), "twice"),
        ("points1e11.pcd", _pcd("x y z", "4 4 4", "F F F", "1 1 1", 10**11, 10**11, "ascii", ROWS), "promises"),
        (
            "claim.pcd",
            _pcd("x y z", "4 4 4", "F F F", "1 1 1", 2 * 10**9, 2 * 10**9, "binary_compressed", b"\0" * 40),
            "points",
        ),
    ],
)
def test_pcd_header_lies_exit_2(cli, tmp_path, name, content, fragment):
    path = tmp_path / name
    path.write_bytes(content)
    _refused(cli, path, fragment)


def _lzf_bomb(declared_points: int, expanded: int) -> bytes:
    """A run of zeros as LZF: one literal, then back references of 264 bytes (3 bytes each)."""
    stream = b"\x00\x00" + b"\xe0\xff\x00" * (expanded // 264)
    header = struct.pack("<II", len(stream), declared_points * 12)
    n = declared_points
    return _pcd("x y z", "4 4 4", "F F F", "1 1 1", n, n, "binary_compressed", header + stream)


def test_lzf_bomb_is_refused_before_it_expands(cli, tmp_path):
    path = tmp_path / "bomb.pcd"
    path.write_bytes(_lzf_bomb(1000, 40_000_000))  # 450 kB that would expand to 40 MB
    _refused(cli, path, "binary_compressed")


def test_lzf_stream_longer_than_declared_stops_at_the_declared_size():
    stream = b"\x00\x00" + b"\xe0\xff\x00" * 1000
    with pytest.raises(ValueError):
        lzf_decompress(stream, 12000)
    with pytest.raises(ValueError):
        _lzf_python(stream, 12000)


def test_compiled_and_python_lzf_agree():
    lzf = pytest.importorskip("lzf")
    rng = np.random.default_rng(0)
    raw = np.repeat(rng.normal(size=4000).astype("<f4"), 3).tobytes()
    packed = lzf.compress(raw)
    assert lzf_decompress(packed, len(raw)) == _lzf_python(packed, len(raw)) == raw


# -- 1, 12: LAS and LAZ -------------------------------------------------------------------------------------


def _las(tmp_path, name: str) -> bytes:
    laspy = pytest.importorskip("laspy")
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = [0.001] * 3
    las = laspy.LasData(header)
    rng = np.random.default_rng(1)
    las.x, las.y, las.z = rng.uniform(0, 10, size=(3, 5000))
    path = tmp_path / name
    las.write(str(path))
    return path.read_bytes()


def test_laz_with_a_shifted_chunk_table_exit_2_without_abort(tmp_path):
    data = _las(tmp_path, "good.laz")
    start = struct.unpack_from("<I", data, 96)[0]
    bad = tmp_path / "bad.laz"
    bad.write_bytes(data[:start] + data[start : start + 12] + data[start:])  # 12 bytes duplicated
    run = run_process("info", bad)
    assert run.code == 2, (run.code, run.err)
    assert str(bad) in run.err and "panicked" not in run.err and "Traceback" not in run.err


@pytest.mark.long
def test_laz_decoder_abort_is_one_files_error(tmp_path):
    """Past the header checks, damage inside a chunk reaches lazrs; whatever it does, the process lives."""
    data = bytearray(_las(tmp_path, "good.laz"))
    start = struct.unpack_from("<I", data, 96)[0]
    outcomes = set()
    for k in range(8):
        data2 = bytearray(data)
        for i in range(start + 8 + 37 * k, start + 8 + 37 * k + 16):
            data2[i] ^= 0xFF
        path = tmp_path / f"flip{k}.laz"
        path.write_bytes(bytes(data2))
        run = run_process("info", "-q", path)
        outcomes.add(run.code)
        assert run.code in (0, 2), (run.code, run.err)
        assert "Traceback" not in run.err and "panicked" not in run.err
    assert outcomes


def test_las_with_scale_zero_exit_2(cli, tmp_path):
    data = bytearray(_las(tmp_path, "good.las"))
    struct.pack_into("<d", data, 131, 0.0)
    path = tmp_path / "scale0.las"
    path.write_bytes(bytes(data))
    _refused(cli, path, "scale")


def test_las_point_count_past_the_file_exit_2(cli, tmp_path):
    data = bytearray(_las(tmp_path, "good.las"))
    struct.pack_into("<Q", data, 247, 10**12)
    path = tmp_path / "count.las"
    path.write_bytes(bytes(data))
    _refused(cli, path, "promises")


# -- 12: OFF ------------------------------------------------------------------------------------------------


def test_off_with_a_negative_vertex_count_exit_2(cli, tmp_path):
    path = tmp_path / "neg.off"
    path.write_bytes(b"OFF\n-3 0 0\n0 0 0\n1 0 0\n0 1 0\n")
    _refused(cli, path, "OFF")




# -- 7: memory bombs, under an address-space limit ------------------------------------------------------------


def _bombs(tmp_path):
    wide = tmp_path / "wide.csv"
    wide.write_bytes(b",".join([b"1"] * 5_000_000) + b"\n")  # 10 MB, one line of 5M cells
    faces = tmp_path / "faces.ply"
    header = b"element vertex 3\n" + XYZ + b"element face 10000000\nproperty list uchar int vertex_indices\n"
    faces.write_bytes(_ply("binary_little_endian", header, np.eye(3, dtype="<f4").tobytes() + b"\0" * 10_000_000))
    rows = tmp_path / "rows.ply"
    rows.write_bytes(_ply("ascii", b"element vertex 100000000000\n" + XYZ, b"0 0 0\n" * 1000))
    bomb = tmp_path / "bomb.pcd"
    bomb.write_bytes(_lzf_bomb(1000, 40_000_000))
    return [wide, faces, rows, bomb]


def test_small_files_cost_no_more_than_a_bounded_address_space(tmp_path):
    import resource
    import subprocess
    import sys

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))

    for path in _bombs(tmp_path):
        done = subprocess.run(
            [sys.executable, "-m", "pointalign", "info", str(path)],
            capture_output=True,
            text=True,
            preexec_fn=limit,
            timeout=300,
        )
        assert done.returncode == 2, (path.name, done.stderr)
        assert str(path) in done.stderr and "Traceback" not in done.stderr


def _shifted_laz(tmp_path) -> bytes:
    data = _las(tmp_path, "good.laz")
    start = struct.unpack_from("<I", data, 96)[0]
    return data[:start] + data[start : start + 12] + data[start:]  # the chunk table offset now points astray


def test_laz_decoder_abort_in_its_child_is_an_input_error(tmp_path):
    """Past the header checks (called directly here), lazrs aborts on this file: the child dies, not we."""
    from pointalign.errors import InputError
    from pointalign.io.clouds.survey_formats.las_guard import decompress_laz

    with pytest.raises(InputError, match="damaged"):
        decompress_laz("bad.laz", _shifted_laz(tmp_path), 5000 * 30, 5000)


def test_batch_survives_a_damaged_laz_row(cli, tmp_path):
    bad = tmp_path / "bad.laz"
    bad.write_bytes(_shifted_laz(tmp_path))
    rows = tmp_path / "m.jsonl"
    laz_row = {"name": "laz", "source": str(bad), "target": str(SAMPLE_DATA / "scan_b.ply")}
    pairs_row = {"name": "pairs", "pairs": str(SAMPLE_DATA / "control_points_3d.csv")}
    rows.write_text(json.dumps(laz_row) + "\n" + json.dumps(pairs_row) + "\n")
    results, junit = tmp_path / "r.jsonl", tmp_path / "j.xml"
    run = cli("batch", rows, "--results", results, "--junit", junit)
    assert run.code == 2, run.err
    records = {r["name"]: r for r in map(json.loads, results.read_text().splitlines())}
    assert records["laz"]["status"] == "error" and str(bad) in records["laz"]["error"]["message"]
    assert records["pairs"]["status"] == "ok"
    assert junit.exists()
