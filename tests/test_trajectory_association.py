"""evo's association by default: repeated, unsorted and jittered stamps paired as evo pairs them, every figure
evo's to 1e-9; ``--association one-to-one`` keeps the nearer pose only, and the warning names it."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from evo.core import metrics as evo_metrics
from evo.core import sync
from evo.main_ape import ape as evo_ape

from tests.conftest import needs_realdata
from tests.test_trajectory_evo import TRAJ, _close, _compare_everything, _evo_pair
from tests.trajectory_data import estimate_from, ground_truth, write_tum


def _repeated(n_repeats: int = 4):
    """A V102-like estimate: a few stamps written twice (the second pose a little apart), a sparser estimate
    than its ground truth, so that evo pairs both poses of a repeated stamp with one ground-truth pose."""
    t, p, q = ground_truth(300)
    est_t, est_p, est_q = estimate_from(t, p, q, noise=0.005, drift=0.2, keep=np.arange(300) % 3 != 1)
    rows = np.arange(est_t.size)
    twice = np.linspace(20, est_t.size - 20, n_repeats).astype(int)
    order = np.sort(np.concatenate([rows, twice]))
    est_t, est_p, est_q = est_t[order], est_p[order].copy(), est_q[order]
    repeated = np.flatnonzero(np.diff(order) == 0) + 1
    est_p[repeated] += 0.01  # the repeated stamp's second pose differs, as in V102
    return (t, p, q), (est_t, est_p, est_q)


def _files(tmp_path, gt, est):
    return write_tum(tmp_path / "est.txt", *est), write_tum(tmp_path / "gt.txt", *gt)


def _warnings(cli, *args):
    run = cli("align", *args, "--json")
    assert run.code == 0, run.err
    return json.loads(run.out), run.err


def test_repeated_stamps_are_paired_as_evo_pairs_them(cli, tmp_path):
    gt, est = _repeated(4)
    est_path, gt_path = _files(tmp_path, gt, est)
    doc = _compare_everything(cli, est_path, gt_path, "tum")
    a = doc["trajectory"]["association"]
    assert a["policy"] == "evo" and a["duplicates"] == 4 and a["matched"] == est[0].size
    assert a["dropped_estimate"] == 0
    doc, err = _warnings(cli, est_path, gt_path)
    assert "paired twice, as evo pairs them" in err and "--association one-to-one" in err
    assert any("--association one-to-one" in w for w in doc["warnings"])


def test_one_to_one_keeps_the_nearer_and_says_so(cli, tmp_path):
    gt, est = _repeated(4)
    est_path, gt_path = _files(tmp_path, gt, est)
    doc, err = _warnings(cli, est_path, gt_path, "--association", "one-to-one")
    a = doc["trajectory"]["association"]
    assert a["policy"] == "one-to-one" and a["duplicates"] == 4 and a["matched"] == est[0].size - 4
    assert "--association one-to-one leaves them out" in err
    evo_doc, _ = _warnings(cli, est_path, gt_path)
    assert doc["trajectory"]["ape"]["rmse"] != evo_doc["trajectory"]["ape"]["rmse"]


def test_unsorted_stamps_match_evo(cli, tmp_path):
    gt, est = _repeated(2)
    shuffled = np.random.default_rng(5).permutation(est[0].size)
    est_path, gt_path = _files(tmp_path, gt, tuple(x[shuffled] for x in est))
    # unsorted stamps are not sniffed as a trajectory: --format says so
    doc = _compare_everything(cli, est_path, gt_path, "tum", extra=("--format", "tum"))
    assert doc["trajectory"]["association"]["duplicates"] >= 2


def test_jittered_stamps_match_evo(cli, tmp_path):
    """A 25 Hz estimate whose stamps jitter by ±15 ms against a 50 Hz ground truth: two estimate stamps can be
    nearest to one ground-truth stamp, and evo pairs that pose twice."""
    t, p, q = ground_truth(240, rate=50.0)
    est_t, est_p, est_q = estimate_from(t, p, q, noise=0.004, keep=np.arange(240) % 2 == 0)
    est_t = est_t + np.random.default_rng(9).uniform(-0.015, 0.015, est_t.size)
    order = np.argsort(est_t, kind="stable")
    est_path = write_tum(tmp_path / "est.txt", est_t[order], est_p[order], est_q[order])
    gt_path = write_tum(tmp_path / "gt.txt", t, p, q)
    doc = _compare_everything(cli, est_path, gt_path, "tum", extra=("--t-max-diff", "0.02"), t_max_diff=0.02)
    assert doc["trajectory"]["association"]["duplicates"] == 5 and doc["trajectory"]["association"]["matched"] == 120


def test_per_pose_errors_are_evos_pairs_in_evos_order(cli, tmp_path):
    gt, est = _repeated(4)
    est_path, gt_path = _files(tmp_path, gt, est)
    out = tmp_path / "ape.csv"
    run = cli("align", est_path, gt_path, "--residuals-out", out, "-q")
    assert run.code == 0, run.err
    with open(out, newline="") as handle:
        ours = [float(row["ape_translation"]) for row in csv.DictReader(handle)]
    ref, est_evo = _evo_pair(est_path, gt_path, "tum")
    theirs = evo_ape(ref, est_evo, evo_metrics.PoseRelation.translation_part, align=True).np_arrays["error_array"]
    np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-12)


def _realdata_pairs():
    if not TRAJ.is_dir():
        return []
    pairs = []
    for gt in sorted(TRAJ.glob("*")):
        stem = gt.stem
        for suffix in ("_gt", "_groundtruth"):
            if stem.endswith(suffix):
                for est in sorted(TRAJ.glob(stem[: -len(suffix)] + "_*")):
                    if est != gt:
                        pairs.append((est.name, gt.name))
    return pairs


@pytest.mark.realdata
@needs_realdata()
@pytest.mark.long
def test_every_realdata_trajectory_pair_is_evos(cli):
    pairs = _realdata_pairs()
    assert len(pairs) >= 2, pairs  # fr2_desk (TUM) and KITTI 00
    for est_name, gt_name in pairs:
        fmt = "kitti" if "KITTI" in gt_name else "tum"
        est_path, gt_path = TRAJ / est_name, TRAJ / gt_name
        doc = _compare_everything(cli, est_path, gt_path, fmt)
        assert doc["trajectory"]["association"]["policy"] == (None if fmt == "kitti" else "evo")


def test_default_pairs_are_evos_pairs_exactly():
    from pointalign.core.trajectories.association import associate_by_time

    gt = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    est = np.array([1.0, 2.004, 2.009, 4.0])
    ours = associate_by_time(gt, est, 0.01, 0.0)
    short, long_ = sync.matching_time_indices(est, gt, 0.01, 0.0)
    assert ours.first.tolist() == long_ == [1, 2, 2, 4] and ours.second.tolist() == short
    assert ours.duplicates == 1
    _close(float(len(short)), ours.count)


def test_a_batch_row_names_its_association(cli, tmp_path):
    gt, est = _repeated(4)
    est_path, gt_path = _files(tmp_path, gt, est)
    manifest = tmp_path / "m.csv"
    manifest.write_text(
        f"name,source,target,association\nevo,{est_path},{gt_path},\nnearer,{est_path},{gt_path},one-to-one\n"
    )
    results = tmp_path / "r.jsonl"
    run = cli("batch", manifest, "--results", results, "-q")
    assert run.code == 0, run.err
    by_name = {r["name"]: r["trajectory"]["association"] for r in map(json.loads, results.read_text().splitlines())}
    assert by_name["evo"]["policy"] == "evo" and by_name["evo"]["matched"] == est[0].size
    assert by_name["nearer"]["policy"] == "one-to-one" and by_name["nearer"]["matched"] == est[0].size - 4
