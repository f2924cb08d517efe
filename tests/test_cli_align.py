"""``pointalign align`` from the command line: every option, every bad input, every exit code."""

import json

import numpy as np
import pytest

from tests.conftest import random_rotation, run_process, write_pairs


@pytest.fixture
def pairs3d(tmp_path, rng):
    x = rng.uniform(-5, 5, (30, 3))
    r = random_rotation(rng, 3)
    y = x @ r.T + np.array([1.0, 2.0, 3.0])
    path = write_pairs(tmp_path / "pairs.csv", x, y)
    return path, r, x, y


def _matrix(text: str) -> np.ndarray:
    return np.array([[float(v) for v in line.split()] for line in text.strip().splitlines()])


def test_default_prints_matrix_and_summary(cli, pairs3d):
    path, r, _, _ = pairs3d
    run = cli("align", path)
    assert run.code == 0, run.err
    m = _matrix(run.out)
    assert m.shape == (4, 4)
    assert np.allclose(m[:3, :3], r, atol=1e-12) and np.allclose(m[:3, 3], [1, 2, 3])
    assert "residuals" in run.err and "rotation" in run.err and "conditioning" in run.err


def test_json_document_follows_the_contract(cli, pairs3d):
    path, r, _, _ = pairs3d
    run = cli("align", path, "--json", "-q")
    assert run.code == 0 and run.err == ""
    doc = json.loads(run.out)
    assert doc["schema"] == "pointalign.result/1" and doc["status"] == "ok"
    assert doc["model"] == "rigid" and doc["dimension"] == 3 and doc["pairing"] == "pairs"
    assert doc["transform"]["maps"] == "source_to_target"
    assert np.allclose(doc["transform"]["rotation"], r, atol=1e-12)
    assert np.allclose(np.array(doc["transform"]["matrix"]) @ np.array(doc["transform"]["inverse"]), np.eye(4))
    for key in ("count", "rmse", "mean", "median", "p95", "max"):
        assert key in doc["residuals"]
    assert doc["inliers"] == {"count": 30, "total": 30, "ratio": 1.0, "threshold": None}
    assert len(doc["conditioning"]["source_singular_values"]) == 3 and doc["conditioning"]["ratio"] > 0.1
    assert doc["ransac"] is None and doc["icp"] is None and doc["gates"] == []
    assert doc["inputs"][0]["points"] == 30 and len(doc["inputs"][0]["sha256"]) == 64
    assert set(doc["timing_s"]) == {"read", "estimate", "total"}


@pytest.mark.parametrize("ext", ["txt", "npy", "json"])
def test_transform_out_formats_round_trip(cli, pairs3d, tmp_path, ext):
    from pointalign import read_transform

    path, r, _, _ = pairs3d
    out = tmp_path / f"T.{ext}"
    run = cli("align", path, "-t", out, "-q")
    assert run.code == 0, run.err
    t = read_transform(str(out))
    assert np.allclose(t.rotation, r, atol=1e-12)
    if ext == "txt":
        assert np.array_equal(np.loadtxt(out), _matrix(run.out))  # full precision, numpy-readable
    if ext == "npy":
        assert np.load(out).dtype == np.float64


def test_model_similarity_and_translation(cli, tmp_path, rng):
    x = rng.uniform(-5, 5, (20, 3))
    r = random_rotation(rng, 3)
    path = write_pairs(tmp_path / "sim.csv", x, 2.5 * x @ r.T + 1.0)
    doc = json.loads(cli("align", path, "--model", "similarity", "--json", "-q").out)
    assert doc["transform"]["scale"] == pytest.approx(2.5)
    shift = write_pairs(tmp_path / "shift.csv", x, x + np.array([1.0, -2.0, 0.5]))
    doc = json.loads(cli("align", shift, "--model", "translation", "--json", "-q").out)
    assert np.allclose(doc["transform"]["translation"], [1.0, -2.0, 0.5])
    assert doc["transform"]["rotation_angle_deg"] == 0.0


def test_method_quaternion_matches_svd(cli, pairs3d):
    path = pairs3d[0]
    a = _matrix(cli("align", path, "-q").out)
    b = _matrix(cli("align", path, "--method", "quaternion", "-q").out)
    assert np.abs(a - b).max() < 1e-10


def test_2d_file_without_header(cli, tmp_path, rng):
    x = rng.uniform(0, 10, (10, 2))
    th = 0.3
    r = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    path = write_pairs(tmp_path / "p2.txt", x, x @ r.T + 3.0, header=False)
    path.write_text(path.read_text().replace(",", " "))
    run = cli("align", path)
    assert run.code == 0, run.err
    assert _matrix(run.out).shape == (3, 3)
    assert np.allclose(_matrix(run.out)[:2, :2], r)


def test_columns_and_weights_column(cli, tmp_path, rng):
    x = rng.uniform(-5, 5, (12, 3))
    r = random_rotation(rng, 3)
    y = x @ r.T
    y[0] += 50.0
    w = np.ones(12)
    w[0] = 0.0
    data = np.column_stack([np.arange(12), y, x, w])
    path = tmp_path / "odd.tsv"
    path.write_text("\n".join("\t".join(repr(float(v)) for v in row) for row in data) + "\n")
    run = cli("align", path, "--columns", "5,6,7,2,3,4", "--weights-column", "8", "-q")
    assert run.code == 0, run.err
    assert np.allclose(_matrix(run.out)[:3, :3], r, atol=1e-10)
    named = tmp_path / "named.csv"
    named.write_text(
        "a,b,c,d,e,f,conf\n" + "\n".join(",".join(repr(float(v)) for v in row[[4, 5, 6, 1, 2, 3, 7]]) for row in data)
    )
    run = cli("align", named, "--columns", "a,b,c,d,e,f", "--weights-column", "conf", "-q")
    assert run.code == 0 and np.allclose(_matrix(run.out)[:3, :3], r, atol=1e-10)


def test_header_aliases_and_default_weight_column(cli, tmp_path, rng):
    x = rng.uniform(-5, 5, (8, 3))
    y = x + 1.0
    y[3] += 9.0
    lines = ["ID;src_x;src_y;src_z;dst_x;dst_y;dst_z;Weight"]
    for i in range(8):
        lines.append(
            ";".join(
                [f"p{i}", *(repr(float(v)) for v in x[i]), *(repr(float(v)) for v in y[i]), "0" if i == 3 else "1"]
            )
        )
    path = tmp_path / "alias.csv"
    path.write_text("# a comment line\n" + "\n".join(lines) + "\n")
    doc = json.loads(cli("align", path, "--json", "-q").out)
    assert np.allclose(doc["transform"]["translation"], 1.0)


def test_residuals_out(cli, pairs3d, tmp_path):
    out = tmp_path / "res.csv"
    assert cli("align", pairs3d[0], "--residuals-out", out, "-q").code == 0
    rows = out.read_text().splitlines()
    assert rows[0].startswith("index,residual,inlier") and len(rows) == 31
    assert rows[1].startswith("0,") and rows[1].split(",")[rows[0].split(",").index("inlier")] == "1"


def test_gates_write_outputs_then_exit_3(cli, tmp_path, rng):
    x = rng.uniform(-5, 5, (30, 3))
    path = write_pairs(tmp_path / "noisy.csv", x, x + rng.normal(0, 0.1, x.shape))
    out = tmp_path / "T.json"
    run = cli("align", path, "--max-rmse", "0.01", "-t", out)
    assert run.code == 3 and "gate failed" in run.err and "max_rmse" in run.err
    doc = json.loads(out.read_text())
    assert doc["status"] == "gate_failed" and doc["gates"][0]["passed"] is False
    assert cli("align", path, "--max-rmse", "1", "--max-p95", "1", "-q").code == 0
    assert cli("align", path, "--max-p95", "0.001%", "-q").code == 3
    run = cli("align", path, "--max-p95", "50%", "--json", "-q")
    gate = json.loads(run.out)["gates"][0]
    assert run.code == 0 and gate["name"] == "max_p95" and gate["limit"] > 1.0  # resolved from the diagonal


def test_existing_output_needs_overwrite(cli, pairs3d, tmp_path):
    out = tmp_path / "T.txt"
    out.write_text("precious\n")
    run = cli("align", pairs3d[0], "-t", out)
    assert run.code == 2 and "already exists" in run.err and "--overwrite" in run.err
    assert out.read_text() == "precious\n"
    assert cli("align", pairs3d[0], "-t", out, "--overwrite", "-q").code == 0
    assert np.loadtxt(out).shape == (4, 4)


def test_quiet_and_verbose(cli, pairs3d):
    assert cli("align", pairs3d[0], "-q").err == ""
    assert "source σ" in cli("align", pairs3d[0], "-v").err


def test_version_and_help(cli):
    run = cli("--version")
    assert run.code == 0 and "0.1.0" in run.out
    run = cli("align", "--help")
    assert run.code == 0 and "Examples" in run.out and "--max-iterations" in run.out


BAD_INPUTS = {
    "empty": (b"", "the file is empty"),
    "header_only": (b"sx,sy,sz,tx,ty,tz\n", "no data rows"),
    "non_numeric": (
        b"sx,sy,sz,tx,ty,tz\n1,2,3,4,5,6\n1,2,abc,4,5,6\n",
        "line 3, column 3 (sz): expected a number, found 'abc'",
    ),
    "nan": (b"sx,sy,sz,tx,ty,tz\n1,2,3,4,5,6\n1,2,3,nan,5,6\n", "line 3, column 4 (tx): expected a finite number"),
    "inf": (b"1 2 3 4 5 6\n1 2 3 4 inf 6\n", "line 2, column 5: expected a finite number, found inf"),
    "ragged": (b"sx,sy,sz,tx,ty,tz\n1,2,3,4,5,6\n1,2,3,4,5\n", "line 3: expected 6 columns, found 5"),
    "five_columns": (b"1,2,3,4,5\n1,2,3,4,5\n", "expected 4 (2-D), 6 (3-D) or 7"),
    "binary": (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "not a text file"),
    "latin1": (b"sx,sy,sz,tx,ty,tz\n1,2,3,4,5,6\n\xe9,2,3,4,5,6\n", "line 3: not UTF-8"),
    "no_names": (b"a,b,c,d,e,f\n1,2,3,4,5,6\n", "header has no source/target coordinate names"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_exit_2_one_line_no_output(cli, tmp_path, case):
    content, fragment = BAD_INPUTS[case]
    path = tmp_path / "bad.csv"
    path.write_bytes(content)
    out = tmp_path / "T.txt"
    run = cli("align", path, "-t", out)
    assert run.code == 2, run.err
    assert fragment in run.err and str(path) in run.err
    assert len(run.err.strip().splitlines()) == 1 and "Traceback" not in run.err
    assert not out.exists() and list(tmp_path.iterdir()) == [path]


def test_missing_file_and_directory(cli, tmp_path):
    run = cli("align", tmp_path / "nope.csv")
    assert run.code == 2 and "no such file" in run.err
    run = cli("align", tmp_path)
    assert run.code == 2 and "is a directory" in run.err


def test_bad_option_values_exit_2(cli, pairs3d):
    path = pairs3d[0]
    for args, fragment in [
        (["--model", "affine"], "affine"),
        (["--max-rmse", "abc"], "expected a number"),
        (["--max-rmse", "-1"], "positive"),
        (["--columns", "1,2,3"], "--columns needs"),
        (["--columns", "1,2,3,4,5,99"], "does not exist"),
        (["--weights-column", "nope"], "no column named 'nope'"),
        (["--pairing", "id"], "two files"),
        (["--ransac"], "needs --threshold"),
        (["--nan", "maybe"], "maybe"),
        (["--min-inlier-ratio", "1.5"], "1.5"),
        (["--method", "quaternion", "--model", "rigid", "--columns", "1,2,4,5"], "3-D only"),
    ]:
        run = cli("align", path, *args)
        assert run.code == 2, (args, run.err)
        assert fragment in run.err, (args, run.err)
        assert len(run.err.strip().splitlines()) == 1, run.err


def test_nan_drop_counts_rows(cli, tmp_path, rng):
    x = rng.uniform(-5, 5, (10, 3))
    path = write_pairs(tmp_path / "p.csv", x, x + 2.0)
    text = path.read_text().splitlines()
    text[3] = "1,2,,4,5,6"
    text[5] = "nan,2,3,4,5,6"
    path.write_text("\n".join(text) + "\n")
    assert cli("align", path).code == 2
    doc = json.loads(cli("align", path, "--nan", "drop", "--json", "-q").out)
    assert doc["dropped_rows"] == 2 and doc["inputs"][0]["points"] == 8
    assert np.allclose(doc["transform"]["translation"], 2.0)


def test_degenerate_exit_1_with_json_error(cli, tmp_path):
    path = tmp_path / "line.csv"
    path.write_text("sx,sy,sz,tx,ty,tz\n0,0,0,0,0,0\n1,1,1,1,1,1\n2,2,2,2,2,2\n")
    run = cli("align", path)
    assert run.code == 1 and "collinear" in run.err
    run = cli("align", path, "--json")
    doc = json.loads(run.out)
    assert run.code == 1 and doc["status"] == "error" and doc["error"]["kind"] == "degenerate"
    few = tmp_path / "few.csv"
    few.write_text("1,2,3,4,5,6\n2,3,4,5,6,7\n")
    run = cli("align", few)
    assert run.code == 1 and "too few points" in run.err


def test_npy_pairs_and_pickles(cli, tmp_path, rng):
    x = rng.uniform(-5, 5, (10, 3))
    path = tmp_path / "pairs.npy"
    np.save(path, np.hstack([x, x + 1.0]))
    run = cli("align", path, "-q")
    assert run.code == 0 and np.allclose(_matrix(run.out)[:3, 3], 1.0)
    pickled = tmp_path / "obj.npy"
    np.save(pickled, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    run = cli("align", pickled)
    assert run.code == 2 and "pickles" in run.err
    odd = tmp_path / "odd.npy"
    np.save(odd, np.zeros((4, 5)))
    assert cli("align", odd).code == 2


def test_two_point_files_by_id_and_index(cli, tmp_path, rng):
    x = rng.uniform(-5, 5, (15, 3))
    r = random_rotation(rng, 3)
    y = x @ r.T + 4.0
    ids = [f"P{i}" for i in range(15)]
    src = tmp_path / "src.csv"
    src.write_text(
        "id,x,y,z\n"
        + "\n".join(f"{ids[i]},{float(x[i, 0])!r},{float(x[i, 1])!r},{float(x[i, 2])!r}" for i in range(15))
    )
    order = rng.permutation(15)[:13]  # shuffled, two ids missing from the target
    dst = tmp_path / "dst.csv"
    dst.write_text(
        "ID,X,Y,Z\n"
        + "\n".join(f"{ids[i]},{float(y[i, 0])!r},{float(y[i, 1])!r},{float(y[i, 2])!r}" for i in order)
        + "\nQ9,0,0,0\n"
    )
    doc = json.loads(cli("align", src, dst, "--json", "-q").out)
    assert doc["pairing"] == "id" and np.allclose(doc["transform"]["rotation"], r, atol=1e-12)
    assert doc["pairing_detail"]["matched"] == 13 and doc["pairing_detail"]["unmatched_source"] == 2
    assert doc["pairing_detail"]["unmatched_target_ids"] == ["Q9"]
    plain_src = tmp_path / "a.csv"  # tables of points without ids: clouds under auto, by row with --pairing index
    plain_dst = tmp_path / "b.csv"
    plain_src.write_text("x,y,z\n" + "\n".join(",".join(repr(float(v)) for v in p) for p in x))
    plain_dst.write_text("x,y,z\n" + "\n".join(",".join(repr(float(v)) for v in p) for p in y))
    doc = json.loads(cli("align", plain_src, plain_dst, "--json", "-q", "--pairing", "index").out)
    assert doc["pairing"] == "index" and np.allclose(doc["transform"]["rotation"], r, atol=1e-12)
    assert cli("align", plain_src, plain_dst, "-q").code == 1  # auto: features, too few points
    run = cli("align", plain_src, dst, "--pairing", "index")
    assert run.code == 2 and "same number of points" in run.err
    run = cli("align", plain_src, dst)  # auto: counts differ, no ids on both sides -> features, too few points
    assert run.code == 1 and "too few points for registration without correspondences" in run.err


def test_no_traceback_for_internal_errors_without_v(monkeypatch, cli, pairs3d):
    import importlib

    pipeline = importlib.import_module("pointalign.pipeline.pairs.align_pairs")

    def boom(*args, **kwargs):
        raise RuntimeError("synthetic bug")

    monkeypatch.setattr(pipeline, "estimate", boom)
    run = cli("align", pairs3d[0])
    assert run.code == 70 and "internal error" in run.err and "Traceback" not in run.err
    run = cli("align", pairs3d[0], "-v")
    assert run.code == 70 and "Traceback" in run.err


def test_whole_process_exit_codes(pairs3d, tmp_path):
    run = run_process("align", pairs3d[0], "--json", "-q")
    assert run.code == 0 and json.loads(run.out)["status"] == "ok"
    run = run_process("align", tmp_path / "missing.csv")
    assert run.code == 2 and run.err.startswith("pointalign: error:") and "Traceback" not in run.err
    run = run_process("align")
    assert run.code == 2 and len(run.err.strip().splitlines()) == 1


def test_unwritable_output_is_bad_input_not_a_bug(cli, pairs3d):
    run = cli("align", pairs3d[0], "-t", "/proc/pointalign_T.txt", "-q")  # a folder no one can create files in
    assert run.code == 2 and "cannot write" in run.err and "/proc/pointalign_T.txt" in run.err


def test_pairs_of_one_or_four_dimensions_are_refused(cli, tmp_path):
    """An .npy of shape (N, 2) or (N, 8) has an even column count but makes 1-D or 4-D pairs (fuzz seed 53:
    a mutated header turned the sample's (40, 6) into (40, 2), and the uncertainty of a 1-D fit was exit 70)."""
    import numpy as np

    for columns, d in ((2, 1), (8, 4)):
        path = tmp_path / f"pairs{columns}.npy"
        np.save(path, np.random.default_rng(0).normal(size=(40, columns)))
        run = cli("align", path)
        assert run.code == 2 and f"make {d}-D pairs" in run.err and str(path) in run.err
