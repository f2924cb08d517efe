"""Clouds larger than memory (pipeline/out_of_core/registration.py): LAS/LAZ/COPC, binary PLY and PCD read in
chunks (a tiny chunk forced so that the chunked path runs on small files), voxelised while read, residuals of
every source point in chunks, the moved cloud written in chunks; bad headers exit 2; no partial output."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest

from .conftest import SAMPLE_DATA

laspy = pytest.importorskip("laspy")

from pointalign.io.clouds.formats import cloud_bytes, read_cloud  # noqa: E402
from pointalign.pipeline.out_of_core.grid import StreamingGrid  # noqa: E402

from .copc_writer import write_copc  # noqa: E402

SCANS = (SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply")
CHUNK = ("--chunk-points", "3000")
ALWAYS = ("--out-of-core", "always", "--chunk-points", "3000")


def _convert(folder: Path, ext: str) -> tuple[Path, Path]:
    paths = []
    for scan in SCANS:
        cloud = read_cloud(str(scan))
        path = folder / f"{scan.stem}.{ext}"
        if ext == "copc.laz":
            write_copc(path, cloud.points)
        else:
            path.write_bytes(cloud_bytes(str(path), cloud))
        paths.append(path)
    return paths[0], paths[1]


def _document(run) -> dict:  # type: ignore[no-untyped-def]
    assert run.code == 0, run.err
    document = json.loads(run.out)
    document.pop("timing_s")
    return document


def _without_out_of_core(document: dict) -> dict:
    document = json.loads(json.dumps(document))
    document["pairing_detail"].pop("out_of_core")
    return document


@pytest.mark.parametrize("ext", ["las", "laz", "ply", "pcd", "copc.laz"])
@pytest.mark.long
def test_chunked_reading_gives_the_in_memory_document(cli, tmp_path, ext):
    source, target = _convert(tmp_path, ext)
    memory = _document(cli("align", source, target, "--json", "-q", "--out-of-core", "never"))
    chunked = _document(cli("align", source, target, "--json", "-q", *ALWAYS))
    detail = chunked["pairing_detail"]["out_of_core"]
    assert detail["chunk_points"] == 3000 and detail["source"]["kept_as"] == "all"
    assert detail["source"]["copc"] is (ext == "copc.laz")
    assert "out_of_core" not in memory["pairing_detail"]
    assert _without_out_of_core(chunked) == memory
    assert memory["transform"]["rotation_angle_deg"] > 40  # the sample pair's 48-degree turn, found


def test_auto_goes_out_of_core_beyond_the_memory_budget(cli, tmp_path):
    source, target = _convert(tmp_path, "las")
    small = _document(cli("align", source, target, "--json", "-q", "--memory-budget", "4M", *CHUNK))
    assert small["pairing_detail"]["out_of_core"]["memory_budget"] == 4 << 20
    default = _document(cli("align", source, target, "--json", "-q"))
    assert "out_of_core" not in default["pairing_detail"]
    bad = cli("align", source, target, "--memory-budget", "lots")
    assert bad.code == 2 and "--memory-budget" in bad.err


@pytest.mark.long
def test_voxelised_while_reading_registers_and_measures_every_source_point(cli, tmp_path):
    source, target = _convert(tmp_path, "laz")
    memory = _document(cli("align", source, target, "--json", "-q", "--out-of-core", "never"))
    reduced = _document(cli("align", source, target, "--json", "-q", "--memory-budget", "8M", *ALWAYS))
    detail = reduced["pairing_detail"]["out_of_core"]
    for side, count in (("source", 20232), ("target", 22348)):
        assert detail[side]["kept_as"] == "grid" and detail[side]["points"] == count
        assert detail[side]["kept"] <= 10_000 and detail[side]["reading_voxel"] > 0
    assert reduced["inliers"]["total"] == 20232  # every source point's residual, not the kept ones'
    assert reduced["inliers"]["ratio"] > 0.5
    truth = np.loadtxt(SAMPLE_DATA / "scan_b_from_a_truth.txt")
    found = np.array(reduced["transform"]["matrix"])
    turn = np.degrees(np.arccos(np.clip((np.trace(found[:3, :3].T @ truth[:3, :3]) - 1) / 2, -1, 1)))
    assert turn < 0.5 and np.linalg.norm(found[:3, 3] - truth[:3, 3]) < 0.02
    assert reduced["residuals"]["rmse"] < 3 * memory["residuals"]["rmse"]


def test_copc_registers_on_its_first_octree_levels(cli, tmp_path):
    source, target = _convert(tmp_path, "copc.laz")
    run = cli("align", source, target, "--json", "-q", "--memory-budget", "12M", *ALWAYS)
    document = _document(run)
    kept = document["pairing_detail"]["out_of_core"]["source"]
    assert kept["kept_as"] == "copc_levels" and kept["copc_levels"] == 1 and kept["copc"] is True
    assert kept["kept"] == len(range(0, 20232, 8))  # the root node: every 8th point
    assert document["inliers"]["total"] == 20232
    assert document["transform"]["rotation_angle_deg"] > 40


def test_the_streaming_grid_is_a_one_pass_grid_at_its_final_cell(rng):
    points = rng.uniform(0, 10, (20_000, 3)) * np.array([1.0, 1.0, 0.05])
    grid = StreamingGrid(points.min(axis=0), 0.01, 2_000)
    for chunk in np.array_split(points, 13):
        grid.add(chunk)
    centroids = grid.centroids()
    assert 0 < centroids.shape[0] <= 2_000 and grid.level > 0
    cells = np.floor((points - points.min(axis=0)) / 0.01).astype(np.int64) >> grid.level
    _, inverse, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    expected = np.zeros((counts.size, 3))
    np.add.at(expected, inverse.ravel(), points)
    expected /= counts[:, None]
    order = np.lexsort(expected.T[::-1])
    assert np.allclose(centroids[np.lexsort(centroids.T[::-1])], expected[order], rtol=0, atol=1e-9)


@pytest.mark.parametrize("ext", ["las", "laz", "ply", "pcd", "csv"])
def test_apply_in_chunks_writes_the_in_memory_bytes(cli, tmp_path, ext):
    source, _ = _convert(tmp_path, "las")
    turn = SAMPLE_DATA / "scan_b_from_a_truth.txt"
    memory, chunked = tmp_path / f"memory.{ext}", tmp_path / f"chunked.{ext}"
    assert cli("apply", turn, source, "-o", memory, "--out-of-core", "never").code == 0
    run = cli("apply", turn, source, "-o", chunked, *ALWAYS)
    assert run.code == 0, run.err
    assert chunked.read_bytes() == memory.read_bytes()


def test_apply_in_chunks_keeps_a_las_inputs_crs_and_records(cli, tmp_path, rng):
    from laspy.vlrs.known import WktCoordinateSystemVlr

    header = laspy.LasHeader(point_format=6, version="1.4")
    header.vlrs.append(WktCoordinateSystemVlr('PROJCS["ETRS89 / UTM zone 32N"]'))
    header.vlrs.append(laspy.VLR(user_id="pointalign_test", record_id=7, description="note", record_data=b"hi"))
    header.scales, header.offsets = np.full(3, 0.001), np.array([500000.0, 5000000.0, 0.0])
    las = laspy.LasData(header)
    points = rng.uniform(0, 50, (7000, 3)) + header.offsets
    las.x, las.y, las.z = points[:, 0], points[:, 1], points[:, 2]
    las.intensity = rng.integers(0, 65535, 7000).astype(np.uint16)
    source = tmp_path / "utm.laz"
    las.write(str(source))
    shift = tmp_path / "shift.txt"
    shift.write_text("1 0 0 0.25\n0 1 0 -0.5\n0 0 1 1\n0 0 0 1\n")
    memory, chunked = tmp_path / "memory.laz", tmp_path / "chunked.laz"
    assert cli("apply", shift, source, "-o", memory, "--out-of-core", "never").code == 0
    assert cli("apply", shift, source, "-o", chunked, "--out-of-core", "always", "--chunk-points", "999").code == 0
    assert chunked.read_bytes() == memory.read_bytes()
    written = laspy.read(str(chunked))
    assert any(v.record_id == 2112 and "UTM zone 32N" in v.string for v in written.header.vlrs)
    assert any(v.user_id == "pointalign_test" for v in written.header.vlrs)
    assert np.array_equal(written.intensity, las.intensity)


def test_align_output_in_chunks_is_the_moved_source(cli, tmp_path):
    source, target = _convert(tmp_path, "ply")
    out, result = tmp_path / "aligned.las", tmp_path / "result.json"
    run = cli("align", source, target, "-q", "--memory-budget", "8M", *ALWAYS, "-o", out, "-t", result)
    assert run.code == 0, run.err
    again = tmp_path / "applied.las"
    assert cli("apply", result, source, "-o", again, "--out-of-core", "never").code == 0
    assert out.read_bytes() == again.read_bytes()
    assert len(laspy.read(str(out)).points) == 20232


def _bad_las(folder: Path, damage: str) -> Path:
    source, _ = _convert(folder, "laz" if damage == "laz_chunk" else "las")
    data = bytearray(source.read_bytes())
    if damage == "truncated":
        data = data[: len(data) - 1000]
    elif damage == "count":
        struct.pack_into("<Q", data, 247, 10**9)
        struct.pack_into("<I", data, 107, 0)
    elif damage == "scale":
        struct.pack_into("<d", data, 131, 0.0)
    elif damage == "laz_chunk":
        start = struct.unpack_from("<I", data, 96)[0] + 8
        data[start + 200 : start + 4000] = bytes(range(256)) * 14 + bytes(3800 - 256 * 14)
    source.write_bytes(bytes(data))
    return source


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        ("truncated", "truncated"),
        ("count", "header promises"),
        ("scale", "scale factors"),
        ("laz_chunk", "damaged"),
    ],
)
def test_a_damaged_las_is_exit_2_and_leaves_no_output(cli, tmp_path, damage, message):
    source = _bad_las(tmp_path, damage)
    _, target = _convert(tmp_path, "ply")
    out = tmp_path / "out" / "moved.las"
    out.parent.mkdir()
    run = cli("align", source, target, *ALWAYS, "-o", out)
    assert run.code == 2, run.err
    assert message in run.err and str(source) in run.err and "Traceback" not in run.err
    assert list(out.parent.iterdir()) == []


def test_damaged_ply_and_pcd_headers_are_exit_2(cli, tmp_path):
    source, target = _convert(tmp_path, "ply")
    data = source.read_bytes().replace(b"element vertex 20232", b"element vertex 90232")
    source.write_bytes(data)
    run = cli("align", source, target, "--out-of-core", "always")
    assert run.code == 2 and "truncated" in run.err and "90232" in run.err
    pcd, _ = _convert(tmp_path, "pcd")
    pcd.write_bytes(pcd.read_bytes().replace(b"POINTS 20232", b"POINTS 20299", 1))
    run = cli("align", pcd, target, "--out-of-core", "always")
    assert run.code == 2 and "WIDTH 20232 x HEIGHT 1 is not POINTS 20299" in run.err


def test_a_non_finite_point_is_named_by_its_place_in_the_file(cli, tmp_path):
    source, target = _convert(tmp_path, "ply")
    cloud = read_cloud(str(source))
    points = cloud.points.copy()
    points[7001, 1] = np.nan
    source.write_bytes(cloud_bytes(str(source), type(cloud)(points, cloud.attributes)))
    run = cli("align", source, target, *ALWAYS)
    assert run.code == 2 and "point 7002" in run.err and "--nan drop" in run.err
    dropped = _document(cli("align", source, target, "--json", "-q", *ALWAYS, "--nan", "drop"))
    assert dropped["dropped_rows"] == 1 and dropped["inliers"]["total"] == 20231


def test_an_encoding_that_changes_between_chunks_leaves_no_partial_output(cli, tmp_path):
    cloud = read_cloud(str(SCANS[0]))
    n = cloud.count
    colours = {c: np.where(np.arange(n) < 3000, 10.0, 10.5).astype(np.float32) for c in ("red", "green", "blue")}
    source = tmp_path / "colours.ply"
    source.write_bytes(cloud_bytes(str(source), type(cloud)(cloud.points, colours)))
    shift = tmp_path / "shift.txt"
    shift.write_text("1 0 0 1\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    run = cli("apply", shift, source, "-o", tmp_path / "moved.pcd", *ALWAYS)
    assert run.code == 2 and "points 3001-6000" in run.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["colours.ply", "shift.txt"]


def test_out_of_core_always_refuses_what_it_cannot_read_in_chunks(cli, tmp_path):
    run = cli("align", SAMPLE_DATA / "floor_scan_a.csv", SAMPLE_DATA / "floor_scan_b.csv", "--out-of-core", "always")
    assert run.code == 2 and "read whole" in run.err
    source, target = _convert(tmp_path, "las")
    run = cli("align", source, target, "--out-of-core", "always", "-o", tmp_path / "moved.e57")
    assert run.code == 2 and "written as" in run.err


def test_a_batch_row_out_of_core_writes_the_moved_source_in_chunks(cli, tmp_path):
    source, target = _convert(tmp_path, "las")
    manifest = tmp_path / "rows.csv"
    manifest.write_text(
        "source,target,output,transform_out,out_of_core,memory_budget,chunk_points\n"
        f"{source.name},{target.name},moved.las,T.json,always,8388608,3000\n"
    )
    results = tmp_path / "results.jsonl"
    run = cli("batch", manifest, "--results", results, "-q")
    assert run.code == 0, run.err
    document = json.loads(results.read_text().splitlines()[0])
    assert document["pairing_detail"]["out_of_core"]["source"]["kept_as"] == "grid"
    again = tmp_path / "again.las"
    assert cli("apply", tmp_path / "T.json", source, "-o", again, "--out-of-core", "never").code == 0
    assert (tmp_path / "moved.las").read_bytes() == again.read_bytes()


def test_the_summary_says_what_was_kept(cli, tmp_path):
    source, target = _convert(tmp_path, "las")
    run = cli("align", source, target, "--memory-budget", "8M", *ALWAYS)
    assert run.code == 0, run.err
    line = next(line for line in run.err.splitlines() if "out of core" in line)
    assert "source" in line and "of 20232 (grid of" in line and "chunks of 3000" in line
