"""``--pairing auto`` (the contract's rule): ids, else features; rows never paired by index unless asked."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.io.clouds.formats import cloud_bytes, read_cloud
from pointalign.io.transforms import read_transform

from .conftest import REALDATA, SAMPLE_DATA, needs_realdata, random_rotation, write_pairs

TRUTH = Transform.from_matrix(np.loadtxt(SAMPLE_DATA / "scan_b_from_a_truth.txt"))


def _shuffled_moved_copy(path, ext: str):
    """sample_data/scan_a.ply moved by the shipped truth, its rows shuffled: the same count, no row matches."""
    cloud = read_cloud(str(SAMPLE_DATA / "scan_a.ply"))
    moved = cloud.select(np.random.default_rng(1).permutation(cloud.count))
    moved = moved.moved(TRUTH.apply(moved.points), TRUTH.rotation)
    out = path / f"shuffled.{ext}"
    out.write_bytes(cloud_bytes(str(out), moved))
    source = path / f"scan_a.{ext}"
    source.write_bytes(cloud_bytes(str(source), cloud))
    return source, out


@pytest.mark.parametrize("ext", ["ply", "xyz"])
def test_scan_against_its_shuffled_copy_is_registered_not_paired_by_row(cli, tmp_path, ext):
    source, target = _shuffled_moved_copy(tmp_path, ext)
    run = cli("align", source, target, "--json")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["pairing"] == "features" and doc["pairing_rule"] == "cloud_format"
    found = Transform.from_matrix(doc["transform"]["matrix"])
    assert rotation_difference_deg(found, TRUTH) < 0.01
    assert np.linalg.norm(found.translation - TRUTH.translation) < 1e-4
    assert "pairing rule" in run.err and "never paired by row" in run.err


def _table(path, points, header="x,y,z"):
    path.write_text(header + "\n" + "\n".join(",".join(repr(float(v)) for v in p) for p in points) + "\n")
    return path


def test_two_tables_with_equal_counts_are_not_paired_by_row(cli, tmp_path, rng):
    """Control points in the same order, without ids: still clouds under auto; --pairing index pairs them."""
    x = rng.uniform(-50, 50, (12, 3))
    r = random_rotation(rng, 3)
    y = x @ r.T + [10.0, -3.0, 2.0] + rng.normal(0, 0.001, (12, 3))
    a, b = _table(tmp_path / "a.csv", x), _table(tmp_path / "b.csv", y)
    run = cli("align", a, b, "--json")
    assert run.code == 1  # twelve points are too few to register
    assert json.loads(run.out)["status"] == "error"
    run = cli("align", a, b, "--pairing", "index", "--json")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["pairing"] == "index" and doc["pairing_rule"] == "requested"
    assert np.allclose(doc["transform"]["rotation"], r, atol=1e-4)


def test_rows_paired_by_index_that_do_not_correspond_are_reported_with_a_warning(cli, tmp_path, rng):
    x = rng.uniform(-50, 50, (40, 3))
    y = (x @ random_rotation(rng, 3).T + 5.0)[rng.permutation(40)]
    a, b = _table(tmp_path / "a.csv", x), _table(tmp_path / "b.csv", y)
    run = cli("align", a, b, "--pairing", "index", "--json")
    assert run.code == 0
    doc = json.loads(run.out)
    assert doc["pairing_rule"] == "requested" and "--pairing features" in doc["warnings"][0]


def test_ids_win_and_pairs_files_say_so(cli, tmp_path, rng):
    x = rng.uniform(-5, 5, (8, 3))
    ids = [f"P{i}" for i in range(8)]
    a = tmp_path / "a.csv"
    rows = x.tolist()
    a.write_text("id,x,y,z\n" + "\n".join(f"{ids[i]},{p[0]!r},{p[1]!r},{p[2]!r}" for i, p in enumerate(rows)))
    order = rng.permutation(8)
    b = tmp_path / "b.csv"
    b.write_text("id,x,y,z\n" + "\n".join(f"{ids[i]},{rows[i][0] + 1!r},{rows[i][1]!r},{rows[i][2]!r}" for i in order))
    doc = json.loads(cli("align", a, b, "--json", "-q").out)
    assert doc["pairing"] == "id" and doc["pairing_rule"] == "id_columns"
    assert np.allclose(doc["transform"]["translation"], [1, 0, 0], atol=1e-9)
    pairs = write_pairs(tmp_path / "pairs.csv", x, x + 1.0)
    doc = json.loads(cli("align", pairs, "--json", "-q").out)
    assert doc["pairing"] == "pairs" and doc["pairing_rule"] == "pairs_file"


@pytest.mark.parametrize("count", [10, 9])
def test_tables_of_any_length_and_headerless_text_go_to_features(tmp_path, rng, count):
    from pointalign.pipeline.pairs.pairing import pairing_rule

    x = rng.uniform(0, 1, (10, 3))
    a, b = _table(tmp_path / "a.csv", x), _table(tmp_path / "b.csv", x[:count])
    choice = pairing_rule("auto", read_cloud(str(a)), read_cloud(str(b)))
    assert (choice.pairing, choice.rule) == ("features", "tables_without_ids")
    plain = tmp_path / "c.txt"
    plain.write_text("\n".join(" ".join(repr(float(v)) for v in p) for p in x))
    choice = pairing_rule("auto", read_cloud(str(plain)), read_cloud(str(a)))
    assert (choice.pairing, choice.rule) == ("features", "cloud_format")


@pytest.mark.realdata
@needs_realdata()
def test_real_scan_against_its_transformed_shuffled_copy(cli, tmp_path):
    """PCL's bun4 and bun4 moved by T_ref (the same 10k-odd points), the target's rows shuffled: auto pairs
    them by features, never by row, and recovers T_ref."""
    derived = REALDATA / "pcl_test/derived"
    expected = read_transform(str(derived / "T_ref_bun4_to_transformed.txt"))
    target = read_cloud(str(derived / "bun4_transformed_by_T_ref.ply"))
    shuffled = target.select(np.random.default_rng(7).permutation(target.count))
    path = tmp_path / "bun4_T_ref_shuffled.ply"
    path.write_bytes(cloud_bytes(str(path), shuffled))
    run = cli("align", derived / "bun4.ply", path, "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["pairing"] == "features" and doc["pairing_rule"] == "cloud_format"
    found = Transform.from_matrix(doc["transform"]["matrix"])
    assert rotation_difference_deg(found, expected) < 1e-3
    assert np.linalg.norm(found.translation - expected.translation) < 1e-4
