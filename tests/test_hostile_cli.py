"""Hostile input through the command line (issue #11): transforms, tables, manifests, options, batch
workers, escaping, SIGTERM and outputs that must never be replaced."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from .conftest import SAMPLE_DATA, run_process

PAIRS = SAMPLE_DATA / "control_points_3d.csv"
TRUTH = SAMPLE_DATA / "control_points_3d_truth.txt"
SCAN_A, SCAN_B = SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply"


def _document(matrix) -> str:
    return json.dumps({"schema": "pointalign.result/1", "transform": {"matrix": matrix}})


# -- 4: transforms hold finite JSON numbers only ---------------------------------------------------------------

EYE = np.eye(4).tolist()


def _with(value):
    m = [row[:] for row in EYE]
    m[0][3] = value
    return m


@pytest.mark.parametrize(
    ("name", "content"),
    [
        ("nan.npy", None),
        ("nan.json", _document(EYE).replace('"matrix": [[1.0', '"matrix": [[NaN')),
        ("inf.json", _document(EYE).replace('"matrix": [[1.0', '"matrix": [[Infinity')),
        ("null.json", _document(_with(None))),
        ("string.json", _document(_with("1"))),
        ("bool.json", _document(_with(True))),
        ("deep.json", "[" * 100_000 + "]" * 100_000),
    ],
)
@pytest.mark.parametrize("use", ["apply", "expect", "check", "init"])
def test_bad_transforms_exit_2_in_every_use(cli, tmp_path, name, content, use):
    path = tmp_path / name
    if content is None:
        m = np.eye(4)
        m[0, 3] = np.nan
        np.save(path, m)
    else:
        path.write_text(content)
    out = tmp_path / "moved.ply"
    args = {
        "apply": ("apply", path, SCAN_A, "-o", out),
        "expect": ("align", PAIRS, "--expect", path, "--max-rotation-error", "1"),
        "check": ("check", SCAN_A, SCAN_B, "--transform", path),
        "init": ("align", SCAN_A, SCAN_B, "--pairing", "nearest", "--init", path),
    }[use]
    run = cli(*args)
    assert run.code == 2, (run.code, run.err)
    assert str(path) in run.err and "Traceback" not in run.err
    assert not out.exists()


# -- 7: a one-line table of millions of cells ------------------------------------------------------------------


def test_one_line_table_of_millions_of_cells_is_refused(cli, tmp_path):
    path = tmp_path / "wide.csv"
    path.write_bytes(b",".join([b"1"] * 2_000_000) + b"\n")
    run = cli("info", path)
    assert run.code == 2, run.err
    assert str(path) in run.err and "columns" in run.err


# -- 8, 15: manifests --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "text", "fragment"),
    [
        ("deep.jsonl", '{"pairs": ' + "[" * 100_000 + "]" * 100_000 + "}\n", "line 1"),
        ("cell.csv", "pairs,name\n" + "x" * 200_000 + ",a\n", "line 2"),
    ],
)
def test_malformed_manifests_exit_2(cli, tmp_path, name, text, fragment):
    path = tmp_path / name
    path.write_text(text)
    run = cli("batch", path)
    assert run.code == 2, (run.code, run.err)
    assert str(path) in run.err and fragment in run.err


@pytest.mark.parametrize(
    ("field", "value", "fragment"),
    [
        ("columns", 5, "columns"),
        ("seed", 1e400, "seed"),
        ("max_iterations", 1e400, "max_iterations"),
        ("max_iterations", 2.9, "whole number"),
        ("max_rotation_error", -1, "max-rotation-error"),
        ("model", 5, "model"),
    ],
)
def test_manifest_option_values_are_checked(cli, tmp_path, field, value, fragment):
    row = {"pairs": str(PAIRS), "name": "r", field: value}
    if field == "max_rotation_error":
        row["expect"] = str(TRUTH)
    if field in ("seed", "max_iterations"):
        row.update({"ransac": True, "threshold": 0.5})
    manifest = tmp_path / "m.jsonl"
    manifest.write_text(json.dumps(row).replace("Infinity", "1e400") + "\n")
    results = tmp_path / "results.jsonl"
    run = cli("batch", manifest, "--results", results)
    assert run.code == 2, (run.code, run.err)
    record = json.loads(results.read_text())
    assert record["status"] == "error" and record["error"]["kind"] == "bad_input", record
    assert fragment in record["error"]["message"]


def test_csv_manifest_line_numbers_count_comment_lines(cli, tmp_path):
    manifest = tmp_path / "m.csv"
    manifest.write_text("# a comment\npairs,name\n# another\n" + f"{PAIRS},a\n" + f"{PAIRS},b,extra\n")
    run = cli("batch", manifest)
    assert run.code == 2
    assert "line 5" in run.err, run.err


# -- 8: option ranges ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "args",
    [
        ("align", PAIRS, "--ransac", "--threshold", "1e300"),
        ("align", SCAN_A, SCAN_B, "--voxel", "1e-300"),
        ("align", PAIRS, "--ransac", "--threshold", "0.5", "--seed", "1e400"),
        ("align", PAIRS, "--ransac", "--threshold", "0.5", "--max-iterations", "1e400"),
        ("align", PAIRS, "--expect", TRUTH, "--max-rotation-error", "nan"),
    ],
)
def test_option_ranges_exit_2(cli, args):
    run = cli(*args)
    assert run.code == 2, (run.code, run.err)
    assert "Traceback" not in run.err and "RuntimeWarning" not in run.err


# -- 6: batch rows that die, hang or collide ------------------------------------------------------------------


def test_two_rows_naming_one_output_are_refused_before_anything_runs(cli, tmp_path):
    manifest = tmp_path / "m.csv"
    manifest.write_text(f"pairs,transform_out\n{PAIRS},T.txt\n{PAIRS},./T.txt\n")
    run = cli("batch", manifest)
    assert run.code == 2
    assert "line 3" in run.err and "T.txt" in run.err
    assert not (tmp_path / "T.txt").exists()


def test_batch_help_says_a_row_without_a_timeout_can_hold_the_batch(cli):
    run = cli("batch", "--help")
    assert run.code == 0
    text = " ".join(run.out.split())
    assert "--row-timeout" in text and "holds the batch" in text, text


def test_row_timeout_stops_a_long_row_and_the_others_finish(tmp_path):
    # the long row (a registration of two 1M-point clouds) takes about 6 s idle, the quick one (a fit of
    # pairs) 0.012 s: 2 s stops the one and leaves the other 100 times its time, also on a loaded machine
    # (where a 0.25 s limit once stopped the quick row too)
    rng = np.random.default_rng(0)
    cloud = rng.random((1_000_000, 3))
    np.save(tmp_path / "big_a.npy", cloud)
    np.save(tmp_path / "big_b.npy", cloud[::-1] + 0.01)
    manifest = tmp_path / "m.jsonl"
    rows = [
        {"name": "long", "source": str(tmp_path / "big_a.npy"), "target": str(tmp_path / "big_b.npy"),
         "transform_out": "long.txt"},
        {"name": "quick", "pairs": str(PAIRS), "transform_out": "quick.txt"},
    ]
    manifest.write_text("".join(json.dumps(r) + "\n" for r in rows))
    results, junit = tmp_path / "r.jsonl", tmp_path / "j.xml"
    run = run_process("batch", manifest, "--row-timeout", "2", "--results", results, "--junit", junit)
    records = {r["name"]: r for r in map(json.loads, results.read_text().splitlines())}
    assert records["long"]["status"] == "error" and records["long"]["error"]["kind"] == "timeout", records
    assert records["quick"]["status"] == "ok"
    assert run.code == 1, run.err
    assert (tmp_path / "quick.txt").exists() and not (tmp_path / "long.txt").exists()
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".pointalign-")]
    ET.parse(junit)


class _Abort:
    """Unpickled in the worker, it kills it (as a native abort would)."""

    def __reduce__(self):
        return (os.abort, ())


def test_a_dead_worker_is_its_rows_error_and_the_others_finish(tmp_path):
    from pointalign.io.manifest import Row
    from pointalign.pipeline.batch.workers import run_in_workers

    rows = [
        Row(1, 2, "fine", {"pairs": str(PAIRS)}),
        Row(2, 3, "dies", {"pairs": str(PAIRS), "crash": _Abort()}),
        Row(3, 4, "fine too", {"pairs": str(PAIRS)}),
    ]
    records = dict(run_in_workers(rows, (str(tmp_path), {}, False, False), 2, None))
    assert sorted(records) == [0, 1, 2]
    assert records[1]["status"] == "error" and records[1]["result"]["error"]["kind"] == "worker_died"
    assert "SIGABRT" in records[1]["result"]["error"]["message"]
    assert records[0]["status"] == records[2]["status"] == "ok"


# -- 9, 10: user text is neither markup nor XML-breaking ------------------------------------------------------


def test_square_brackets_in_paths_and_names_are_shown_as_written(cli, tmp_path):
    folder = tmp_path / "m[" / "b]"  # a file under m[/b]/
    folder.mkdir(parents=True)
    pairs = folder / "cp[red]3.csv"
    pairs.write_bytes(PAIRS.read_bytes())
    run = cli("align", pairs, "-t", folder / "T.txt")
    assert run.code == 0, run.err
    assert "cp[red]3.csv" in run.err.replace("\n", "")
    manifest = tmp_path / "m.csv"
    manifest.write_text(f"pairs,name\n{pairs},[scan 1]\n")
    run = cli("batch", manifest)
    assert run.code == 0, run.err
    assert "[scan 1]" in run.err


def test_junit_is_well_formed_with_control_characters(cli, tmp_path):
    manifest = tmp_path / "m.jsonl"
    manifest.write_text(json.dumps({"pairs": str(PAIRS), "name": "row\x01\x1b[31m"}) + "\n")
    manifest.write_text(manifest.read_text() + json.dumps({"pairs": "missing\x01.csv", "name": "b\x02"}) + "\n")
    junit = tmp_path / "j.xml"
    run = cli("batch", manifest, "--junit", junit)
    assert run.code == 2
    cases = ET.parse(junit).getroot().iter("testcase")
    assert [c.get("name") for c in cases] == ["row\\x01\\x1b[31m", "b\\x02"]


# -- 11: SIGTERM cleans up like SIGINT --------------------------------------------------------------------------


def test_sigterm_exits_143_and_leaves_no_temporary(tmp_path):
    code = (
        "import sys, time\n"
        "import pointalign.io.writers.atomic as out\n"
        "real = out.os.chmod\n"
        "def slow(*a):\n"
        "    print('writing', flush=True)\n"
        "    time.sleep(30)\n"
        "out.os.chmod = slow\n"
        "from pointalign.cli.main import main\n"
        "main(sys.argv[1:])\n"
    )
    process = subprocess.Popen(
        [sys.executable, "-c", code, "align", str(PAIRS), "-t", str(tmp_path / "T.txt")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
    )
    assert process.stdout.readline().strip() == "writing"
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 143, err
    assert "terminated" in err
    assert os.listdir(tmp_path) == []


# -- 13: --overwrite never replaces an input or a special file ---------------------------------------------------


def test_overwrite_refuses_an_input_as_output(cli, tmp_path):
    cloud = tmp_path / "a.ply"
    cloud.write_bytes(SCAN_A.read_bytes())
    T = tmp_path / "T.txt"
    T.write_text("1 0 0 1\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    run = cli("apply", T, cloud, "-o", cloud, "--overwrite")
    assert run.code == 2 and "is also an input" in run.err
    assert cloud.read_bytes() == SCAN_A.read_bytes()
    pairs = tmp_path / "p.csv"
    pairs.write_bytes(PAIRS.read_bytes())
    run = cli("align", pairs, "--residuals-out", pairs, "--overwrite")
    assert run.code == 2 and "is also an input" in run.err
    assert pairs.read_bytes() == PAIRS.read_bytes()


def test_report_must_be_html(cli, tmp_path):
    target = tmp_path / "b.pcd"
    run = cli("align", PAIRS, "--report", target, "--overwrite")
    assert run.code == 2 and ".html" in run.err
    assert not target.exists()


@pytest.mark.parametrize("kind", ["symlink", "fifo"])
def test_overwrite_never_replaces_a_special_file(cli, tmp_path, kind):
    out = tmp_path / "T.txt"
    if kind == "symlink":
        (tmp_path / "elsewhere.txt").write_text("keep\n")
        os.symlink(tmp_path / "elsewhere.txt", out)
    else:
        os.mkfifo(out)
    run = cli("align", PAIRS, "-t", out, "--overwrite")
    assert run.code == 2 and "not a regular file" in run.err, run.err
    assert os.path.islink(out) if kind == "symlink" else not os.path.isfile(out)


# -- 15: messages -------------------------------------------------------------------------------------------------


def test_stl_output_without_faces_names_the_file(cli, tmp_path):
    T = tmp_path / "T.txt"
    T.write_text("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    cloud = tmp_path / "points.xyz"
    cloud.write_text("0 0 0\n1 0 0\n0 1 0\n")
    out = tmp_path / "out.stl"
    run = cli("apply", T, cloud, "-o", out)
    assert run.code == 2 and str(out) in run.err and "faces" in run.err


def test_a_newline_in_a_file_name_is_shown_not_collapsed(cli, tmp_path):
    run = cli("info", tmp_path / "two\nlines.csv")
    assert run.code == 2
    assert "two\\nlines.csv" in run.err




def test_a_nul_byte_in_a_manifest_path_is_that_rows_error(cli, tmp_path):
    manifest = tmp_path / "m.csv"
    manifest.write_text(f"name,pairs,transform_out\nbad,{PAIRS}\0,T\0.txt\ngood,{PAIRS},T.txt\n")
    results = tmp_path / "r.jsonl"
    run = cli("batch", manifest, "--results", results)
    assert run.code == 2, run.err
    records = {r["name"]: r for r in map(json.loads, results.read_text().splitlines())}
    assert records["bad"]["error"]["kind"] == "bad_input" and "NUL" in records["bad"]["error"]["message"]
    assert records["good"]["status"] == "ok"
