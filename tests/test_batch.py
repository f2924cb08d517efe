"""``pointalign batch``: manifests with broken rows, exit codes, JUnit, results, jobs and a Dask cluster."""

import json
import shutil
import xml.etree.ElementTree as ET

import pytest

from tests.conftest import SAMPLE_DATA, run_process

MANIFEST = """name,pairs,source,target,transform_out,ransac,threshold,max_rmse,model
survey,control_points_3d.csv,,,out/T_survey.json,true,0.05,0.02,
survey-plain,control_points_3d.csv,,,,,,0.02,
missing,nope.csv,,,,,,,
scans,,scan_a.ply,scan_b.ply,out/T_scans.txt,,,,
degenerate,line.csv,,,,,,,
bad-model,control_points_3d.csv,,,,,,,affine
"""


@pytest.fixture
def manifest(tmp_path):
    for name in ("control_points_3d.csv", "scan_a.ply", "scan_b.ply"):
        shutil.copy(SAMPLE_DATA / name, tmp_path / name)
    (tmp_path / "line.csv").write_text("sx,sy,sz,tx,ty,tz\n0,0,0,0,0,0\n1,1,1,1,1,1\n2,2,2,2,2,2\n")
    path = tmp_path / "m.csv"
    path.write_text(MANIFEST)
    return path


def _records(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def _without_timing(records):
    return [{k: v for k, v in r.items() if k != "timing_s"} for r in records]


def test_broken_rows_do_not_stop_the_others(manifest, tmp_path):
    results, junit, report = tmp_path / "r.jsonl", tmp_path / "j.xml", tmp_path / "b.html"
    run = run_process("batch", manifest, "--results", results, "--junit", junit, "--report", report, cwd=tmp_path)
    assert run.code == 2, run.err  # the worst row: bad input
    records = _records(results)
    assert [r["status"] for r in records] == ["ok", "gate_failed", "error", "ok", "error", "error"]
    assert records[2]["error"]["kind"] == "bad_input" and "nope.csv: no such file" in records[2]["error"]["message"]
    assert records[4]["error"]["kind"] == "degenerate" and "collinear" in records[4]["error"]["message"]
    assert records[0]["ransac"]["threshold"] == 0.05 and records[3]["pairing"] == "features"
    # out/ did not exist: a batch creates its output folders
    assert (tmp_path / "out/T_survey.json").exists() and (tmp_path / "out/T_scans.txt").exists()
    assert "survey-plain" in run.err and "gate_failed" in run.err  # the summary table
    suite = ET.parse(junit).getroot().find("testsuite")
    assert suite.get("tests") == "6" and suite.get("failures") == "1" and suite.get("errors") == "3"
    cases = {c.get("name"): c for c in suite.findall("testcase")}
    assert cases["survey-plain"].find("failure").get("type") == "gate_failed"
    assert cases["degenerate"].find("error").get("type") == "degenerate"
    assert cases["survey"].find("failure") is None and cases["survey"].find("error") is None
    page = report.read_text()
    assert page.count("<tr>") == 7 and "survey-plain" in page and "gate_failed" in page and "http" not in page


def test_exit_code_is_the_worst_rows(tmp_path):
    shutil.copy(SAMPLE_DATA / "control_points_3d.csv", tmp_path / "p.csv")
    (tmp_path / "ok.jsonl").write_text('{"pairs": "p.csv", "ransac": true, "threshold": 0.05}\n')
    assert run_process("batch", tmp_path / "ok.jsonl", "-q").code == 0
    (tmp_path / "gate.jsonl").write_text(
        '{"pairs": "p.csv", "max_rmse": 0.001}\n{"pairs": "p.csv", "threshold": 0.05}\n'
    )
    assert run_process("batch", tmp_path / "gate.jsonl", "-q").code == 3
    (tmp_path / "line.csv").write_text("0,0,0,0,0,0\n1,1,1,1,1,1\n2,2,2,2,2,2\n")
    (tmp_path / "fail.jsonl").write_text('{"pairs": "line.csv"}\n{"pairs": "p.csv", "max_rmse": 0.001}\n')
    assert run_process("batch", tmp_path / "fail.jsonl", "-q").code == 1
    (tmp_path / "broken.jsonl").write_text('{"pairs": "p.csv"}\n{not json\n')
    run = run_process("batch", tmp_path / "broken.jsonl")
    assert run.code == 2 and "line 2" in run.err


def test_jobs_1_and_2_give_identical_results(manifest, tmp_path):
    for jobs in ("1", "2"):
        run = run_process(
            "batch",
            manifest,
            "--jobs",
            jobs,
            "--results",
            tmp_path / f"r{jobs}.jsonl",
            "-q",
            "--overwrite",
            cwd=tmp_path,
        )
        assert run.code == 2, run.err
    assert _without_timing(_records(tmp_path / "r1.jsonl")) == _without_timing(_records(tmp_path / "r2.jsonl"))


def test_skip_existing_resumes(manifest, tmp_path):
    assert run_process("batch", manifest, "-q", cwd=tmp_path).code == 2
    run = run_process("batch", manifest, "--skip-existing", "--results", tmp_path / "r.jsonl", "-q", cwd=tmp_path)
    assert run.code == 2  # the broken rows are still broken
    statuses = [r["status"] for r in _records(tmp_path / "r.jsonl")]
    assert statuses[0] == "skipped" and statuses[3] == "skipped" and statuses[1] == "gate_failed"
    again = run_process("batch", manifest, "-q", cwd=tmp_path)  # outputs exist, no --overwrite: those rows fail
    assert again.code == 2


@pytest.mark.long
def test_dask_local_cluster_gives_the_same_results(manifest, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        run = run_process(
            "batch",
            manifest,
            "--scheduler",
            cluster.scheduler_address,
            "--results",
            tmp_path / "dask.jsonl",
            "-q",
            "--overwrite",
            cwd=tmp_path,
        )
    assert run.code == 2, run.err
    local = run_process("batch", manifest, "--results", tmp_path / "local.jsonl", "-q", "--overwrite", cwd=tmp_path)
    assert local.code == 2
    assert _without_timing(_records(tmp_path / "dask.jsonl")) == _without_timing(_records(tmp_path / "local.jsonl"))


def test_bad_batch_options(manifest, tmp_path):
    run = run_process("batch", manifest, "--jobs", "2", "--scheduler", "tcp://127.0.0.1:1")
    assert run.code == 2 and "choose one" in run.err
    run = run_process("batch", manifest, "--scheduler", "tcp://127.0.0.1:1", "-q")
    assert run.code == 2 and "cannot reach the Dask scheduler" in run.err
    run = run_process("batch", tmp_path / "none.csv")
    assert run.code == 2 and "no such file" in run.err


def test_internal_error_in_a_row_is_isolated(tmp_path, monkeypatch):
    import importlib

    from pointalign.io.manifest import read_manifest
    from pointalign.pipeline.batch.run import run_row

    shutil.copy(SAMPLE_DATA / "control_points_3d.csv", tmp_path / "p.csv")
    (tmp_path / "m.jsonl").write_text('{"pairs": "p.csv"}\n')
    align_module = importlib.import_module("pointalign.pipeline.pairs.align_pairs")
    monkeypatch.setattr(align_module, "estimate", lambda *a, **k: 1 / 0)
    record = run_row(read_manifest(str(tmp_path / "m.jsonl"))[0], str(tmp_path), {})
    assert record["status"] == "error" and record["exit_code"] == 70
    error = record["result"]["error"]
    assert error["kind"] == "internal" and "\n" not in error["message"] and "ZeroDivisionError" in error["traceback"]
