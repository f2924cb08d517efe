"""`align ESTIMATE GROUNDTRUTH` on trajectory files, from the command line: inputs, errors, gates, outputs, batch."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.conftest import SAMPLE_DATA, run_process
from tests.trajectory_data import estimate_from, ground_truth, write_euroc, write_kitti, write_tum

EST, GT = SAMPLE_DATA / "trajectory_estimate.txt", SAMPLE_DATA / "trajectory_groundtruth.txt"


def _doc(run):
    assert run.code in (0, 3), run.err
    return json.loads(run.out)


@pytest.fixture
def pair(tmp_path):
    t, p, q = ground_truth(200)
    est = estimate_from(t, p, q, noise=0.01, drift=0.2)
    return write_tum(tmp_path / "est.txt", *est), write_tum(tmp_path / "gt.txt", t, p, q)


def _lines(path):
    return path.read_text().splitlines()


def test_sample_pair_sniffed_and_summarised(cli):
    run = cli("align", EST, GT)
    assert run.code == 0, run.err
    assert len(run.out.splitlines()) == 4  # the 4x4 matrix on stdout
    assert "APE translation" in run.err and "RPE" in run.err and "270 poses by timestamp" in run.err
    doc = _doc(cli("align", EST, GT, "--json", "-q"))
    a = doc["trajectory"]["association"]
    assert (a["matched"], a["dropped_estimate"], a["dropped_groundtruth"]) == (270, 0, 730)
    assert doc["transform"]["rotation_angle_deg"] == pytest.approx(40.0, abs=0.5)
    assert 0.015 < doc["trajectory"]["ape"]["rmse"] < 0.03
    assert doc["inputs"][0]["format"] == "tum" and doc["inputs"][0]["points"] == 270


@pytest.mark.parametrize(
    ("line", "message"),
    [
        ("1311868000.5 0 0 abc 0 0 0 1", "line 4, column 4 (tz): expected a number, found 'abc'"),
        ("1311868000.5 0 0 0 0 0 1", "line 4: expected 8 values"),
        ("1311868000.5 0 0 0 0 0 0 0", "line 4: the quaternion has zero length"),
        ("1311868000.5 0 0 nan 0 0 0 1", "line 4, column 4 (tz): not a finite number"),
    ],
)
def test_bad_lines_exit_2_naming_file_line_column(cli, tmp_path, pair, line, message):
    est, gt = pair
    text = _lines(est)
    bad = tmp_path / "bad.txt"
    bad.write_text("\n".join([*text[:3], line, *text[4:]]) + "\n")
    out = tmp_path / "moved.txt"
    run = cli("align", bad, gt, "--format", "tum", "-o", out)
    assert run.code == 2
    assert f"{bad}: {message}" in run.err, run.err
    assert "Traceback" not in run.err and not out.exists()


def test_nan_drop_counts_the_rows(cli, tmp_path, pair):
    est, gt = pair
    text = _lines(est)
    text[5] = " ".join([*text[5].split()[:3], "nan", *text[5].split()[4:]])
    bad = tmp_path / "nan.txt"
    bad.write_text("\n".join(text) + "\n")
    doc = _doc(cli("align", bad, gt, "--nan", "drop", "--json", "-q"))
    assert doc["dropped_rows"] == 1 and doc["trajectory"]["association"]["estimate_poses"] == 199


def test_wrong_format_and_mixed_kinds_exit_2(cli, tmp_path, pair):
    est, gt = pair
    run = cli("align", est, gt, "--format", "kitti")
    assert run.code == 2 and "line 2: expected 12 values" in run.err
    _t, p, q = ground_truth(50)
    kitti = write_kitti(tmp_path / "k.txt", p, q)
    run = cli("align", kitti, gt)
    assert run.code == 2 and "is a KITTI file (no timestamps)" in run.err
    short = write_kitti(tmp_path / "k_short.txt", p[:40], q[:40])
    run = cli("align", short, kitti)
    assert run.code == 2 and "matched by line" in run.err and "40 poses" in run.err
    rows = _lines(kitti)
    rows[2] = " ".join(["2", *rows[2].split()[1:]])
    broken = tmp_path / "k_bad.txt"
    broken.write_text("\n".join(rows) + "\n")
    run = cli("align", broken, kitti, "--format", "kitti")
    assert run.code == 2 and f"{broken}: line 3: columns 1-3, 5-7, 9-11 are not a rotation" in run.err


def test_euroc_header_count_is_checked(cli, tmp_path):
    t, p, q = ground_truth(60)
    path = write_euroc(tmp_path / "gt.csv", t, p, q)
    rows = _lines(path)
    rows[7] = rows[7] + ",1.0"
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(rows) + "\n")
    run = cli("align", bad, path)
    assert run.code == 2 and f"{bad}: line 8: expected 12 values (the header's layout), found 13" in run.err


def test_options_that_do_not_apply(cli, pair):
    est, gt = pair
    pairs = SAMPLE_DATA / "control_points_3d.csv"
    run = cli("align", pairs, "--t-max-diff", "0.02")
    assert run.code == 2 and "--t-max-diff: trajectory options" in run.err
    run = cli("align", pairs, "--model", "none")
    assert run.code == 2 and "--model none applies to trajectories" in run.err
    run = cli("align", est, gt, "--ransac", "--threshold", "0.1")
    assert run.code == 2 and "--ransac does not apply to trajectories" in run.err
    run = cli("align", est, gt, "--model", "similarity", "--align-origin")
    assert run.code == 2 and "--align-origin" in run.err
    run = cli("align", est, gt, "--ape-part", "rotation", "--max-rmse", "1%")
    assert run.code == 2 and "a percentage is of a length" in run.err
    run = cli("align", est, gt, "--model", "none", "--align-first", "10")
    assert run.code == 2 and "fits nothing" in run.err
    run = cli("align", est, gt, "--rpe-delta", "1.5")
    assert run.code == 2 and "whole number of frames" in run.err


def test_columns_by_header_name(cli, tmp_path, pair):
    est, gt = pair
    rows = [r.split() for r in _lines(est)[1:]]
    shuffled = tmp_path / "named.csv"
    lines = ["time,qw,px,py,pz,qx,qy,qz,quality"]
    lines += [",".join([r[0], r[7], r[1], r[2], r[3], r[4], r[5], r[6], "1"]) for r in rows]
    shuffled.write_text("\n".join(lines) + "\n")
    plain = _doc(cli("align", est, gt, "--json", "-q"))
    named = _doc(
        cli("align", shuffled, gt, "--format", "tum", "--columns", "time,px,py,pz,qx,qy,qz,qw", "--json", "-q")
    )
    assert named["trajectory"]["ape"] == plain["trajectory"]["ape"]
    assert named["trajectory"]["rpe"] == plain["trajectory"]["rpe"]
    run = cli("align", shuffled, gt, "--format", "tum", "--columns", "time,px,py,pz,qx,qy,qz,w")
    assert run.code == 2 and "--columns 'w': no such header column" in run.err


def test_gates_exit_3_and_still_write(cli, tmp_path, pair):
    est, gt = pair
    out, res = tmp_path / "aligned.txt", tmp_path / "ape.csv"
    run = cli("align", est, gt, "--max-rmse", "0.001", "--max-rpe", "1", "-o", out, "--residuals-out", res, "--json")
    doc = _doc(run)
    assert run.code == 3 and doc["status"] == "gate_failed"
    gates = {g["name"]: g for g in doc["gates"]}
    assert not gates["max_rmse"]["passed"] and gates["max_rmse"]["value"] == doc["trajectory"]["ape"]["rmse"]
    assert gates["max_rpe"]["passed"] and gates["max_rpe"]["value"] == doc["trajectory"]["rpe"]["translation"]["rmse"]
    assert "gate failed: max_rmse" in run.err
    assert out.exists() and res.exists()
    run = cli("align", est, gt, "--max-rpe", "0.0001", "-q")
    assert run.code == 3 and "max_rpe" in run.err
    assert cli("align", est, gt, "--max-rmse", "1", "--max-p95", "1", "-q").code == 0


def test_residuals_out_per_pose_with_timestamps(cli, tmp_path, pair):
    est, gt = pair
    res = tmp_path / "ape.csv"
    doc = _doc(cli("align", est, gt, "--residuals-out", res, "--json", "-q"))
    rows = _lines(res)
    assert (
        rows[0]
        == "index,estimate_line,groundtruth_line,timestamp,groundtruth_timestamp,ape_translation,ape_rotation_deg"
    )
    values = np.array([[float(c) for c in r.split(",")] for r in rows[1:]])
    assert values.shape[0] == doc["trajectory"]["association"]["matched"]
    assert np.sqrt(np.mean(values[:, 5] ** 2)) == pytest.approx(doc["trajectory"]["ape"]["rmse"], rel=1e-12)
    assert np.abs(values[:, 3] - values[:, 4]).max() <= 0.01
    first_stamp = _lines(est)[1].split()[0]
    assert rows[1].split(",")[3] == first_stamp  # the stamp as written


def test_output_is_the_whole_estimate_and_deterministic(cli, tmp_path):
    t, p, q = ground_truth(200)
    keep = np.ones(200, bool)
    est = estimate_from(t, p, q, noise=0.01, clock=0.5)  # half a second early: some poses match nothing
    est_path, gt_path = write_tum(tmp_path / "e.txt", *est), write_tum(tmp_path / "g.txt", t[keep], p[keep], q[keep])
    outs = []
    for k in range(2):
        out = tmp_path / f"moved{k}.txt"
        res = tmp_path / f"res{k}.csv"
        assert cli("align", est_path, gt_path, "-o", out, "--residuals-out", res, "-q").code == 0
        outs.append((out.read_bytes(), res.read_bytes()))
    assert outs[0] == outs[1]
    assert len(outs[0][0].decode().splitlines()) == 201  # header + every estimated pose, matched or not


def test_similarity_recovers_monocular_scale(cli, tmp_path):
    t, p, q = ground_truth(300)
    est = estimate_from(t, p, q, noise=0.002, scale=0.25)
    doc = _doc(
        cli(
            "align",
            write_tum(tmp_path / "e.txt", *est),
            write_tum(tmp_path / "g.txt", t, p, q),
            "--model",
            "similarity",
            "--json",
            "-q",
        )
    )
    assert doc["transform"]["scale"] == pytest.approx(4.0, rel=1e-2)
    assert doc["trajectory"]["ape"]["rmse"] < 0.01


def test_report_has_views_and_error_over_time(cli, tmp_path):
    report = tmp_path / "traj.html"
    assert cli("align", EST, GT, "--report", report, "-q").code == 0
    page = report.read_text()
    assert page.count("<svg") >= 4 and "Top view" in page and "Error over time" in page
    assert (
        "APE per matched pose" in page and "RPE per pose pair" in page and "time since the first matched pose" in page
    )
    assert 'src="http' not in page and 'href="http' not in page and "<script src" not in page  # self-contained


def test_batch_rows_with_trajectories(cli, tmp_path):
    manifest = tmp_path / "m.csv"
    manifest.write_text(
        "name,source,target,pairs,format,max_rpe,output,model\n"
        f"traj,{EST},{GT},,,0.5,out/aligned.txt,\n"
        f"gated,{EST},{GT},,tum,0.0001,,\n"
        f"sniffed,{EST},{GT},,,,,similarity\n"
        f"pairs,,,{SAMPLE_DATA / 'control_points_3d.csv'},,,,\n"
    )
    results = tmp_path / "r.jsonl"
    run = cli("batch", manifest, "--results", results, "-q")
    records = [json.loads(line) for line in results.read_text().splitlines()]
    by_name = {r["name"]: r for r in records}  # one result document per row, with its row and name
    assert by_name["traj"]["status"] == "ok" and by_name["traj"]["trajectory"]["association"]["matched"] == 270
    assert (tmp_path / "out" / "aligned.txt").exists()
    assert by_name["gated"]["status"] == "gate_failed"
    assert by_name["sniffed"]["model"] == "similarity"
    assert by_name["pairs"]["status"] == "ok" and "trajectory" not in by_name["pairs"]
    assert run.code == 3


def test_whole_process_exit_codes():
    run = run_process("align", EST, GT, "--max-rmse", "0.001", "-q")
    assert run.code == 3 and run.out.count("\n") == 4
    run = run_process("align", EST, GT, "--t-offset", "100")
    assert run.code == 1 and "no poses matched" in run.err


def test_yaw_model_for_vio(cli, tmp_path):
    """4-DoF alignment (gravity known): the rotation is about --up only; a tilted estimate is not levelled."""
    t, p, q = ground_truth(300)
    angle = np.deg2rad(70.0)
    yaw = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    rng = np.random.default_rng(5)
    level = p @ yaw.T + [1.0, 2.0, 0.3] + rng.normal(0, 0.003, p.shape)
    q_yaw = np.array([np.cos(angle / 2), 0, 0, np.sin(angle / 2)])
    from pointalign.io.trajectories.formats import quaternion_multiply

    est_q = quaternion_multiply(q_yaw[None, :], q)
    gt_path = write_tum(tmp_path / "g.txt", t, p, q)
    est_path = write_tum(tmp_path / "e.txt", t, level, est_q)
    doc = _doc(cli("align", est_path, gt_path, "--model", "yaw", "--json", "-q"))
    assert doc["model"] == "yaw" and np.allclose(np.abs(doc["transform"]["rotation_axis"]), [0, 0, 1])
    assert doc["transform"]["rotation_angle_deg"] == pytest.approx(70.0, abs=0.05)
    assert doc["trajectory"]["ape"]["rmse"] < 0.01
    # the same estimate tilted by 5 degrees: rigid removes the tilt, yaw cannot
    tilt = np.deg2rad(5.0)
    r_tilt = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    tilted = write_tum(tmp_path / "tilted.txt", t, level @ r_tilt.T, est_q)
    rigid = _doc(cli("align", tilted, gt_path, "--json", "-q"))["trajectory"]["ape"]["rmse"]
    yawed = _doc(cli("align", tilted, gt_path, "--model", "yaw", "--json", "-q"))["trajectory"]["ape"]["rmse"]
    assert rigid < 0.01 < 0.05 < yawed


def test_library_call_and_light_imports():
    import pointalign

    result = pointalign.align_trajectories(str(EST), str(GT), model="similarity")
    assert result.to_dict()["trajectory"]["association"]["matched"] == 270
    code = (
        "import sys; from pointalign.cli.main import main\n"
        f"try:\n main(['align', {str(EST)!r}, {str(GT)!r}, '-q'])\nexcept SystemExit: pass\n"
        "print(sorted(m for m in ('open3d', 'trimesh', 'scipy.spatial', 'polars') if m in sys.modules))"
    )
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.stdout.strip().splitlines()[-1] == "[]", done.stdout + done.stderr


def test_info_describes_a_trajectory(cli):
    run = cli("info", EST, "--json")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert (doc["kind"], doc["format"], doc["poses"]) == ("trajectory", "tum", 270)
    assert doc["time"]["rate_hz"] == pytest.approx(27.0, rel=0.01) and doc["time"]["sorted"] is True
    pairs = json.loads(cli("info", SAMPLE_DATA / "control_points_3d.csv", "--json").out)
    assert pairs["kind"] == "pairs"


def test_rpe_over_no_pairs_is_null_and_fails_its_gate(cli):
    run = cli("align", EST, GT, "--rpe-delta", "1000", "--max-rpe", "0.1", "--json")
    assert run.code == 3
    doc = json.loads(run.out)
    rpe = doc["trajectory"]["rpe"]
    assert rpe["pairs"] == 0 and rpe["translation"]["rmse"] is None and rpe["rotation"]["max"] is None
    gate = doc["gates"][0]
    assert gate["name"] == "max_rpe" and gate["value"] is None and "over no poses" in gate["reason"]
    assert "gives no pose pairs" in run.err and "NaN" not in run.out


def test_sample_trajectories_are_generated():
    from pointalign.samples.trajectories import FILES, trajectory_pair

    groundtruth, estimate = trajectory_pair()
    assert (SAMPLE_DATA / FILES[0]).read_bytes() == groundtruth
    assert (SAMPLE_DATA / FILES[1]).read_bytes() == estimate


def test_expect_gates_on_the_alignment(cli, tmp_path):
    # the sample estimate is the ground truth turned 40° about z and shifted by (0.5, -0.2, -1)
    angle = np.deg2rad(40.0)
    r = np.array([[np.cos(angle), -np.sin(angle), 0.0], [np.sin(angle), np.cos(angle), 0.0], [0.0, 0.0, 1.0]])
    truth = np.eye(4)
    truth[:3, :3] = r.T
    truth[:3, 3] = -r.T @ np.array([0.5, -0.2, -1.0])
    expect = tmp_path / "truth.txt"
    np.savetxt(expect, truth)
    run = cli("align", EST, GT, "--expect", expect, "--max-rotation-error", "0.5", "--max-translation-error", "0.05")
    assert run.code == 0, run.err
    run = cli("align", EST, GT, "--expect", expect, "--max-rotation-error", "0.01", "-q")
    assert run.code == 3 and "max_rotation_error" in run.err
