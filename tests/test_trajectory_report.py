"""The trajectory report as evo users expect it (issue #24): APE over time with its rmse, mean and median lines
and the mean ± std band, the aligned path coloured by error, gaps drawn as gaps, and poses called poses."""

from __future__ import annotations

import re

import numpy as np

from .trajectory_data import estimate_from, ground_truth, write_tum


def _pair(tmp_path, keep=None):  # type: ignore[no-untyped-def]
    t, p, q = ground_truth()
    gt = write_tum(tmp_path / "gt.txt", t, p, q)
    est = write_tum(tmp_path / "est.txt", *estimate_from(t, p, q, noise=0.01, drift=0.2, keep=keep))
    return est, gt


def _ape_chart(page: str) -> str:
    start = page.index("APE per matched pose")
    return page[start : page.index("</svg>", start)]


def test_ape_over_time_has_its_statistics(cli, tmp_path):
    est, gt = _pair(tmp_path)
    assert cli("align", est, gt, "--report", tmp_path / "r.html", "-q").code == 0
    chart = _ape_chart((tmp_path / "r.html").read_text())
    for label in ("rmse", "mean", "median", "mean ± std"):
        assert f">{label}<" in chart, label
    assert chart.count('stroke-dasharray="6 3"') == 3 and 'fill-opacity="0.18"' in chart


def test_the_aligned_path_is_coloured_by_its_error(cli, tmp_path):
    est, gt = _pair(tmp_path)
    assert cli("align", est, gt, "--report", tmp_path / "r.html", "-q").code == 0
    page = (tmp_path / "r.html").read_text()
    view = page[page.index("aligned, coloured by APE") :]
    view = view[: view.index("</svg>")]
    colours = set(re.findall(r'fill="(#[0-9a-f]{6})"', view))
    assert len(colours) > 20 and "APE (m)" in view  # a ramp of colours and its key


def test_a_gap_is_drawn_as_a_gap(cli, tmp_path):
    keep = np.ones(600, dtype=bool)
    keep[250:350] = False  # the estimate loses tracking for 3.3 s
    est, gt = _pair(tmp_path, keep)
    assert cli("align", est, gt, "--report", tmp_path / "r.html", "-q").code == 0
    chart = _ape_chart((tmp_path / "r.html").read_text())
    assert chart.count('<polyline fill="none" stroke="#e45756"') == 2
    est, gt = _pair(tmp_path)  # no gap: one line
    assert cli("align", est, gt, "--report", tmp_path / "s.html", "-q").code == 0
    assert _ape_chart((tmp_path / "s.html").read_text()).count('<polyline fill="none" stroke="#e45756"') == 1


def test_poses_are_called_poses(cli, tmp_path):
    est, gt = _pair(tmp_path)
    assert cli("align", est, gt, "--report", tmp_path / "r.html", "-q").code == 0
    page = (tmp_path / "r.html").read_text()
    page = page[: page.index("<h2>Result document</h2>")]
    assert re.search(r"over \d+ poses\)", page) and re.search(r"over \d+ pose pairs\)", page)
    assert not re.search(r"\bpoints\b(?!=)", page) and ">null<" not in page  # points= is SVG's attribute
