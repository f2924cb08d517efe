"""``pointalign register`` against a wrong edge the two-cloud pipeline cannot refuse, from the CLI.

A terrain strip whose stretch x in [3, 4] repeats x in [1, 2]: scan B (x in [0, 2]) and scan C (x in
[3, 5]) fit each other well with B's repeat on C's (a fitness of 0.5, no rival: nothing tells that pair
apart from a true partial overlap), while A (the whole strip) places each of them uniquely. The wrong
edge is a loop closure that disagrees with the two others by the repeat's 2 units: it is pruned and
listed with its reason, and the poses are those of the right edges."""

import json

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.io.clouds.cloud import Cloud
from pointalign.io.clouds.formats import cloud_bytes


def _height(bumps: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    x = np.where((x >= 3) & (x < 4), x - 2, x)  # the repeat
    return sum(h * np.exp(-((x - bx) ** 2 + (y - by) ** 2) / (2 * s * s)) for bx, by, s, h in bumps)


def _write_strip(folder, seed):
    """A, B and C (each a sampling of its own, in a frame of its own) and their true poses in the strip's."""
    rng = np.random.default_rng(seed)
    bumps = np.column_stack(
        [
            rng.uniform(-0.2, 5.2, 120),
            rng.uniform(-0.2, 1.2, 120),
            rng.uniform(0.05, 0.15, 120),
            rng.uniform(-0.25, 0.25, 120),
        ]
    )
    poses = {}
    for name, (low, high) in (("A", (0, 5)), ("B", (0, 2)), ("C", (3, 5))):
        count = int((high - low) * 6000)
        x, y = rng.uniform(low, high, count), rng.uniform(0, 1, count)
        points = np.column_stack([x, y, _height(bumps, x, y)]) + rng.normal(0, 0.001, (count, 3))
        angle = rng.uniform(-np.pi, np.pi)
        turn = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1.0]])
        poses[name] = Transform(turn, rng.uniform(-1, 1, 3))
        (folder / f"{name}.ply").write_bytes(cloud_bytes(f"{name}.ply", Cloud(poses[name].inverse().apply(points), {})))
    return folder, poses


@pytest.fixture(scope="module")
def strip(tmp_path_factory):
    return _write_strip(tmp_path_factory.mktemp("strip"), seed=3)


@pytest.mark.long
def test_a_loop_closure_on_a_repeated_structure_is_pruned_and_reported(cli, strip):
    folder, truth = strip
    run = cli("register", *(folder / f"{n}.ply" for n in "ABC"), "--pairs", "all", "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    edges = {(e["source"], e["target"]): e for e in doc["edges"]}
    # The premise: the pipeline verifies the wrong pair (if it ever refuses it, this case tests nothing).
    assert set(edges) == {("B", "A"), ("C", "A"), ("C", "B")} and doc["skipped"] == [], doc["skipped"]
    wrong = edges[("C", "B")]
    assert wrong["kind"] == "loop" and wrong["pruned"] and "disagree" in wrong["pruned_reason"]
    assert 0.4 < wrong["fitness"] < 0.6  # a fit as good as a true half overlap
    assert wrong["residual"]["translation"] == pytest.approx(2.0, abs=0.05)  # the repeat's length
    assert not edges[("B", "A")]["pruned"] and not edges[("C", "A")]["pruned"]
    assert doc["graph"]["edges_pruned"] == 1 and doc["graph"]["edges_kept"] == 2
    for scan in doc["scans"]:
        expected = truth["A"].inverse().compose(truth[scan["name"]])
        found = Transform.from_matrix(scan["pose"])
        assert rotation_difference_deg(found, expected) < 0.2, scan["name"]
        assert np.linalg.norm(found.translation - expected.translation) < 0.005, scan["name"]


@pytest.mark.parametrize(("seed", "source"), [(2, "C"), (10, "C"), (9, "B")])
def test_the_repeat_is_not_taken_for_the_whole_scan(cli, tmp_path, seed, source):
    # With these seeds RANSAC's largest consensus places the part scan onto A shifted by the repeat's 2 units
    # (a coarse fitness of about 0.7); the true pose (the part scan wholly inside A) is the consensus the
    # matches left unexplained hold (pipeline/clouds/challenger.py): it fits the whole scan and wins.
    folder, truth = _write_strip(tmp_path, seed=seed)
    run = cli("align", folder / f"{source}.ply", folder / "A.ply", "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    found = Transform.from_matrix(np.array(doc["transform"]["matrix"]))
    expected = truth["A"].inverse().compose(truth[source])
    assert doc["verification"]["verdict"] == "confident"
    assert np.linalg.norm(found.translation - expected.translation) < 0.005
    assert rotation_difference_deg(found, expected) < 0.2
