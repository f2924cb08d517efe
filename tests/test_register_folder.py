"""`register DIR` takes a folder of scans, and `pointalign.register` does from Python what the command does
(issue #24)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import pointalign
from pointalign.core.geometry.transform import Transform, rotation_difference_deg

from .conftest import SAMPLE_DATA


@pytest.mark.long
def test_register_takes_a_folder(cli, tmp_path):
    run = cli("register", SAMPLE_DATA / "scans", "--poses-out", tmp_path / "poses.json", "-q")
    assert run.code == 0, run.err
    document = json.loads((tmp_path / "poses.json").read_text())
    assert document["status"] == "ok" and len(document["scans"]) == 5
    empty = tmp_path / "empty"
    empty.mkdir()
    run = cli("register", empty)
    assert run.code == 2 and "no cloud files" in run.err


@pytest.mark.long
def test_the_library_registers_a_scan_set():
    found = pointalign.register(SAMPLE_DATA / "scans")
    assert found.disconnected == [] and sorted(found.poses) == [f"scan_{i}" for i in range(5)]
    for name, pose in found.poses.items():
        truth = Transform.from_matrix(np.loadtxt(SAMPLE_DATA / "scans_truth" / f"{name}.txt"))
        assert rotation_difference_deg(pose, truth) < 0.5, name
    assert found.to_dict()["status"] == "ok" and "Registered(scans=5" in repr(found)
    with pytest.raises(pointalign.InputError, match="reference='nope'"):
        pointalign.register(SAMPLE_DATA / "scans", reference="nope")


@pytest.mark.long
def test_the_register_report_views_have_axes_and_a_colour_key(cli, tmp_path):
    import re

    run = cli("register", SAMPLE_DATA / "scans", "--report", tmp_path / "r.html", "-q")
    assert run.code == 0, run.err
    page = (tmp_path / "r.html").read_text()
    for view in ("top view (x, y)", "side view (x, z)"):
        svg = page[page.index(f"merged cloud · {view}") :]
        svg = svg[: svg.index("</svg>")]
        assert "x →" in svg and re.search(r'font-size="10"[^>]*>-?0\.\d', svg)  # an axis with its ticks
        for i in range(5):  # a swatch and a label for every scan
            assert re.search(rf'<rect [^>]*fill="#[0-9a-f]{{6}}"/><text [^>]*>scan_{i}</text>', svg), (view, i)
