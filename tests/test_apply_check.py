"""``apply``, ``check``, the ``--expect`` gates and the HTML reports, from the command line."""

import json
import re

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform
from pointalign.io.clouds.cloud import Cloud
from pointalign.io.clouds.formats import cloud_bytes, read_cloud
from pointalign.io.transforms import format_matrix
from pointalign.samples.data import _rotation
from tests.conftest import SAMPLE_DATA, run_process

TRUTH = SAMPLE_DATA / "scan_b_from_a_truth.txt"


@pytest.mark.parametrize("ext", ["ply", "pcd", "csv", "xyz", "npy", "las"])
def test_apply_then_inverse_returns_the_points(cli, tmp_path, ext):
    if ext == "las":
        pytest.importorskip("laspy")
    moved, back = tmp_path / f"moved.{ext}", tmp_path / f"back.{ext}"
    assert cli("apply", TRUTH, SAMPLE_DATA / "scan_a.ply", "-o", moved, "-q").code == 0
    assert cli("apply", TRUTH, moved, "-o", back, "--inverse", "-q").code == 0
    original = read_cloud(str(SAMPLE_DATA / "scan_a.ply"))
    tolerance = 2e-3 if ext == "las" else 1e-6  # LAS: 1 mm scaled integers; PLY/PCD: float32 like the input
    assert np.abs(read_cloud(str(back)).points - original.points).max() < tolerance
    truth = np.loadtxt(TRUTH)
    expected = original.points @ truth[:3, :3].T + truth[:3, 3]
    assert np.abs(read_cloud(str(moved)).points - expected).max() < tolerance
    if ext in ("ply", "pcd", "csv"):
        assert np.array_equal(read_cloud(str(moved)).attributes["intensity"], original.attributes["intensity"])


def test_apply_2d_json_transform_and_errors(cli, tmp_path, rng):
    points = rng.uniform(0, 10, (50, 2))
    src = tmp_path / "p.csv"
    src.write_bytes(cloud_bytes(str(src), Cloud(points)))
    th = 0.5
    t2 = Transform(np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]), np.array([3.0, -1.0]), 2.0)
    doc = tmp_path / "T.json"
    doc.write_text(json.dumps({"transform": {"matrix": t2.matrix.tolist()}}))
    out = tmp_path / "moved.csv"
    assert cli("apply", doc, src, "-o", out).code == 0
    assert np.allclose(read_cloud(str(out)).points, t2.apply(points))
    run = cli("apply", TRUTH, src, "-o", tmp_path / "x.csv")
    assert run.code == 2 and "3-D transform" in run.err and not (tmp_path / "x.csv").exists()
    run = cli("apply", doc, src, "-o", out)
    assert run.code == 2 and "already exists" in run.err
    (tmp_path / "bad.txt").write_text("1 0 0\n0 -1 0\n0 0 1\n")
    run = cli("apply", tmp_path / "bad.txt", src, "-o", tmp_path / "y.csv")
    assert run.code == 2 and "reflection" in run.err


def test_check_gates_and_fitness(cli, tmp_path):
    a, b = SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply"
    run = cli("check", a, b, "--transform", TRUTH, "--json", "-q", "--max-rmse", "0.002", "--min-inlier-ratio", "0.5")
    doc = json.loads(run.out)
    assert run.code == 0 and doc["status"] == "ok" and doc["command"] == "check"
    assert 0.5 < doc["inliers"]["ratio"] < 0.8 and doc["residuals"]["rmse"] < 0.002
    run = cli("check", a, b, "--json", "-q", "--min-inlier-ratio", "0.5")  # without the transform: far off
    assert run.code == 3 and json.loads(run.out)["status"] == "gate_failed"
    res = tmp_path / "res.csv"
    run = cli(
        "check", a, b, "--transform", TRUTH, "--inlier-distance", "1%", "--residuals-out", res, "--max-p95", "1e-9"
    )
    assert run.code == 3 and "max_p95" in run.err and res.exists()  # a failed gate still writes its outputs


def test_residual_gates_fail_when_nothing_lies_on_the_target(cli, tmp_path):
    away = tmp_path / "away.txt"  # moves the scan 10 m off: no source point has a target point near it
    away.write_text("1 0 0 10\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    a, b = SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply"
    run = cli("check", a, b, "--transform", away, "--json", "-q", "--max-rmse", "0.002", "--max-p95", "0.004")
    doc = json.loads(run.out)
    assert run.code == 3 and doc["status"] == "gate_failed" and doc["inliers"]["count"] == 0
    assert [g["passed"] for g in doc["gates"]] == [False, False]
    assert all(g["reason"].startswith("no inliers") for g in doc["gates"])
    assert "max_rmse: no inliers" in run.err


def test_align_expect_gates(cli, tmp_path):
    a, b = SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply"
    out = tmp_path / "T.json"
    run = cli(
        "align",
        a,
        b,
        "--expect",
        TRUTH,
        "--max-rotation-error",
        "0.5",
        "--max-translation-error",
        "0.002",
        "-t",
        out,
        "-q",
    )
    assert run.code == 0, run.err
    gates = {g["name"]: g for g in json.loads(out.read_text())["gates"]}
    assert gates["max_rotation_error"]["passed"] and gates["max_translation_error"]["value"] < 0.002
    wrong = tmp_path / "wrong.txt"
    wrong.write_text(
        format_matrix(
            Transform(_rotation([0, 0, 1], 10.0), np.zeros(3)).compose(Transform.from_matrix(np.loadtxt(TRUTH))).matrix
        )
    )
    run = cli("align", a, b, "--expect", wrong, "--max-rotation-error", "0.5", "-q")
    assert run.code == 3 and "max_rotation_error" in run.err
    run = cli("align", a, b, "--max-rotation-error", "0.5")
    assert run.code == 2 and "--expect" in run.err


def test_reports_hold_views_and_numbers(cli, tmp_path):
    a, b = SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply"
    report = tmp_path / "align.html"
    run = cli("align", a, b, "--report", report, "--json", "-q")
    doc = json.loads(run.out)
    page = report.read_text()
    assert page.count("<svg") >= 6  # four views, the histogram, the ICP curve
    assert f"{doc['residuals']['rmse']:.6g}" in page and "ICP convergence" in page
    assert not re.search(r"(src|href)\s*=\s*[\"']?https?:", page)  # self-contained: nothing fetched
    check_page = tmp_path / "check.html"
    assert cli("check", a, b, "--transform", TRUTH, "--report", check_page, "-q").code == 0
    assert check_page.read_text().count("<svg") >= 5
    pairs_page = tmp_path / "pairs.html"
    assert (
        cli(
            "align",
            SAMPLE_DATA / "control_points_3d.csv",
            "--ransac",
            "--threshold",
            "0.05",
            "--report",
            pairs_page,
            "-q",
        ).code
        == 0
    )
    page = pairs_page.read_text()  # site and UTM frames: each input is drawn on its own
    assert "source · top (x, y)" in page and "target · top (x, y)" in page and "after · top (x, y)" in page


def test_whole_process_apply(tmp_path):
    run = run_process("apply", TRUTH, SAMPLE_DATA / "scan_a.ply", "-o", tmp_path / "m.ply")
    assert run.code == 0 and (tmp_path / "m.ply").exists()


def test_apply_reads_npy_transforms(cli, tmp_path):
    matrix = np.loadtxt(TRUTH)
    np.save(tmp_path / "T.npy", matrix)
    out = tmp_path / "moved.npy"
    assert cli("apply", tmp_path / "T.npy", SAMPLE_DATA / "scan_a.ply", "-o", out, "-q").code == 0
    points = read_cloud(str(SAMPLE_DATA / "scan_a.ply")).points
    assert np.allclose(np.load(out)[:, :3], points @ matrix[:3, :3].T + matrix[:3, 3], atol=1e-5)


def test_info_on_a_cloud(cli):
    run = cli("info", SAMPLE_DATA / "scan_a.ply", "--json")
    doc = json.loads(run.out)
    assert run.code == 0 and doc["kind"] == "cloud" and doc["format"] == "ply (binary_little_endian)"
    assert doc["points"] == read_cloud(str(SAMPLE_DATA / "scan_a.ply")).count and doc["dimension"] == 3
    assert [a["name"] for a in doc["attributes"]] == ["intensity"] and 0 < doc["median_spacing"] < 0.01
    assert len(doc["bounds"]["min"]) == 3
    table = cli("info", SAMPLE_DATA / "scan_a.ply")
    assert table.code == 0 and "median spacing" in table.out and "intensity" in table.out


def test_check_has_no_short_t(cli):
    """-t is --transform-out in the contract; on check it must not silently mean an input."""
    run = cli("check", SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply", "-t", TRUTH)
    assert run.code == 2 and "-t" in run.err
