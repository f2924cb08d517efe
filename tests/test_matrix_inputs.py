"""Transform files where pairs are expected, and published ground-truth matrices that are almost orthonormal."""

from __future__ import annotations

import json

import numpy as np
import pytest

from .conftest import SAMPLE_DATA, random_rotation


@pytest.mark.parametrize("ext", ["txt", "npy"])
def test_a_4x4_matrix_given_as_pairs_is_refused(cli, tmp_path, rng, ext):
    m = np.eye(4)
    m[:3, :3] = random_rotation(rng, 3)
    m[:3, 3] = [1e6, 2e5, 30.0]
    path = tmp_path / f"T.{ext}"
    if ext == "txt":
        np.savetxt(path, m)
    else:
        np.save(path, m)
    run = cli("align", path)
    assert run.code == 2, run.out
    assert "looks like a transform" in run.err and str(path) in run.err and run.out == ""
    assert len(run.err.strip().splitlines()) == 1


def _published(rng, digits: int) -> tuple[np.ndarray, np.ndarray]:
    """A pose as ground-truth files print it: the rotation rounded to ``digits`` decimals (3DMatch's gt.log
    rotations are orthonormal to about 1e-5), and the exact one."""
    exact = np.eye(4)
    exact[:3, :3] = random_rotation(rng, 3)
    exact[:3, 3] = [0.4, -1.2, 2.5]
    printed = exact.copy()
    printed[:3, :3] = np.round(exact[:3, :3], digits)
    return printed, exact


def test_published_ground_truth_rounded_to_1e5_is_accepted_and_projected(cli, tmp_path, rng):
    from pointalign.core.geometry.orthonormal import orthonormality_deviation
    from pointalign.core.geometry.transform import Transform, rotation_difference_deg

    printed, exact = _published(rng, 5)
    _, deviation = orthonormality_deviation(printed[:3, :3])
    assert 1e-6 < deviation < 1e-4  # what Transform.from_matrix (tolerance 1e-6) refuses
    truth = tmp_path / "gt.txt"
    np.savetxt(truth, printed, fmt="%.5f")
    cloud = tmp_path / "a.csv"
    points = rng.uniform(-1, 1, (200, 3))
    cloud.write_text("x,y,z\n" + "\n".join(",".join(repr(float(v)) for v in p) for p in points))
    moved = tmp_path / "b.csv"
    run = cli("apply", truth, cloud, "-o", moved)
    assert run.code == 0, run.err
    assert "projected onto the nearest rotation" in run.err
    # check --transform, --expect, --init: all accepted, and the document says so.
    run = cli("check", cloud, moved, "--transform", truth, "--json")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert any("projected onto the nearest rotation" in w for w in doc["warnings"])
    rotation = np.array(doc["transform"]["rotation"])
    assert np.abs(rotation @ rotation.T - np.eye(3)).max() < 1e-12 and np.linalg.det(rotation) > 0
    found = Transform.from_matrix(doc["transform"]["matrix"])
    assert rotation_difference_deg(found, Transform.from_matrix(exact)) < 1e-3
    run = cli("align", cloud, moved, "--pairing", "index", "--expect", truth, "--max-rotation-error", "0.01", "--json")
    assert run.code == 0, run.err
    assert any("projected" in w and "gt.txt" in w for w in json.loads(run.out)["warnings"])
    run = cli("align", cloud, moved, "--pairing", "nearest", "--init", truth, "--json")
    assert run.code == 0, run.err
    assert any("projected" in w for w in json.loads(run.out)["warnings"])


def test_matrices_further_from_a_rotation_are_still_refused(cli, tmp_path, rng):
    printed, _ = _published(rng, 3)  # orthonormal to ~1e-3: not a rotation written with too few digits
    bad = tmp_path / "bad.txt"
    np.savetxt(bad, printed, fmt="%.3f")
    sheared = np.eye(4)
    sheared[0, 1] = 1e-3
    shear = tmp_path / "shear.txt"
    np.savetxt(shear, sheared)
    for path in (bad, shear):
        run = cli("apply", path, SAMPLE_DATA / "scan_a.ply", "-o", tmp_path / "out.ply")
        assert run.code == 2 and "not a scaled rotation" in run.err and str(path) in run.err
        assert not (tmp_path / "out.ply").exists()


def test_similarity_scale_survives_the_projection(tmp_path, rng):
    from pointalign.io.transforms import read_transform_noted

    printed, _ = _published(rng, 6)
    printed[:3, :3] *= 1.000012  # a 12 ppm scale, as survey transforms carry
    path = tmp_path / "s.txt"
    np.savetxt(path, printed, fmt="%.17g")
    transform, note = read_transform_noted(str(path))
    assert note is not None and abs(transform.scale - 1.000012) < 1e-6
