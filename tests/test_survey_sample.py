"""The surveyor's job on the shipped sample: the issue's "done when" command, end to end."""

import json

import numpy as np
import pytest

from pointalign.io.transforms import read_transform
from tests.conftest import SAMPLE_DATA

SAMPLE = SAMPLE_DATA / "control_points_survey.csv"


def test_sample_is_what_make_sample_data_writes(tmp_path):
    from pointalign.samples.data import write_sample_data

    written = {p.split("/")[-1]: open(p, "rb").read() for p in write_sample_data(str(tmp_path))}
    for name in ("control_points_survey.csv", "control_points_survey_truth.txt"):
        assert written[name] == (SAMPLE_DATA / name).read_bytes()


def test_control_points_sigma_snooping_proj_report(cli, tmp_path):
    proj, report, doc_path = tmp_path / "T.proj", tmp_path / "r.html", tmp_path / "T.json"
    run = cli("align", SAMPLE, "--sigma", "0.005", "--robust", "snooping", "-t", proj, "--report", report)
    assert run.code == 0, run.err
    for needle in ("sigma0", "global test", "passed", "CP011 (w", "points, worst first", "helmert"):
        assert needle in run.err
    page = report.read_text()
    assert "Points, worst first" in page and "CP011" in page and "removed" in page and "+proj=helmert" in page
    assert cli("align", SAMPLE, "--sigma", "0.005", "--robust", "snooping", "-t", doc_path, "-q").code == 0
    doc = json.loads(doc_path.read_text())
    u = doc["uncertainty"]
    assert [r["id"] for r in u["snooping"]["removed"]] == ["CP011"] and u["global_test"]["passed"]
    assert u["points"][0]["id"] == "CP011" and u["redundancy"] == 17 * 3 - 6
    # the parameters come back near the truth the sample was made with, within a few standard deviations
    truth = read_transform(str(SAMPLE_DATA / "control_points_survey_truth.txt"))
    fitted = read_transform(str(doc_path))
    source = np.loadtxt(SAMPLE, delimiter=",", skiprows=3, usecols=(1, 2, 3))
    assert np.max(np.abs(fitted.apply(source) - truth.apply(source))) < 0.01
    pyproj = pytest.importorskip("pyproj")
    moved = np.column_stack(pyproj.Transformer.from_pipeline(proj.read_text().strip()).transform(*source.T))
    assert np.max(np.abs(moved - fitted.apply(source))) < 1e-6
