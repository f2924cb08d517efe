"""Trajectory figures against evo's own API, in the same test: real files and generated faults."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from evo.core import metrics as evo_metrics  # evo is in the test extra: a missing evo fails, never skips
from evo.core import sync
from evo.main_ape import ape as evo_ape
from evo.main_rpe import rpe as evo_rpe
from evo.tools import file_interface
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.conftest import REALDATA, needs_realdata
from tests.trajectory_data import estimate_from, ground_truth, write_euroc, write_kitti, write_tum

TRAJ = REALDATA / "trajectories"
STATS = ("rmse", "mean", "median", "std", "min", "max", "sse")
PR = evo_metrics.PoseRelation
APE_RELATIONS = {
    "translation": PR.translation_part,
    "rotation": PR.rotation_angle_deg,
    "rotation-chordal": PR.rotation_part,
    "full": PR.full_transformation,
}


def _read_evo(path, fmt):
    if fmt == "tum":
        return file_interface.read_tum_trajectory_file(str(path))
    if fmt == "kitti":
        return file_interface.read_kitti_poses_file(str(path))
    return file_interface.read_euroc_csv_trajectory(str(path))


def _evo_pair(est_path, gt_path, fmt, t_max_diff=0.01, t_offset=0.0):
    ref, est = _read_evo(gt_path, fmt), _read_evo(est_path, fmt)
    if fmt != "kitti":
        ref, est = sync.associate_trajectories(ref, est, max_diff=t_max_diff, offset_2=t_offset)
    return ref, est


def _evo_kwargs(model, align_first=None, align_origin=False):
    kwargs = {"align": model in ("rigid", "similarity"), "correct_scale": model == "similarity"}
    if align_first is not None:
        kwargs["n_to_align"] = align_first
    if align_origin:
        kwargs = {"align_origin": True}
    return kwargs


def _close(ours, theirs, rel=1e-9):
    # relative 1e-9; a statistic that is rounding noise (the min after --align-origin) within 1e-12 absolute
    assert ours == pytest.approx(float(theirs), rel=rel, abs=1e-12), (ours, theirs)


def _document(cli, *args):
    run = cli("align", *args, "--json", "-q")
    assert run.code == 0, run.err
    return json.loads(run.out)


def _compare_everything(
    cli,
    est_path,
    gt_path,
    fmt,
    model="rigid",
    extra=(),
    t_max_diff=0.01,
    t_offset=0.0,
    align_first=None,
    align_origin=False,
):
    """Every APE part and RPE (frames and metres, translation and rotation) statistic, and the matched count."""
    kwargs = _evo_kwargs(model, align_first, align_origin)
    args = [est_path, gt_path, "--model", model, *extra]
    for part, relation in APE_RELATIONS.items():
        doc = _document(cli, *args, "--ape-part", part)
        ref, est = _evo_pair(est_path, gt_path, fmt, t_max_diff, t_offset)
        assert doc["trajectory"]["association"]["matched"] == ref.num_poses
        result = evo_ape(ref, est, relation, **kwargs)
        for name in STATS:
            _close(doc["trajectory"]["ape"][name], result.stats[name])
    for delta, unit, evo_unit in (
        (1, "frames", evo_metrics.Unit.frames),
        (3, "frames", evo_metrics.Unit.frames),
        (0.5, "m", evo_metrics.Unit.meters),
    ):
        doc = _document(cli, *args, "--rpe-delta", delta, "--rpe-unit", unit)
        rpe = doc["trajectory"]["rpe"]
        for key, relation in (("translation", PR.translation_part), ("rotation", PR.rotation_angle_deg)):
            ref, est = _evo_pair(est_path, gt_path, fmt, t_max_diff, t_offset)
            result = evo_rpe(ref, est, relation, delta=delta, delta_unit=evo_unit, **kwargs)
            assert rpe["pairs"] == len(result.np_arrays["error_array"])
            for name in STATS:
                _close(rpe[key][name], result.stats[name])
    return doc


@pytest.mark.realdata
@needs_realdata()
def test_fr2_desk_rigid_is_evos_figures(cli):
    est, gt = TRAJ / "fr2_desk_ORB.txt", TRAJ / "fr2_desk_groundtruth.txt"
    doc = _document(cli, est, gt)
    ape = doc["trajectory"]["ape"]
    # evo_ape tum fr2_desk_groundtruth.txt fr2_desk_ORB.txt -a, as printed (6 decimals)
    printed = {"rmse": 0.008119, "mean": 0.007492, "median": 0.007415, "max": 0.024300, "min": 0.000350}
    for name, value in printed.items():
        assert abs(ape[name] - value) <= 0.5e-6, (name, ape[name])
    ref, est_traj = _evo_pair(est, gt, "tum")
    result = evo_ape(ref, est_traj, PR.translation_part, align=True)
    for name in STATS:
        _close(ape[name], result.stats[name])
    assert doc["trajectory"]["association"]["matched"] == ref.num_poses == 2174
    assert doc["residuals"]["rmse"] == pytest.approx(ape["rmse"], rel=1e-12)
    assert doc["status"] == "ok" and doc["pairing"] == "timestamp"


@pytest.mark.realdata
@needs_realdata()
@pytest.mark.long
def test_fr2_desk_every_statistic_and_model(cli):
    est, gt = TRAJ / "fr2_desk_ORB.txt", TRAJ / "fr2_desk_groundtruth.txt"
    _compare_everything(cli, est, gt, "tum", "rigid")
    _compare_everything(cli, est, gt, "tum", "similarity")


@pytest.mark.realdata
@needs_realdata()
@pytest.mark.long
def test_kitti_00_orb_is_evos_published_rmse(cli):
    est, gt = TRAJ / "KITTI_00_ORB.txt", TRAJ / "KITTI_00_gt.txt"
    doc = _document(cli, est, gt)
    assert doc["trajectory"]["ape"]["rmse"] == pytest.approx(1.3034497145650266, rel=1e-9)
    assert doc["trajectory"]["association"]["method"] == "index"
    _compare_everything(cli, est, gt, "kitti", "rigid")


@pytest.mark.parametrize(
    ("fault", "model"),
    [
        ({"noise": 0.01}, "rigid"),
        ({"noise": 0.005, "drift": 0.4}, "rigid"),
        ({"noise": 0.005, "keep": "missing"}, "rigid"),
        ({"noise": 0.005, "scale": 0.37}, "similarity"),
        ({"noise": 0.005, "drift": 0.2}, "translation"),
        ({"noise": 0.005}, "none"),
    ],
)
def test_generated_faults_match_evo(cli, tmp_path, fault, model):
    t, p, q = ground_truth(400)
    keep = None
    if fault.pop("keep", None):
        keep = np.ones(t.size, dtype=bool)
        keep[50:90] = False
        keep[::7] = False
    est = estimate_from(t, p, q, keep=keep, **fault)
    gt_path, est_path = write_tum(tmp_path / "gt.txt", t, p, q), write_tum(tmp_path / "est.txt", *est)
    if model == "translation":
        # evo has no translation-only alignment: a ground truth that is the estimate shifted must give t exactly
        _translation_only(cli, tmp_path, t, p, q, fault)
        return
    doc = _compare_everything(cli, est_path, gt_path, "tum", model)
    expected = int(keep.sum()) if keep is not None else 400
    assert doc["trajectory"]["association"]["matched"] == expected


def _translation_only(cli, tmp_path, t, p, q, fault):
    est_t, est_p, est_q = estimate_from(t, p, q, noise=fault["noise"], drift=fault["drift"])
    shift = np.array([1.0, -2.0, 0.25])
    gt_path = write_tum(tmp_path / "gt_t.txt", t, est_p + shift + 0.01, est_q)
    est_path = write_tum(tmp_path / "est_t.txt", est_t, est_p, est_q)
    doc = _document(cli, est_path, gt_path, "--model", "translation")
    np.testing.assert_allclose(doc["transform"]["translation"], shift + 0.01, rtol=1e-12)
    assert doc["trajectory"]["ape"]["rmse"] < 1e-12


def test_clock_offset_matches_evo(cli, tmp_path):
    t, p, q = ground_truth(300)
    est = estimate_from(t, p, q, noise=0.004, clock=0.25)
    gt_path, est_path = write_tum(tmp_path / "gt.txt", t, p, q), write_tum(tmp_path / "est.txt", *est)
    # without the offset no stamp is within 4 ms (the clocks are 7.5 frames apart): exit 1, as evo refuses
    run = cli("align", est_path, gt_path, "--t-max-diff", "0.004")
    assert run.code == 1 and "no poses matched" in run.err and "--t-offset" in run.err
    with pytest.raises(sync.SyncException):
        _evo_pair(est_path, gt_path, "tum", 0.004, 0.0)
    # ... with it every pose matches, as in evo with offset_2
    doc = _compare_everything(cli, est_path, gt_path, "tum", "rigid", extra=("--t-offset", "0.25"), t_offset=0.25)
    assert doc["trajectory"]["association"]["matched"] == 300
    assert doc["trajectory"]["association"]["t_offset"] == 0.25


def test_longer_estimate_and_offset_sign(cli, tmp_path):
    """The estimate longer than the ground truth: evo searches from the ground truth, offset negated."""
    t, p, q = ground_truth(300)
    est = estimate_from(t, p, q, noise=0.003, clock=-0.1)
    keep = np.arange(0, 300, 2)
    gt_path = write_tum(tmp_path / "gt.txt", t[keep], p[keep], q[keep])
    est_path = write_tum(tmp_path / "est.txt", *est)
    doc = _compare_everything(cli, est_path, gt_path, "tum", "rigid", extra=("--t-offset", "-0.1"), t_offset=-0.1)
    assert doc["trajectory"]["association"]["matched"] == 150


def test_align_first_and_origin_match_evo(cli, tmp_path):
    t, p, q = ground_truth(300)
    est = estimate_from(t, p, q, noise=0.004, drift=0.3)
    gt_path, est_path = write_tum(tmp_path / "gt.txt", t, p, q), write_tum(tmp_path / "est.txt", *est)
    doc = _compare_everything(cli, est_path, gt_path, "tum", "rigid", extra=("--align-first", "40"), align_first=40)
    assert doc["trajectory"]["alignment"]["poses_used"] == 40
    doc = _compare_everything(cli, est_path, gt_path, "tum", "none", extra=("--align-origin",), align_origin=True)
    assert doc["trajectory"]["alignment"]["model"] == "origin"


def test_kitti_and_euroc_generated_match_evo(cli, tmp_path):
    t, p, q = ground_truth(250)
    est_t, est_p, est_q = estimate_from(t, p, q, noise=0.01, drift=0.3)
    _compare_everything(
        cli, write_kitti(tmp_path / "e.txt", est_p, est_q), write_kitti(tmp_path / "g.txt", p, q), "kitti"
    )
    est_path = write_euroc(tmp_path / "e.csv", est_t, est_p, est_q)
    gt_path = write_euroc(tmp_path / "g.csv", t, p, q)
    _compare_everything(cli, est_path, gt_path, "euroc")


@pytest.mark.parametrize("fmt", ["tum", "kitti", "euroc"])
def test_written_estimate_reads_back_in_evo(cli, tmp_path, fmt):
    """-o: the aligned estimate in its own format gives evo the same poses, to 1e-12."""
    t, p, q = ground_truth(200)
    est_t, est_p, est_q = estimate_from(t, p, q, noise=0.01, scale=1.0 if fmt != "tum" else 0.5)
    writer = {"tum": write_tum, "euroc": write_euroc}
    if fmt == "kitti":
        est_path, gt_path = write_kitti(tmp_path / "e.txt", est_p, est_q), write_kitti(tmp_path / "g.txt", p, q)
    else:
        ext = "csv" if fmt == "euroc" else "txt"
        est_path = writer[fmt](tmp_path / f"e.{ext}", est_t, est_p, est_q)
        gt_path = writer[fmt](tmp_path / f"g.{ext}", t, p, q)
    model = "similarity" if fmt == "tum" else "rigid"
    out = tmp_path / ("aligned.csv" if fmt == "euroc" else "aligned.txt")
    run = cli("align", est_path, gt_path, "--model", model, "-o", out, "-q")
    assert run.code == 0, run.err
    # evo: the same alignment on the same estimate
    ref = _read_evo(gt_path, fmt)
    est = _read_evo(est_path, fmt)
    moved = copy.deepcopy(est)
    if fmt != "kitti":
        ref_s, est_s = sync.associate_trajectories(ref, est)
        r, tr, s = est_s.align(ref_s, correct_scale=model == "similarity")
    else:
        r, tr, s = copy.deepcopy(est).align(ref, correct_scale=False)
    moved.scale(s)
    from evo.core import lie_algebra

    moved.transform(lie_algebra.se3(r, tr))
    back = _read_evo(out, fmt)
    assert back.num_poses == est.num_poses
    for a, b in zip(back.poses_se3, moved.poses_se3, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * max(1.0, np.abs(b).max()))
    if fmt != "kitti":
        np.testing.assert_array_equal(back.timestamps, est.timestamps)
        norms = np.linalg.norm(back.orientations_quat_wxyz, axis=1)
        assert np.abs(norms - 1).max() < 1e-15 * 4


def test_association_is_evos_on_unsorted_stamps():
    from pointalign.core.trajectories.association import associate_by_time

    rng = np.random.default_rng(3)
    gt = np.arange(200) * 0.05
    est = np.concatenate([gt + rng.uniform(-0.012, 0.012, 200), rng.uniform(20, 30, 300)])[rng.permutation(500)]
    ours = associate_by_time(gt, est, 0.01, 0.0)
    theirs = sync.matching_time_indices(gt, est, 0.01, 0.0)
    assert not ours.sorted_stamps and 100 < ours.count < 200
    np.testing.assert_array_equal(ours.first, theirs[0])
    np.testing.assert_array_equal(ours.second, theirs[1])


def test_one_to_one_where_evo_pairs_twice():
    """--association one-to-one: where evo gives one ground-truth pose to two estimate poses, keep the nearer."""
    from pointalign.core.trajectories.association import associate_by_time

    gt = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    est = np.array([1.0, 2.004, 2.009, 4.0])  # 2.004 and 2.009 both nearest to 2.0
    _short, long_ = sync.matching_time_indices(est, gt, 0.01, 0.0)
    assert long_ == [1, 2, 2, 4]  # evo: ground-truth pose 2 used twice
    ours = associate_by_time(gt, est, 0.01, 0.0, "one-to-one")
    assert ours.first.tolist() == [1, 2, 4] and ours.second.tolist() == [0, 1, 3] and ours.duplicates == 1


@settings(max_examples=150, deadline=None)
@given(
    n_gt=st.integers(1, 60),
    n_est=st.integers(1, 60),
    rate=st.floats(5.0, 200.0),
    jitter=st.floats(0.0, 0.02),
    offset=st.floats(-0.05, 0.05),
    max_diff=st.sampled_from([0.0, 0.005, 0.01, 0.03]),
    seed=st.integers(0, 10_000),
    shuffle=st.booleans(),
)
def test_association_is_evos_minus_its_duplicates(n_gt, n_est, rate, jitter, offset, max_diff, seed, shuffle):
    """Random stamp sets: by default the pairs are evo's exactly; one-to-one, a pose evo uses twice is kept once
    (the nearer)."""
    from pointalign.core.trajectories.association import associate_by_time

    rng = np.random.default_rng(seed)
    gt = 100.0 + np.sort(rng.uniform(0, n_gt / rate, n_gt))
    est = 100.0 + np.sort(rng.uniform(0, n_est / rate, n_est)) + rng.uniform(-jitter, jitter, n_est)
    if shuffle:
        est = est[rng.permutation(n_est)]
    default = associate_by_time(gt, est, max_diff, offset)
    ours = associate_by_time(gt, est, max_diff, offset, "one-to-one")
    second_longer = n_est > n_gt
    short, long_ = (gt, est) if second_longer else (est, gt)
    i_short, i_long = sync.matching_time_indices(short, long_, max_diff, offset if second_longer else -offset)
    evo_pairs = (
        list(zip(i_long, i_short, strict=True)) if not second_longer else list(zip(i_short, i_long, strict=True))
    )
    assert list(zip(default.first.tolist(), default.second.tolist(), strict=True)) == evo_pairs
    assert default.duplicates == ours.duplicates
    ours_pairs = list(zip(ours.first.tolist(), ours.second.tolist(), strict=True))
    assert set(ours_pairs) <= set(evo_pairs)
    assert len(evo_pairs) - len(ours_pairs) == ours.duplicates
    used = [p[1] if second_longer else p[0] for p in evo_pairs]
    if len(set(used)) == len(used):  # evo's pairs one-to-one: ours are exactly evo's, in evo's order
        assert ours_pairs == evo_pairs
