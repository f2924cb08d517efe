"""Declared CRSs: ``info`` shows a LAS file's CRS, scales, offsets and point format; the result document's
``inputs[]`` carry ``crs`` (only when declared); two inputs in different CRSs get a warning."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pointalign.io.clouds.formats import read_cloud

from .conftest import SAMPLE_DATA

laspy = pytest.importorskip("laspy")
pyproj = pytest.importorskip("pyproj")


def _las(path, points, epsg=None, version="1.4", point_format=6):
    header = laspy.LasHeader(point_format=point_format, version=version)
    header.scales = np.full(3, 1e-6)
    header.offsets = np.floor(points.min(axis=0))
    if epsg is not None:
        header.add_crs(pyproj.CRS.from_epsg(epsg))
    las = laspy.LasData(header)
    las.x, las.y, las.z = points[:, 0], points[:, 1], points[:, 2]
    las.write(str(path))
    return path


@pytest.fixture(scope="module")
def scans(tmp_path_factory):
    folder = tmp_path_factory.mktemp("crs")
    a = read_cloud(str(SAMPLE_DATA / "scan_a.ply")).points
    b = read_cloud(str(SAMPLE_DATA / "scan_b.ply")).points
    return {
        "a_utm33": _las(folder / "a_utm33.las", a, 32633),
        "b_utm33": _las(folder / "b_utm33.las", b, 32633),
        "b_etrs": _las(folder / "b_etrs.las", b, 25833),
        "b_geotiff": _las(folder / "b_geotiff.las", b, 25833, version="1.2", point_format=1),
        "b_none": _las(folder / "b_none.las", b),
    }


def test_info_shows_the_crs_scale_offset_and_point_format(cli, scans):
    run = cli("info", scans["a_utm33"], "--json")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["crs"]["epsg"] == 32633 and doc["crs"]["name"] == "WGS 84 / UTM zone 33N"
    assert doc["crs"]["source"] == "wkt" and doc["crs"]["label"] == "EPSG:32633 (WGS 84 / UTM zone 33N)"
    assert doc["las"]["point_format"] == 6 and doc["las"]["version"] == "1.4"
    assert doc["las"]["scale"] == [1e-6] * 3 and len(doc["las"]["offset"]) == 3
    text = cli("info", scans["a_utm33"])
    assert text.code == 0 and "EPSG:32633" in text.out and "point format 6" in text.out and "1e-06" in text.out


def test_info_reads_geotiff_keys(cli, scans):
    doc = json.loads(cli("info", scans["b_geotiff"], "--json").out)
    assert doc["crs"]["source"] == "geotiff" and doc["crs"]["epsg"] == 25833
    assert doc["las"]["point_format"] == 1 and doc["las"]["version"] == "1.2"
    assert json.loads(cli("info", scans["b_none"], "--json").out)["crs"] is None


def test_different_crs_warn_and_the_inputs_carry_them(cli, scans):
    run = cli("check", scans["a_utm33"], scans["b_etrs"], "--json")
    assert run.code in (0, 3), run.err
    doc = json.loads(run.out)
    assert [i["crs"]["epsg"] for i in doc["inputs"]] == [32633, 25833]
    assert "different coordinate reference systems" in run.err
    assert "EPSG:32633 (WGS 84 / UTM zone 33N)" in run.err and "EPSG:25833 (ETRS89 / UTM zone 33N)" in run.err
    assert any("different coordinate reference systems" in w for w in doc["warnings"])
    # WKT against GeoTIFF keys of another code: compared by EPSG code
    run = cli("check", scans["a_utm33"], scans["b_geotiff"], "-q", "--json")
    assert any("different coordinate reference systems" in w for w in json.loads(run.out)["warnings"])


def test_align_warns_on_different_crs(cli, scans):
    run = cli("align", scans["a_utm33"], scans["b_etrs"], "--json")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert "different coordinate reference systems" in run.err
    assert [i["crs"]["epsg"] for i in doc["inputs"]] == [32633, 25833]


def test_same_or_undeclared_crs_do_not_warn(cli, scans):
    for other in ("b_utm33", "b_none"):
        run = cli("check", scans["a_utm33"], scans[other], "--json")
        assert run.code in (0, 3), run.err
        assert "coordinate reference systems" not in run.err
    doc = json.loads(cli("check", SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply", "--json", "-q").out)
    assert all("crs" not in i for i in doc["inputs"])  # the key is there only when a file declares one


def _e57_with_crs(path, points, crs_text, monkeypatch):
    """pye57 writes an empty coordinateMetadata: give it ``crs_text`` (a WKT or an EPSG code, E57 8.4.1)."""
    pye57 = pytest.importorskip("pye57")
    from pye57 import e57 as pye57_module

    real = pye57_module.libe57.StringNode
    with monkeypatch.context() as patch:
        patch.setattr(pye57_module.libe57, "StringNode", lambda imf, value: real(imf, value or crs_text))
        e57 = pye57.E57(str(path), mode="w")
        columns = {f"cartesian{a}": np.ascontiguousarray(points[:, k]) for k, a in enumerate("XYZ")}
        e57.write_scan_raw(columns, name="scan")
        e57.close()
    return path


def test_e57_coordinate_metadata_is_its_crs(cli, scans, tmp_path, monkeypatch):
    points = read_cloud(str(SAMPLE_DATA / "scan_b.ply")).points
    e57 = _e57_with_crs(tmp_path / "b.e57", points, "EPSG:25833", monkeypatch)
    doc = json.loads(cli("info", e57, "--json").out)
    assert doc["crs"]["epsg"] == 25833 and doc["crs"]["source"] == "e57"
    run = cli("check", scans["a_utm33"], e57, "--json")
    assert run.code in (0, 3), run.err
    assert "different coordinate reference systems" in run.err
    assert json.loads(run.out)["inputs"][1]["crs"]["epsg"] == 25833
