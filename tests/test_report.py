"""The HTML reports: what a reader must be able to trust at a glance, checked on pages written by the CLI."""

from __future__ import annotations

import html
import json
import re

import numpy as np
import pytest

from pointalign.report.page import frames_differ, result_report
from tests.conftest import SAMPLE_DATA

PAIRS = SAMPLE_DATA / "control_points_3d.csv"
SCAN_A, SCAN_B = SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply"
TRUTH = SAMPLE_DATA / "scan_b_from_a_truth.txt"


@pytest.fixture(scope="module")
def pages(tmp_path_factory):
    """The pages of a pairs job, a clouds job, a check and a batch, with their result documents."""
    from pointalign.cli.main import main

    folder = tmp_path_factory.mktemp("reports")

    def run(*args: object) -> int:
        try:
            main([str(a) for a in args])
        except SystemExit as exc:
            return int(exc.code or 0)
        raise AssertionError("main() returned")

    out: dict[str, object] = {}
    assert run("align", PAIRS, "--ransac", "--threshold", "1", "--report", folder / "pairs.html",
               "-t", folder / "pairs.json", "-q") == 0  # fmt: skip
    assert run("align", SCAN_A, SCAN_B, "--report", folder / "clouds.html", "-t", folder / "clouds.json", "-q") == 0
    assert run("check", SCAN_A, SCAN_B, "--transform", TRUTH, "--report", folder / "check.html", "-q") == 0
    manifest = folder / "m.csv"
    manifest.write_text(
        "name,pairs,source,target,transform_out,output\n"
        f"good,{PAIRS},,,out/T1.txt,\n"
        "broken,missing.csv,,,,\n"
        f"scans,,{SCAN_A},{SCAN_B},out/T2.txt,out/moved.ply\n"
    )
    assert run("batch", manifest, "--report", folder / "batch.html", "--max-rmse", "0.5", "-q") == 2
    for name in ("pairs", "clouds", "check", "batch"):
        out[name] = (folder / f"{name}.html").read_text()
    for name in ("pairs", "clouds"):
        out[name + "_doc"] = json.loads((folder / f"{name}.json").read_text())
    out["folder"] = folder
    return out


def _svgs(page: str) -> list[str]:
    return re.findall(r"<svg.*?</svg>", page, flags=re.S)


def _visible(page: str) -> str:
    """The page without the embedded result document (JSON has its own literals: null, true)."""
    return re.sub(r"<details>.*?</details>", "", page, flags=re.S)


def test_no_python_literals_in_cells(pages):
    for name in ("pairs", "clouds", "check", "batch"):
        visible = _visible(pages[name])
        assert not re.search(r">\s*(None|True|False|nan|inf)\s*<", visible), name
        assert "None" not in re.sub(r"<[^>]+>", " ", visible).split(), name


def test_matrix_and_translation_at_full_precision(pages):
    doc = pages["pairs_doc"]
    page = pages["pairs"]
    for row in doc["transform"]["matrix"]:
        for value in row:
            assert f">{value!r}<" in page  # the shortest text that reads back to the same float
    tx, ty, tz = doc["transform"]["translation"]
    assert f"({tx!r}, {ty!r}, {tz!r})" in page
    assert "e+06" not in _visible(page)


def test_every_view_has_a_colour_key(pages):
    for name in ("pairs", "clouds", "check"):
        views = [s for s in _svgs(pages[name]) if "· top" in s or "· side" in s]
        assert len(views) >= 6, name
        for view in views:
            assert 'rx="2"' in view  # a swatch
            labels = re.findall(r'font-size="11" fill="#333">([^<]+)</text>', view)
            assert any(label.startswith(("source", "target", "moved source")) for label in labels), view[:200]


def test_before_views_frame_each_input_when_frames_differ(pages):
    pairs, clouds = pages["pairs"], pages["clouds"]
    assert "source · top (x, y)" in pairs and "target · top (x, y)" in pairs and "before · top" not in pairs
    assert "before · top (x, y)" in clouds and "source · top" not in clouds
    site = np.random.default_rng(0).uniform(0, 400, size=(30, 3))
    utm = site + np.array([512000.0, 4101000.0, 100.0])
    assert frames_differ(site, utm)
    assert not frames_differ(site, site + 50.0)
    assert frames_differ(site, site * 1000.0)  # millimetres against metres


def test_residual_coloured_after_view_and_histogram_axes(pages):
    for name in ("pairs", "clouds", "check"):
        page = pages[name]
        coloured = [s for s in _svgs(page) if "after · residuals · top" in s]
        assert coloured and "residual (data units)" in coloured[0]
        fills = set(re.findall(r'<circle [^>]*fill="(#[0-9a-f]{6})"', coloured[0]))
        assert len(fills) > 3  # a colour per residual, not one colour
        histogram = next(s for s in _svgs(page) if 'aria-label="residual distances"' in s)
        assert ">count<" in histogram and "residual (data units)" in histogram
        ticks = re.findall(r'text-anchor="middle">([0-9.]+)</text>', histogram)
        assert len(ticks) >= 3 and ticks[0] in ("0", "0.0", "0.00", "0.000", "0.0000")


def test_icp_chart_marks_the_coarse_to_fine_change(pages):
    doc = pages["clouds_doc"]
    levels = doc["icp"]["levels"]
    assert [level["level"] for level in levels] == ["coarse", "fine"]
    assert sum(level["iterations"] for level in levels) == doc["icp"]["iterations"] == len(doc["icp"]["history"])
    chart = next(s for s in _svgs(pages["clouds"]) if 'aria-label="ICP convergence"' in s)
    assert "coarse → fine" in chart and ">iteration<" in chart and "fitness (inliers / source points)" in chart
    lines = re.findall(r'<polyline fill="none" stroke="#e45756" stroke-width="1.8"( stroke-dasharray="5 3")?', chart)
    assert lines == ["", ' stroke-dasharray="5 3"']  # rmse: the two levels are two lines, not one


def test_pairs_table_worst_first(pages):
    page, doc = pages["pairs"], pages["pairs_doc"]
    table = page.split("<h2>Pairs, worst first</h2>", 1)[1].split("</table>", 1)[0]
    rows = re.findall(r"<tr class='(inlier|outlier)'>(.*?)</tr>", table)
    assert len(rows) == doc["inliers"]["total"] == 40
    cells = [re.findall(r"<td[^>]*>(.*?)</td>", row) for _, row in rows]
    residuals = [float(c[6]) for c in cells]  # rank, row, id, dx, dy, dz, residual, inlier
    assert residuals == sorted(residuals, reverse=True)
    assert all(c[2].startswith("CP") for c in cells)
    outliers = [kind for kind, _ in rows].count("outlier")
    assert outliers == doc["inliers"]["total"] - doc["inliers"]["count"] and outliers > 0
    assert [kind for kind, _ in rows][:outliers] == ["outlier"] * outliers  # the outliers are the worst
    for c in cells:  # the components are the residual's
        assert np.hypot(np.hypot(float(c[3]), float(c[4])), float(c[5])) == pytest.approx(float(c[6]), rel=1e-5)


def test_batch_report_rows(pages):
    page = pages["batch"]
    rows = re.findall(r"<tr><td class='num'>(\d+)</td>(.*?)</tr>", page, flags=re.S)
    assert [r[0] for r in rows] == ["1", "2", "3"]
    good, broken, scans = (r[1] for r in rows)
    assert "gate_failed" in good and "error" in broken and "'status ok'" in scans
    assert "href='out/T1.txt'" in good and "href='out/T2.txt'" in scans and "href='out/moved.ply'" in scans
    assert "missing.csv" in broken and "no such file" in broken and "href=" not in broken
    assert str(SCAN_A) in scans and str(SCAN_B) in scans
    time_cells = re.findall(r"<td class='num'>([0-9.]+|—)</td><td>(?:/|—)", page)  # time, then the inputs
    assert len(time_cells) == 3 and time_cells[1] == "—" and float(time_cells[2]) > 0


def test_pages_are_deterministic(pages):
    doc = pages["pairs_doc"]
    from pointalign.io.pairs.correspondences import read_pairs

    pairs = read_pairs(str(PAIRS))
    residuals = np.linalg.norm(
        pairs.target - (pairs.source @ np.array(doc["transform"]["rotation"]).T + doc["transform"]["translation"]),
        axis=1,
    )
    first = result_report(doc, pairs.source, pairs.target, residuals, "t", ids=pairs.ids)
    second = result_report(doc, pairs.source.copy(), pairs.target.copy(), residuals.copy(), "t", ids=pairs.ids)
    assert first == second
    # two runs of the same job: pages differ only by the measured times
    from pointalign.cli.main import main

    folder = pages["folder"]
    with pytest.raises(SystemExit):
        main(["align", str(SCAN_A), str(SCAN_B), "--report", str(folder / "again.html"), "-q"])
    again = (folder / "again.html").read_text()

    def untimed(page: str) -> str:
        page = re.sub(r"<tr><th>time</th>.*?</tr>", "", page)
        return re.sub(r"&quot;timing_s&quot;: \{.*?\}", "", html.unescape(page).replace('"', "&quot;"), flags=re.S)

    assert untimed(again) == untimed(pages["clouds"])
