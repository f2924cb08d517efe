"""LAS -> LAS keeps the CRS, the VLRs and the EVLRs (PDAL's forward=all), and says when a move makes the CRS untrue."""

from __future__ import annotations

import numpy as np
import pytest

from .conftest import random_rotation

laspy = pytest.importorskip("laspy")

WKT = (
    'PROJCS["WGS 84 / UTM zone 33N",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563]],'
    'PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]],PROJECTION["Transverse_Mercator"],'
    'PARAMETER["central_meridian",15],UNIT["metre",1],AUTHORITY["EPSG","32633"]]'
)


def _las_with_crs(path, rng):
    from laspy.vlrs.known import WktCoordinateSystemVlr
    from laspy.vlrs.vlrlist import VLRList

    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = [0.001] * 3
    header.offsets = [500000.0, 4100000.0, 0.0]
    header.vlrs.append(WktCoordinateSystemVlr(WKT))
    header.vlrs.append(laspy.VLR(user_id="pointalign_test", record_id=7, description="a note", record_data=b"hello"))
    evlr = laspy.VLR(user_id="pointalign_test", record_id=9, description="big", record_data=b"x" * 99)
    header.evlrs = VLRList([evlr])
    header.global_encoding.wkt = True
    header.system_identifier = "TEST SCANNER"
    las = laspy.LasData(header)
    points = rng.uniform(0, 100, (500, 3)) + np.array([500000.0, 4100000.0, 0.0])
    las.x, las.y, las.z = points[:, 0], points[:, 1], points[:, 2]
    las.intensity = rng.integers(0, 65535, 500).astype(np.uint16)
    las.write(str(path))
    return path


def _transform(path, rotation):
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = [12.5, -3.25, 0.75]
    np.savetxt(path, m, fmt="%.17g")
    return path


@pytest.mark.parametrize("ext", ["las", "laz"])
def test_las_to_las_keeps_crs_vlrs_and_evlrs(cli, tmp_path, rng, ext):
    source = _las_with_crs(tmp_path / "scan.las", rng)
    shift = _transform(tmp_path / "shift.txt", np.eye(3))
    out = tmp_path / f"moved.{ext}"
    run = cli("apply", shift, source, "-o", out)
    assert run.code == 0, run.err
    assert "CRS" not in run.err  # a pure translation stays in the CRS: nothing to warn about
    written = laspy.read(str(out))
    header = written.header
    assert header.global_encoding.wkt
    wkt = [v for v in header.vlrs if v.user_id == "LASF_Projection" and v.record_id == 2112]
    assert len(wkt) == 1 and wkt[0].string.rstrip("\0") == WKT
    custom = [v for v in header.vlrs if v.user_id == "pointalign_test"]
    assert [(v.record_id, bytes(v.record_data)) for v in custom] == [(7, b"hello")]
    assert [(v.record_id, len(v.record_data)) for v in header.evlrs] == [(9, 99)]
    assert header.system_identifier.rstrip("\0") == "TEST SCANNER"
    original = laspy.read(str(source))
    assert np.allclose(np.asarray(written.x) - np.asarray(original.x), 12.5, atol=1e-3)
    assert np.array_equal(np.asarray(written.intensity), np.asarray(original.intensity))


def test_a_rotation_warns_that_the_crs_no_longer_describes_the_points(cli, tmp_path, rng):
    source = _las_with_crs(tmp_path / "scan.las", rng)
    turn = _transform(tmp_path / "turn.txt", random_rotation(rng, 3))
    run = cli("apply", turn, source, "-o", tmp_path / "turned.las")
    assert run.code == 0, run.err
    assert "WGS 84 / UTM zone 33N" in run.err and "no longer describes" in run.err
    header = laspy.read(str(tmp_path / "turned.las")).header
    assert any(v.record_id == 2112 for v in header.vlrs)  # kept (forward=all), with the warning
    run = cli("apply", turn, source, "-o", tmp_path / "turned.ply")
    assert run.code == 0 and "has no place for the input's CRS" in run.err


def test_align_output_las_keeps_the_sources_records(cli, tmp_path, rng):
    source = _las_with_crs(tmp_path / "scan.las", rng)
    shift = _transform(tmp_path / "shift.txt", np.eye(3))
    target = tmp_path / "reference.las"
    assert cli("apply", shift, source, "-o", target, "-q").code == 0
    out = tmp_path / "aligned.las"
    run = cli("align", source, target, "--pairing", "nearest", "--init", shift, "-o", out)
    assert run.code == 0, run.err
    header = laspy.read(str(out)).header
    assert header.global_encoding.wkt and any(v.record_id == 2112 for v in header.vlrs)
    assert [v.record_id for v in header.evlrs] == [9]
