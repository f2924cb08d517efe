"""The survey block of big fits without every pair's redundancy numbers: the same bits as computing them all."""

import json

import numpy as np
import pytest

import pointalign.pipeline.pairs.worst_points as worst_points
from pointalign.core.estimators.closed_form import fit
from pointalign.core.estimators.uncertainty import adjust
from pointalign.pipeline.pairs.survey import point_table


def _pairs(rng: np.random.Generator, n: int, d: int = 3, blunders: int = 0) -> tuple[np.ndarray, np.ndarray]:
    source = rng.uniform(0, 300, (n, d))
    a = 0.4
    rotation = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    if d == 3:
        rotation = np.block([[rotation, np.zeros((2, 1))], [np.zeros((1, 2)), np.ones((1, 1))]])
    target = source @ rotation.T + 5.0 + rng.normal(0, 0.01, (n, d))
    if blunders:
        target[rng.choice(n, blunders, replace=False)] += rng.normal(0, 1.0, (blunders, d))
    return source, target


@pytest.mark.parametrize(
    ("model", "d", "weighted"),
    [("rigid", 3, False), ("similarity", 3, True), ("yaw", 3, False), ("rigid", 2, True), ("planar", 3, False)],
)
def test_rows_on_demand_are_the_rows_of_all(rng, model, d, weighted):
    """Any rows (one, two, many, across blocks, unused ones) are the same bits as those rows of all the numbers,
    and the bound is above every computed leverage."""
    n = 140_003  # three blocks of 65536 rows and a remainder
    source, target = _pairs(rng, n, d)
    weights = rng.uniform(0.2, 3.0, n) if weighted else None
    used = rng.random(n) > 0.1
    transform = fit(source, target, "rigid" if model == "planar" and d == 2 else model, weights)
    lazy = adjust(transform, source, target, model, weights, "z", None, used)
    full = adjust(transform, source, target, model, weights, "z", None, used).redundancy_numbers
    assert np.isnan(full[~used]).all() and not np.isnan(full[used]).any()
    for count in (1, 2, 3, 1000, 70_000):
        rows = rng.choice(n, count, replace=False)
        assert np.array_equal(lazy.numbers_at(rows), full[rows], equal_nan=True)
    assert "redundancy_numbers" not in lazy.__dict__  # nothing computed the whole array
    assert np.nanmax(1.0 - full) <= lazy.leverage.hat_bound()
    assert lazy.leverage.smallest_number() > 0.99


def test_small_networks_get_an_uninformative_bound(rng):
    source, target = _pairs(rng, 7)
    adjustment = adjust(fit(source, target, "similarity"), source, target, "similarity")
    assert adjustment.leverage.smallest_number() < 0.5  # few pairs: some are badly controlled
    weak = adjustment.weakly_controlled(0.4)
    numbers = adjustment.redundancy_numbers
    assert weak.tolist() == np.flatnonzero(numbers.min(axis=1) < 0.4).tolist()


@pytest.mark.parametrize("args", [[], ["--sigma", "0.01"], ["--ransac", "--threshold", "0.05"], ["--model", "yaw"]])
def test_document_points_are_those_of_the_full_computation(cli, tmp_path, rng, monkeypatch, args):
    """30k pairs with blunders: the bounded path lists the same rows, bit for bit, as computing every pair."""
    source, target = _pairs(rng, 30_000, blunders=300)
    path = tmp_path / "pairs.npy"
    np.save(path, np.hstack([source, target]))
    used = []
    original = worst_points.candidates

    def spy(survey, limit):
        chosen = original(survey, limit)
        used.append(None if chosen is None else len(chosen))
        return chosen

    monkeypatch.setattr(worst_points, "candidates", spy)
    bounded = cli("align", path, "--json", "-q", *args)
    assert bounded.code == 0 and used and used[0] is not None and used[0] < 2000
    monkeypatch.setattr(worst_points, "candidates", lambda survey, limit: None)
    full = cli("align", path, "--json", "-q", *args)
    a, b = json.loads(bounded.out), json.loads(full.out)
    a.pop("timing_s"), b.pop("timing_s")
    assert a == b and json.dumps(a) == json.dumps(b)
    points = a["uncertainty"]["points"]
    assert len(points) == 1000 and a["uncertainty"]["points_listed"] == 1000
    ws = [p["w"] for p in points]
    assert ws == sorted(ws, reverse=True)


def test_the_worst_point_is_the_largest_tau(rng):
    """Independently: the first listed pair has the largest |v| / (sigma0 sqrt(r)) over every pair."""
    import pointalign

    source, target = _pairs(rng, 25_000, blunders=50)
    result = pointalign.align(np.hstack([source, target]))
    document = result.to_dict()
    adjustment = result.survey.adjustment
    assert "redundancy_numbers" not in adjustment.__dict__
    tau = np.abs(adjustment.residuals) / (adjustment.sigma0 * np.sqrt(adjustment.redundancy_numbers))
    assert document["uncertainty"]["points"][0]["index"] == int(np.argmax(tau.max(axis=1)))
    listed = [p["index"] for p in document["uncertainty"]["points"]]
    assert set(listed) == set(np.argsort(-tau.max(axis=1), kind="stable")[:1000].tolist())


def test_full_table_rows_match_the_subset_table(rng):
    """point_table of some rows is those rows of point_table of all pairs (what --residuals-out writes)."""
    import pointalign

    source, target = _pairs(rng, 21_000, blunders=20)
    result = pointalign.align(np.hstack([source, target]), sigma=0.01)
    rows = np.sort(rng.choice(21_000, 500, replace=False))
    part = point_table(result.survey, result.inlier_mask, rows)
    whole = point_table(result.survey, result.inlier_mask)
    for key in ("residuals", "horizontal", "vertical", "w", "redundancy", "redundancy_numbers", "mdb", "squares"):
        assert np.array_equal(part[key], whole[key][rows], equal_nan=True), key
    assert [part["flags"][k] for k in range(500)] == [whole["flags"][int(i)] for i in rows]
