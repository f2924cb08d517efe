"""Baarda's data snooping: detection and false-removal rates, the tau variant, RANSAC + snooping, the CLI."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pointalign.core.robust.snooping import critical_value, noncentrality, snoop
from tests.conftest import SAMPLE_DATA, write_pairs

ALPHA0 = 0.001


def _network(rng, n=20):
    x = rng.uniform(0, 100, (n, 3))
    rotation = Rotation.from_rotvec([0.1, 0.2, 0.3]).as_matrix()
    return x, x @ rotation.T + np.array([1.0, 2.0, 3.0])


def test_critical_values():
    assert critical_value(0.001, 50, True) == pytest.approx(3.2905, abs=1e-4)
    # Pope's tau: below sqrt(r) and approaching the normal value for large r
    tau = critical_value(0.001, 10, False)
    assert tau < np.sqrt(10) and critical_value(0.001, 100000, False) == pytest.approx(3.2905, abs=1e-3)
    assert critical_value(0.001, 1, False) is None
    assert noncentrality() == pytest.approx(17.075, abs=1e-3)  # Baarda's lambda0 for alpha0 0.001, power 0.80


def test_a_ten_sigma_blunder_among_twenty_points_is_found():
    """>= 99 % of replicas remove exactly the blundered point first (measured here: 100 % of 500)."""
    rng = np.random.default_rng(11)
    sigma, replicas = 0.01, 500
    x, exact = _network(rng)
    found = 0
    for _ in range(replicas):
        y = exact + rng.normal(0, sigma, exact.shape)
        i = int(rng.integers(20))
        direction = rng.normal(size=3)
        y[i] += 10 * sigma * direction / np.linalg.norm(direction)
        result = snoop(x, y, "rigid", sigma_apriori=sigma, alpha0=ALPHA0)
        found += bool(result.removed) and result.removed[0].index == i
    assert found >= 0.99 * replicas


def test_false_removal_rate_without_blunders():
    """With no blunder, a point is removed in about 1 - (1 - alpha0)^(3N) of the replicas (60 tests per pass:
    5.8 %); measured 5.1 % (51 of these 1000 replicas)."""
    rng = np.random.default_rng(12)
    sigma, replicas = 0.01, 1000
    x, exact = _network(rng)
    removed = sum(
        bool(snoop(x, exact + rng.normal(0, sigma, exact.shape), "rigid", sigma_apriori=sigma).removed)
        for _ in range(replicas)
    )
    bound = 1 - (1 - ALPHA0) ** 60
    assert removed / replicas <= bound + 3 * np.sqrt(bound * (1 - bound) / replicas)
    assert removed > 0  # the test is not vacuous: alpha0 > 0 does remove good points sometimes


def test_tau_without_apriori_sigma(rng):
    x, exact = _network(rng)
    y = exact + rng.normal(0, 0.01, exact.shape)
    y[4] += [0.0, 0.2, 0.0]
    result = snoop(x, y, "similarity")
    assert result.statistic == "tau" and [r.index for r in result.removed] == [4]
    assert 0 < result.removed[0].redundancy <= 1 and result.removed[0].w > result.critical


def test_snooping_stops_before_the_redundancy_runs_out(rng):
    x = rng.uniform(0, 10, (4, 3))
    y = x + rng.normal(0, 1.0, x.shape)  # everything looks like a blunder at sigma 0.001
    result = snoop(x, y, "rigid", sigma_apriori=0.001)
    assert result.kept.sum() >= 4 and result.stopped == "no_redundancy"


def test_cli_snooping_reports_removed_points(cli, tmp_path, rng):
    x, exact = _network(rng)
    y = exact + rng.normal(0, 0.005, exact.shape)
    y[7] += [0.0, 0.0, 0.08]
    ids = [f"P{i:02d}" for i in range(20)]
    path = tmp_path / "c.csv"
    write_pairs(path, x, y)
    lines = path.read_text().splitlines()
    path.write_text(
        "\n".join([lines[0] + ",id"] + [f"{line},{i}" for line, i in zip(lines[1:], ids, strict=True)]) + "\n"
    )
    run = cli("align", path, "--sigma", "0.005", "--robust", "snooping", "--json")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    snooping = doc["uncertainty"]["snooping"]
    assert snooping["statistic"] == "w" and snooping["alpha0"] == 0.001
    assert [r["id"] for r in snooping["removed"]] == ["P07"]
    assert snooping["removed"][0]["w"] > snooping["critical"] and 0 < snooping["removed"][0]["redundancy"] < 1
    assert doc["inliers"]["count"] == 19 and doc["residuals"]["count"] == 19
    worst = doc["uncertainty"]["points"][0]
    assert worst["id"] == "P07" and "removed" in worst["flags"]
    assert "P07 (w" in run.err and "removed 1" in run.err


def test_ransac_then_snooping(cli, tmp_path, rng):
    x, exact = _network(rng, 30)
    y = exact + rng.normal(0, 0.005, exact.shape)
    y[:5] += rng.uniform(5, 10, (5, 3))  # gross: RANSAC's job
    y[10] += [0.06, 0.0, 0.0]  # inside the RANSAC threshold, but 12 sigma: snooping's job
    path = write_pairs(tmp_path / "r.csv", x, y)
    run = cli(
        "align", path, "--ransac", "--threshold", "0.1", "--sigma", "0.005", "--robust", "snooping", "--json", "-q"
    )
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert [r["index"] for r in doc["uncertainty"]["snooping"]["removed"]] == [10]
    assert doc["inliers"]["count"] == 24
    flags = {p["index"]: p["flags"] for p in doc["uncertainty"]["points"]}
    assert all("outlier" in flags[i] for i in range(5)) and "removed" in flags[10]


def test_low_redundancy_points_are_named(cli, tmp_path, rng):
    x = rng.uniform(0, 10, (6, 3))
    x[5] = [5000.0, 5000.0, 10.0]  # a lever point: it alone fixes the rotation's fine detail
    path = write_pairs(tmp_path / "lever.csv", x, x + rng.normal(0, 0.001, x.shape))
    run = cli("align", path, "--json")
    doc = json.loads(run.out)
    assert any("redundancy number below 0.1" in w and "rows 5" in w for w in doc["uncertainty"]["warnings"])
    assert "redundancy number below" in run.err
    assert "low_redundancy" in next(p for p in doc["uncertainty"]["points"] if p["index"] == 5)["flags"]


def test_snooping_refuses_clouds(cli, tmp_path):
    clouds = [SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply"]  # files that exist: a missing one is said first
    run = cli("align", *clouds, "--pairing", "features", "--robust", "snooping")
    assert run.code == 2 and "snooping" in run.err


def test_survey_options_refuse_clouds_without_pairs(cli):
    from tests.conftest import SAMPLE_DATA

    run = cli("align", SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply", "--sigma", "0.001")
    assert run.code == 2 and "--sigma" in run.err and "features" in run.err
    run = cli("align", SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply", "--robust", "snooping")
    assert run.code == 2 and "snooping" in run.err


def test_snooping_that_removes_many_points_warns_of_a_wrong_model(cli, tmp_path, rng):
    x = rng.uniform(0, 200, (20, 3))
    tilt = Rotation.from_rotvec([np.radians(1.0), 0, 0]).as_matrix()
    path = write_pairs(tmp_path / "tilt.csv", x, x @ tilt.T + rng.normal(0, 0.005, x.shape))
    doc = json.loads(cli("align", path, "--model", "yaw", "--sigma", "0.005", "--robust", "snooping", "--json").out)
    assert len(doc["uncertainty"]["snooping"]["removed"]) > 2
    assert any("wrong model" in w for w in doc["warnings"])
