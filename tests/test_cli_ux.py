"""The command line as a user meets it: help, hints, -v/-q on the group, '-' for stdin/stdout, the summary's
layout, the progress line, completion, and the PTS and E57 formats."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from pointalign.io.clouds.formats import read_cloud
from pointalign.io.transforms import read_transform
from tests.conftest import REPO, SAMPLE_DATA, Run, run_process

PAIRS = SAMPLE_DATA / "control_points_3d.csv"
SCAN_A, SCAN_B = SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply"
TRUTH = SAMPLE_DATA / "scan_b_from_a_truth.txt"


def piped(*args: object, stdin: bytes = b"", env: dict[str, str] | None = None) -> tuple[int, bytes, str]:
    """``python -m pointalign ARGS`` with ``stdin`` piped in; (exit code, stdout bytes, stderr text)."""
    full_env = {**os.environ, "PYTHONPATH": str(REPO / "src"), **(env or {})}
    done = subprocess.run(
        [sys.executable, "-m", "pointalign", *map(str, args)], input=stdin, capture_output=True, env=full_env
    )
    return done.returncode, done.stdout, done.stderr.decode()


def in_terminal(*args: object, columns: int = 80, env: dict[str, str] | None = None) -> Run:
    """Run the CLI with stderr on a pseudo-terminal ``columns`` wide; stdout is piped."""
    import pty

    main, secondary = pty.openpty()
    import fcntl
    import struct
    import termios

    fcntl.ioctl(secondary, termios.TIOCSWINSZ, struct.pack("HHHH", 50, columns, 0, 0))
    full_env = {**os.environ, "PYTHONPATH": str(REPO / "src"), "COLUMNS": str(columns), **(env or {})}
    full_env.pop("NO_COLOR", None)
    process = subprocess.Popen(
        [sys.executable, "-m", "pointalign", *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=secondary,
        stdin=subprocess.DEVNULL,
        env=full_env,
    )
    os.close(secondary)
    chunks = []
    while True:
        try:
            chunk = os.read(main, 65536)
        except OSError:  # the terminal closed: the process is done
            break
        if not chunk:
            break
        chunks.append(chunk)
    out = process.stdout.read().decode() if process.stdout else ""
    code = process.wait(timeout=600)
    os.close(main)
    return Run(code, out, b"".join(chunks).decode(errors="replace"))


# --- help, hints, the group's options ---------------------------------------------------------------


def test_no_command_prints_the_help(cli):
    run = cli()
    assert run.code == 2  # click's group: no command is a usage error, with the whole help
    assert "Usage: pointalign [OPTIONS] COMMAND" in run.err and "Commands:" in run.err and "align" in run.err
    assert run.out == ""


def test_usage_errors_keep_clicks_hint(cli):
    run = cli("align", "--bogus")
    assert run.code == 2
    assert run.err.count("\n") == 1  # still one line
    assert "No such option '--bogus'" in run.err and "Try 'pointalign align --help' for help." in run.err
    assert "Try 'pointalign --help' for help." in cli("alig").err


def test_quiet_and_verbose_on_the_group(cli):
    loud = cli("align", PAIRS)
    quiet = cli("-q", "align", PAIRS)
    assert loud.code == quiet.code == 0 and loud.out == quiet.out
    assert "residuals" in loud.err and quiet.err == ""
    verbose = cli("-v", "align", PAIRS)
    assert "source σ" in verbose.err  # what -v adds to the summary
    assert "source σ" not in loud.err


# --- '-' for standard input and output --------------------------------------------------------------


def test_pairs_from_standard_input(cli):
    code, out, err = piped("align", "-", "-q", stdin=PAIRS.read_bytes())
    assert code == 0, err
    assert out.decode() == cli("align", PAIRS, "-q").out


def test_apply_from_stdin_to_stdout_with_a_format(cli, tmp_path):
    code, out, err = piped("apply", TRUTH, "-", "-o", "-", "--format", "xyz", stdin=SCAN_A.read_bytes())
    assert code == 0, err
    assert "wrote standard output" in err
    moved = np.loadtxt(out.decode().splitlines(), usecols=(0, 1, 2))
    expected = read_transform(str(TRUTH)).apply(read_cloud(str(SCAN_A)).points)
    assert moved.shape == expected.shape
    np.testing.assert_allclose(moved, expected, atol=1e-6)
    # no --format: the output takes the input's format (sniffed from its first bytes)
    code, out, _ = piped("apply", TRUTH, "-", "-o", "-", "-q", stdin=SCAN_A.read_bytes())
    assert code == 0 and out.startswith(b"ply\nformat binary_little_endian")
    assert not (tmp_path / "-").exists() and not os.path.exists("-")


def test_residuals_and_results_to_stdout(cli, tmp_path):
    run = cli("align", PAIRS, "--residuals-out", "-", "-q")
    assert run.code == 0
    lines = run.out.splitlines()
    assert lines[0].startswith("index,id,residual,inlier,") and len(lines) == 41  # the matrix is not printed too
    run = cli("align", PAIRS, "-t", "-", "--format", "json", "-q")
    assert run.code == 0 and json.loads(run.out)["schema"] == "pointalign.result/1"
    run = cli("align", PAIRS, "--report", "-", "-q")
    assert run.code == 0 and run.out.startswith("<!DOCTYPE html>") and run.out.rstrip().endswith("</html>")
    manifest = tmp_path / "m.csv"
    manifest.write_text(f"pairs\n{PAIRS}\n{PAIRS}\n")
    run = cli("batch", manifest, "--results", "-", "-q")
    assert run.code == 0
    documents = [json.loads(line) for line in run.out.splitlines()]
    assert [d["status"] for d in documents] == ["ok", "ok"]


def test_stdio_misuse_is_refused(cli, tmp_path):
    run = cli("align", PAIRS, "--residuals-out", "-", "--json")
    assert run.code == 2 and "both want standard output" in run.err
    run = cli("align", PAIRS, "--residuals-out", "-", "--report", "-")
    assert run.code == 2 and "only one output can be '-'" in run.err
    run = cli("align", "-", "-")
    assert run.code == 2 and "only one input can be '-'" in run.err
    (tmp_path / "out").mkdir()
    run = cli("align", PAIRS, "-t", tmp_path / "out" / "-")
    assert run.code == 2 and "a file named '-' is refused" in run.err
    assert not (tmp_path / "out" / "-").exists()
    run = cli("batch", "-")
    assert run.code == 2 and "MANIFEST '-' (standard input) is not supported" in run.err
    manifest = tmp_path / "m.csv"
    manifest.write_text(f"pairs,transform_out\n{PAIRS},-\n")
    run = cli("batch", manifest, "-q")
    assert run.code == 2 and not (tmp_path / "-").exists()


def test_info_and_check_read_stdin():
    code, out, err = piped("info", "-", "--json", stdin=SCAN_B.read_bytes())
    assert code == 0, err
    assert json.loads(out)["points"] == read_cloud(str(SCAN_B)).count
    code, out, err = piped(
        "check", SCAN_A, "-", "--transform", TRUTH, "--residuals-out", "-", "-q", stdin=SCAN_B.read_bytes()
    )
    assert code == 0, err
    assert out.decode().splitlines()[0] == "index,residual,inlier"


# --- the summary's layout ---------------------------------------------------------------------------


def test_summary_off_a_terminal_pads_nothing_and_keeps_matrix_rows(cli):
    run = cli("align", PAIRS)
    lines = run.err.splitlines()
    assert all(line == line.rstrip() for line in lines)
    start = lines.index("  matrix (source → target)")
    rows = [line.split() for line in lines[start + 1 : start + 5]]
    matrix = np.array([[float(v) for v in row] for row in rows])
    np.testing.assert_allclose(matrix, np.loadtxt(run.out.splitlines()), rtol=1e-11, atol=1e-9)


def test_summary_in_an_80_column_terminal_keeps_matrix_rows_whole():
    run = in_terminal("align", PAIRS, columns=80)
    assert run.code == 0
    text = run.err.replace("\r", "")
    import re

    plain = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", text).splitlines()
    start = next(i for i, line in enumerate(plain) if "matrix (source" in line)
    rows = plain[start + 1 : start + 5]
    assert all(len(row) <= 80 and len(row.split()) == 4 for row in rows), rows


# --- progress ---------------------------------------------------------------------------------------


def test_progress_stages_reach_a_listener():
    from pointalign import progress
    from pointalign.pipeline.align import align

    seen: list[tuple[str, str]] = []
    with progress.listening(lambda stage, detail: seen.append((stage, detail))):
        align(str(SCAN_A), str(SCAN_B), pairing="features")
    stages = [s for s, _ in seen]
    assert stages[:2] == ["reading", "reading"] and seen[0][1] == str(SCAN_A)
    assert stages.index("features") < stages.index("RANSAC") < stages.index("ICP level 1/2")
    assert stages.index("ICP level 1/2") < stages.index("ICP level 2/2") < stages.index("residuals")
    seen.clear()
    align(str(SCAN_A), str(SCAN_B), pairing="features")  # outside the block: nobody listens
    assert seen == []


@pytest.mark.long
def test_progress_line_only_on_a_terminal(cli):
    shown = in_terminal("align", SCAN_A, SCAN_B, "--pairing", "features", env={"POINTALIGN_PROGRESS_AFTER": "0"})
    assert shown.code == 0 and "ICP level 2/2" in shown.err
    quiet = in_terminal("-q", "align", SCAN_A, SCAN_B, "--pairing", "features", env={"POINTALIGN_PROGRESS_AFTER": "0"})
    assert quiet.code == 0 and quiet.err == ""
    piped_run = run_process("align", SCAN_A, SCAN_B, "--pairing", "features", env={"POINTALIGN_PROGRESS_AFTER": "0"})
    assert piped_run.code == 0 and "ICP level" not in piped_run.err and "RANSAC:" not in piped_run.err


# --- completion -------------------------------------------------------------------------------------


def test_shell_completion_completes_commands_and_choices():
    def complete(words: str, cword: int) -> str:
        env = {"_POINTALIGN_COMPLETE": "bash_complete", "COMP_WORDS": words, "COMP_CWORD": str(cword)}
        run = run_process(env=env)
        assert run.code == 0
        return run.out

    assert "plain,align" in complete("pointalign al", 1).splitlines()
    assert {"plain,plane", "plain,point"} <= set(complete("pointalign align --icp-method ", 3).splitlines())
    assert "plain,--e57-pose" in complete("pointalign info --e57", 2).splitlines()
    script = run_process(env={"_POINTALIGN_COMPLETE": "bash_source"})
    assert "_pointalign_completion()" in script.out and "complete -o nosort -F" in script.out


# --- PTS and E57 ------------------------------------------------------------------------------------


def test_leica_pts_with_point_counts(cli, tmp_path):
    rng = np.random.default_rng(3)
    points = rng.normal(size=(30, 3)) * 5
    lines = []
    for start, stop in ((0, 20), (20, 30)):  # two scans, each after its count line
        lines.append(str(stop - start))
        lines += [
            f"{x:.4f} {y:.4f} {z:.4f} {-2000 + i} {i % 256} 10 20"
            for i, (x, y, z) in enumerate(points[start:stop], start)
        ]
    path = tmp_path / "scan.pts"
    path.write_text("\n".join(lines) + "\n")
    run = cli("info", path, "--json")
    assert run.code == 0, run.err
    info = json.loads(run.out)
    assert info["points"] == 30
    assert [(a["name"], a["dtype"]) for a in info["attributes"]] == [
        ("intensity", "int32"),
        ("red", "uint8"),
        ("green", "uint8"),
        ("blue", "uint8"),
    ]
    cloud = read_cloud(str(path))
    np.testing.assert_allclose(cloud.points, np.round(points, 4))
    assert cloud.attributes["intensity"][-1] == -1971
    path.write_text("\n".join(["31", *lines[1:]]) + "\n")
    bad = cli("info", path)
    assert bad.code == 2 and "line 1: the PTS point count says 31 + 10 = 41 points, found 30 rows" in bad.err


def _quaternion(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    return np.array([np.cos(angle / 2), *(np.sin(angle / 2) * axis)])


def _write_e57(path, scans) -> None:  # type: ignore[no-untyped-def]
    pye57 = pytest.importorskip("pye57")
    e57 = pye57.E57(str(path), mode="w")
    for name, local, rotation, translation in scans:
        n = local.shape[0]
        data = {
            "cartesianX": local[:, 0].copy(),
            "cartesianY": local[:, 1].copy(),
            "cartesianZ": local[:, 2].copy(),
            "intensity": np.linspace(0.0, 1.0, n),
            "colorRed": np.full(n, 200, np.uint8),
            "colorGreen": np.arange(n, dtype=np.uint8),
            "colorBlue": np.zeros(n, np.uint8),
        }
        e57.write_scan_raw(data, name=name, rotation=rotation, translation=translation)
    e57.close()


def test_e57_multi_scan_poses_applied_or_kept(cli, tmp_path):
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(5)
    first, second = rng.normal(size=(50, 3)), rng.normal(size=(40, 3)) + 3
    q1, t1 = _quaternion(np.array([0.2, 0.3, 1.0]), 0.7), np.array([500000.0, 4100000.0, 80.0])
    q2, t2 = np.array([1.0, 0, 0, 0]), np.array([1.0, 2.0, 3.0])
    path = tmp_path / "site.e57"
    _write_e57(path, [("north", first, q1, t1), ("south", second, q2, t2)])
    r1 = Rotation.from_quat([*q1[1:], q1[0]]).as_matrix()

    run = cli("info", path, "--json")
    assert run.code == 0, run.err
    info = json.loads(run.out)
    assert info["points"] == 90 and info["e57_pose"] == "apply"
    assert info["scans"] == [{"name": "north", "points": 50}, {"name": "south", "points": 40}]
    cloud = read_cloud(str(path))
    np.testing.assert_allclose(cloud.points[:50], first @ r1.T + t1, atol=1e-6)
    np.testing.assert_allclose(cloud.points[50:], second + t2, atol=1e-9)
    assert cloud.attributes["scan"].tolist() == [0] * 50 + [1] * 40

    keep = cli("info", path, "--e57-pose", "keep", "--e57-scan", "1", "--json")
    assert keep.code == 0, keep.err
    bounds = json.loads(keep.out)["bounds"]
    np.testing.assert_allclose(bounds["min"], first.min(axis=0), atol=1e-9)
    refused = cli("info", path, "--e57-pose", "keep")
    assert refused.code == 2 and "--e57-scan N" in refused.err
    assert cli("info", path, "--e57-scan", "3").code == 2

    # apply: written back as two scans in the common frame, attributes kept
    shift = tmp_path / "T.txt"
    shift.write_text("1 0 0 10\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    out = tmp_path / "moved.e57"
    run = cli("apply", shift, path, "-o", out)
    assert run.code == 0, run.err
    moved = read_cloud(str(out))
    np.testing.assert_allclose(moved.points, cloud.points + np.array([10.0, 0, 0]), atol=1e-6)
    assert moved.attributes["green"].tolist() == cloud.attributes["green"].tolist()
    assert json.loads(cli("info", out, "--json").out)["scans"] == info["scans"]

    # keep: the scan moves in its own frame and keeps its pose
    out_keep = tmp_path / "kept.e57"
    assert cli("apply", shift, path, "-o", out_keep, "--e57-pose", "keep", "--e57-scan", "1").code == 0
    again = read_cloud(str(out_keep))  # read with the pose applied
    np.testing.assert_allclose(again.points, (first + np.array([10.0, 0, 0])) @ r1.T + t1, atol=1e-5)
    assert cli("info", out_keep, "--e57-pose", "keep", "--json").code == 0


def test_e57_through_align(cli, tmp_path):
    a, b = read_cloud(str(SCAN_A)).points, read_cloud(str(SCAN_B)).points
    identity = np.array([1.0, 0, 0, 0])
    _write_e57(tmp_path / "a.e57", [("a", a, identity, np.zeros(3))])
    _write_e57(tmp_path / "b.e57", [("b", b, identity, np.zeros(3))])
    run = cli("align", tmp_path / "a.e57", tmp_path / "b.e57", "--pairing", "features", "-q")
    assert run.code == 0, run.err
    found = np.loadtxt(run.out.splitlines())
    truth = np.loadtxt(TRUTH)
    assert np.abs(found[:3, 3] - truth[:3, 3]).max() < 0.005
