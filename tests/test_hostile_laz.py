"""Issue #25: a LAZ whose header and chunk table agree on a lie (the header's count and the LASzip record's
fixed chunk size both raised, so the table "holds" every point claimed) is exit 2 naming the file and the
count, under an address-space limit of 1.5 GB: the decoder costs the points the data hold, not those claimed."""

from __future__ import annotations

import resource
import struct
import subprocess
import sys

import numpy as np
import pytest

from .conftest import SAMPLE_DATA

laspy = pytest.importorskip("laspy")
pytest.importorskip("lazrs")

ADDRESS_SPACE = 3 << 29  # 1.5 GB: the claims below need 1 GB, 10 GB and 136 GB of point records


def _honest_laz(path, points: int = 1000):
    rng = np.random.default_rng(0)
    xyz = rng.uniform(0, 10, size=(points, 3))
    header = laspy.LasHeader(point_format=3, version="1.2")
    header.scales, header.offsets = np.full(3, 0.001), np.zeros(3)
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz.T
    las.intensity = np.arange(points, dtype=np.uint16)
    las.write(str(path))
    return path


def _consistent_lie(honest, path, claimed: int):
    """The header's legacy point count and the LASzip VLR's chunk size both set to ``claimed``."""
    data = bytearray(honest.read_bytes())
    position, vlrs = struct.unpack_from("<H", data, 94)[0], struct.unpack_from("<I", data, 100)[0]
    for _ in range(vlrs):
        record_id, length = struct.unpack_from("<HH", data, position + 18)
        if record_id == 22204:  # laszip encoded: compressor, coder, version (4 bytes), options, chunk size
            struct.pack_into("<I", data, position + 54 + 12, claimed)
        position += 54 + length
    struct.pack_into("<I", data, 107, claimed)
    path.write_bytes(bytes(data))
    return path


def _limited() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))


def _run(*args: object) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "pointalign", *[str(a) for a in args]]
    return subprocess.run(command, capture_output=True, text=True, preexec_fn=_limited, timeout=300)


@pytest.mark.parametrize("claimed", [30_000_000, 300_000_000, 4_000_000_000])
def test_a_laz_whose_header_and_chunk_table_agree_on_a_lie_is_refused_in_bounded_memory(tmp_path, claimed):
    lie = _consistent_lie(_honest_laz(tmp_path / "honest.laz"), tmp_path / "lie.laz", claimed)
    for args in (["info", lie], ["align", lie, tmp_path / "honest.laz", "-o", tmp_path / "out.ply", "-q"]):
        done = _run(*args)
        assert done.returncode == 2, (args, done.returncode, done.stderr)
        assert "Traceback" not in done.stderr and done.stderr.count("\n") == 1, done.stderr
        assert "lie.laz: " in done.stderr and f"{claimed} points" in done.stderr, done.stderr
        if claimed < 4_000_000_000:  # a fixed chunk of 4e9 points: lazrs allocates it and aborts, in its child
            assert f"LAZ header: {claimed} points, but its compressed data end before that" in done.stderr
        assert "memory" not in done.stderr, done.stderr  # the lie is named, not the limit it ran into
    assert not (tmp_path / "out.ply").exists()


def test_a_lie_of_three_hundred_million_says_how_few_the_data_hold(tmp_path):
    lie = _consistent_lie(_honest_laz(tmp_path / "honest.laz"), tmp_path / "lie.laz", 300_000_000)
    done = _run("info", lie)
    said = "LAZ header: 300000000 points, but its compressed data end before that (after fewer than 65536"
    assert said in done.stderr, done.stderr


def test_an_honest_laz_reads_as_laspy_reads_it(tmp_path):
    from pointalign.io.clouds.formats import read_cloud

    honest = _honest_laz(tmp_path / "honest.laz", points=70_000)  # two chunks of the decoder, one of LASzip's
    cloud = read_cloud(str(honest))
    expected = laspy.read(str(honest))
    assert np.array_equal(cloud.points, np.column_stack([expected.x, expected.y, expected.z]))
    assert np.array_equal(cloud.attributes["intensity"], np.asarray(expected.intensity))
    assert cloud.extras["las_header"].point_count == 70_000
    assert (SAMPLE_DATA / "scan_a.ply").exists()
