"""RANSAC: outlier sweeps, models and dimensions, inlier quality, determinism, and refusing noise."""

import json
import re

import numpy as np
import pytest

from pointalign import NoConsensusError, ransac
from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.core.robust.ransac import chance_inlier_probability, is_significant, samples_needed
from tests.conftest import random_rotation, run_process, write_pairs


def _problem(seed, n=10_000, outliers=0.9, d=3, model="rigid", sigma=0.01):
    rng = np.random.default_rng(seed)
    rotation = random_rotation(rng, d)
    scale = 1.8 if model == "similarity" else 1.0
    translation = rng.uniform(-0.5, 0.5, d) if model != "translation" else np.array([0.3, -0.2, 0.1][:d])
    if model == "translation":
        rotation = np.eye(d)
    x = rng.uniform(-1, 1, (n, d))
    y = scale * x @ rotation.T + translation + rng.normal(0, sigma, (n, d))
    bad = rng.permutation(n)[: int(outliers * n)]
    y[bad] = rng.uniform(-1, 1, (bad.size, d)) * scale + translation
    truth = np.ones(n, dtype=bool)
    truth[bad] = False
    return x, y, Transform(rotation, translation, scale), truth


@pytest.mark.parametrize("outliers", [0.5, 0.9, 0.95, 0.97])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_outlier_sweep_3d(outliers, seed):
    x, y, truth, inlier_truth = _problem(100 + seed, outliers=outliers)
    r = ransac(x, y, threshold=0.05, seed=seed)
    assert rotation_difference_deg(r.transform, truth) < 0.5
    assert np.linalg.norm(r.transform.translation - truth.translation) < 0.02
    found = r.inliers
    precision = (found & inlier_truth).sum() / found.sum()
    recall = (found & inlier_truth).sum() / inlier_truth.sum()
    assert precision > 0.95 and recall > 0.95, (precision, recall)


@pytest.mark.parametrize(
    ("model", "d"), [("similarity", 3), ("rigid", 2), ("similarity", 2), ("translation", 3), ("translation", 2)]
)
def test_models_and_dimensions(model, d):
    x, y, truth, _ = _problem(7, n=2000, outliers=0.6, d=d, model=model)
    r = ransac(x, y, threshold=0.05, model=model)
    assert rotation_difference_deg(r.transform, truth) < 0.5
    assert r.transform.scale == pytest.approx(truth.scale, rel=0.01)
    assert np.linalg.norm(r.transform.translation - truth.translation) < 0.03


def test_weights_are_used_in_the_final_fit():
    x, y, truth, inliers = _problem(3, n=500, outliers=0.3)
    weights = np.where(inliers, 1.0, 0.5)
    r = ransac(x, y, threshold=0.05, weights=weights)
    assert rotation_difference_deg(r.transform, truth) < 0.5


def test_pure_noise_is_refused():
    rng = np.random.default_rng(5)
    x, y = rng.uniform(-1, 1, (3000, 3)), rng.uniform(-1, 1, (3000, 3))
    with pytest.raises(NoConsensusError, match=r"no consensus: the best of \d+ samples"):
        ransac(x, y, threshold=0.05, max_iterations=300_000)


def test_noise_the_budget_cannot_make_significant_stops_early():
    """100 pairs of noise: a consensus of the fewest inliers the a-contrario test accepts (about 4 here) would have
    been sampled with the search's confidence after some 10^5 samples; the search stops there with
    NoConsensusError, not after the budget's 2M samples, and says why."""
    from pointalign.core.robust.ransac import smallest_significant

    rng = np.random.default_rng(5)
    x, y = rng.uniform(-1, 1, (100, 3)), rng.uniform(-1, 1, (100, 3))
    with pytest.raises(NoConsensusError, match="stopped once no consensus chance cannot explain") as refused:
        ransac(x, y, threshold=0.05, max_iterations=2_000_000)
    drawn, scored = map(int, re.search(r"the best of (\d+) samples \((\d+) scored", str(refused.value)).groups())
    least = smallest_significant(100, 3, scored, chance_inlier_probability(y, 0.05))
    assert least is not None and drawn >= samples_needed(least / 100, 3, 0.999)  # never before the bound
    assert drawn < 200_000


def test_smallest_significant_is_the_threshold_of_the_test():
    from pointalign.core.robust.ransac import smallest_significant

    least = smallest_significant(400, 3, 1000, 0.01)
    assert least is not None
    assert is_significant(least, 400, 3, 1000, 0.01) and not is_significant(least - 1, 400, 3, 1000, 0.01)
    assert smallest_significant(400, 3, 1000, 1.0) is None  # chance explains every consensus


def test_degenerate_samples_are_skipped():
    """Most pairs lie on one line (a degenerate set); the few off it must still be found."""
    rng = np.random.default_rng(11)
    t = np.linspace(-1, 1, 400)
    line = np.column_stack([t, 0.5 * t, -t])
    spread = rng.uniform(-1, 1, (60, 3))
    x = np.vstack([line, spread])
    rotation = random_rotation(rng, 3)
    y = x @ rotation.T + 0.2
    r = ransac(x, y, threshold=0.01)
    assert np.allclose(r.transform.rotation, rotation, atol=1e-8)


def test_same_seed_same_result_other_seed_also_right():
    x, y, truth, _ = _problem(9, outliers=0.9)
    a = ransac(x, y, threshold=0.05, seed=4)
    b = ransac(x, y, threshold=0.05, seed=4)
    assert np.array_equal(a.transform.matrix, b.transform.matrix) and a.iterations == b.iterations
    c = ransac(x, y, threshold=0.05, seed=5)
    assert rotation_difference_deg(c.transform, truth) < 0.5


def test_adaptive_bound_and_significance():
    assert samples_needed(0.1, 3, 0.999) == pytest.approx(6904.3, rel=1e-3)
    assert samples_needed(1.0, 3, 0.999) == 1.0
    assert samples_needed(0.0, 3, 0.999) == float("inf")
    p = chance_inlier_probability(np.random.default_rng(0).uniform(-1, 1, (100, 3)), 0.05)
    assert 5e-5 < p < 1e-4
    assert not is_significant(6, 10_000, 3, 10_000, p)
    assert is_significant(100, 10_000, 3, 10_000_000, p)


def test_cli_ransac_blocks_and_residuals(tmp_path):
    x, y, _, inlier_truth = _problem(21, n=400, outliers=0.4)
    path = write_pairs(tmp_path / "p.csv", x, y)
    res = tmp_path / "res.csv"
    run = run_process("align", path, "--ransac", "--threshold", "0.05", "--json", "--residuals-out", res)
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["ransac"]["seed"] == 0 and doc["ransac"]["confidence"] == 0.999 and doc["ransac"]["threshold"] == 0.05
    assert doc["ransac"]["iterations"] >= 1
    assert doc["inliers"]["threshold"] == 0.05 and doc["inliers"]["total"] == 400
    assert abs(doc["inliers"]["ratio"] - 0.6) < 0.03
    assert doc["residuals"]["count"] == doc["inliers"]["count"]
    rows = res.read_text().splitlines()
    flags = np.array([int(r.split(",")[2]) for r in rows[1:]], dtype=bool)
    assert flags.sum() == doc["inliers"]["count"] and (flags & inlier_truth).sum() / flags.sum() > 0.95
    assert "inliers" in run.err and "ransac" in run.err


def test_cli_relative_threshold_is_resolved(tmp_path):
    x, y, _, _ = _problem(22, n=300, outliers=0.3)
    path = write_pairs(tmp_path / "p.csv", x, y)
    run = run_process("align", path, "--ransac", "--threshold", "1.5%", "--json", "-q")
    doc = json.loads(run.out)
    diagonal = float(np.linalg.norm(y.max(0) - y.min(0)))
    assert run.code == 0 and doc["ransac"]["threshold"] == pytest.approx(0.015 * diagonal)


def test_cli_no_consensus_exit_1_and_gate_exit_3(tmp_path):
    rng = np.random.default_rng(3)
    noise = write_pairs(tmp_path / "noise.csv", rng.uniform(-1, 1, (500, 3)), rng.uniform(-1, 1, (500, 3)))
    run = run_process(
        "align", noise, "--ransac", "--threshold", "0.02", "--max-iterations", "200000", "-t", tmp_path / "T.txt"
    )
    assert run.code == 1 and "no consensus" in run.err and "inliers of 500" in run.err
    assert not (tmp_path / "T.txt").exists()
    x, y, _, _ = _problem(23, n=300, outliers=0.5)
    path = write_pairs(tmp_path / "half.csv", x, y)
    out = tmp_path / "T.json"
    run = run_process("align", path, "--ransac", "--threshold", "0.05", "--min-inlier-ratio", "0.8", "-t", out)
    assert run.code == 3 and "min_inlier_ratio" in run.err
    assert json.loads(out.read_text())["status"] == "gate_failed"


def test_cli_byte_identical_across_runs_and_thread_counts(tmp_path):
    x, y, _, _ = _problem(24, n=3000, outliers=0.8)
    path = write_pairs(tmp_path / "p.csv", x, y)
    outputs = set()
    for threads in ("1", "2", "1"):
        env = {"OPENBLAS_NUM_THREADS": threads, "OMP_NUM_THREADS": threads, "MKL_NUM_THREADS": threads}
        run = run_process("align", path, "--ransac", "--threshold", "0.05", "--seed", "7", "-q", env=env)
        assert run.code == 0, run.err
        outputs.add(run.out)
    assert len(outputs) == 1


def test_cli_bad_ransac_values_exit_2(tmp_path):
    x, y, _, _ = _problem(25, n=50, outliers=0.2)
    path = write_pairs(tmp_path / "p.csv", x, y)
    for args in (
        ["--threshold", "0"],
        ["--threshold", "x%"],
        ["--confidence", "1"],
        ["--confidence", "0"],
        ["--max-iterations", "0"],
        ["--seed", "-1"],
        ["--min-inlier-ratio", "-0.1"],
    ):
        run = run_process("align", path, "--ransac", *args)
        assert run.code == 2 and run.err.startswith("pointalign: error:"), (args, run.err)
