"""``register --pairs auto`` past the budget: when the candidate pairs leave the scans in groups, the pairs
that join groups are tried before any scan is called disconnected; a scan of another object is still left
out, with its reasons (the negative control of every test run). From the CLI, on the bundled scans."""

import json

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.io.clouds.cloud import Cloud
from pointalign.io.clouds.formats import cloud_bytes, read_cloud
from tests.conftest import SAMPLE_DATA

# Long (docs/ci.md): the module's registration takes a minute; one xdist worker computes it for the three tests.
pytestmark = [pytest.mark.long, pytest.mark.xdist_group("register_bridging")]

SCANS = SAMPLE_DATA / "scans"
TRUTH = SAMPLE_DATA / "scans_truth"


def _turn(seed: int) -> Transform:
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    return Transform(Rotation.random(random_state=seed).as_matrix(), rng.uniform(-0.5, 0.5, 3))


def _copy(folder, k: int) -> tuple[str, Transform]:
    """A second look at scan_k: 70 % of its points, moved; its true pose in scan_0's frame."""
    cloud = read_cloud(str(SCANS / f"scan_{k}.ply"))
    keep = np.sort(np.random.default_rng(k).choice(cloud.count, int(0.7 * cloud.count), replace=False))
    move = _turn(10 + k)
    path = folder / f"again_{k}.ply"
    path.write_bytes(cloud_bytes(str(path), Cloud(move.apply(cloud.points[keep]), {})))
    truth = Transform.from_matrix(np.loadtxt(TRUTH / f"scan_{k}.txt")).compose(move.inverse())
    return str(path), truth


def _stranger(folder) -> str:
    """A scan of another object of the same size: one side of a bumpy torus with a fin, 0.5 mm noise."""
    rng = np.random.default_rng(3)
    u, v = rng.uniform(0, 2 * np.pi, (2, 30_000))
    tube = 0.04 * (1 + 0.2 * np.sin(4 * u))
    ring = 0.11 + tube * np.cos(v)
    points = np.column_stack([ring * np.cos(u), ring * np.sin(u), tube * np.sin(v)])
    fin = rng.random(30_000) < 0.15
    count = int(fin.sum())
    points[fin] = np.column_stack([rng.uniform(0.1, 0.2, count), np.zeros(count), rng.uniform(0, 0.06, count)])
    seen = points[points @ np.array([0.3, -0.8, 0.5]) > -0.02]
    path = folder / "torus.ply"
    path.write_bytes(cloud_bytes(str(path), Cloud(seen + rng.normal(0, 0.0005, seen.shape), {})))
    return str(path)


@pytest.fixture(scope="module")
def bridged(tmp_path_factory):
    """scan_0, scan_1 and a second look at each, and a scan of another object; two candidate pairs (each
    scan's nearest by shape: a scan and its second look; and the stranger's), so only a pair outside the
    candidates joins them."""
    from tests.conftest import run_process

    folder = tmp_path_factory.mktemp("bridging")
    copies = [_copy(folder, k) for k in (0, 1)]
    truth = {"scan_0": Transform.identity(3), "scan_1": Transform.from_matrix(np.loadtxt(TRUTH / "scan_1.txt"))}
    truth.update({f"again_{k}": t for k, (_, t) in zip((0, 1), copies, strict=True)})
    paths = [SCANS / "scan_0.ply", SCANS / "scan_1.ply", *(p for p, _ in copies), _stranger(folder)]
    report = folder / "r.html"
    options = ["--max-pairs", "2", "--window", "1", "--allow-disconnected", "--report", report, "--json", "-q"]
    run = run_process("register", *paths, *options)
    assert run.code == 0, run.err
    return json.loads(run.out), truth, report.read_text()


def test_the_candidates_miss_every_bridge_and_a_bridging_pair_connects_them(bridged):
    doc, truth, _ = bridged
    candidates = [(e["source"], e["target"]) for e in doc["edges"] if e["stage"] == "candidate"]
    assert sorted(candidates) == [("again_0", "scan_0"), ("again_1", "scan_1")]
    assert doc["pairs"]["candidates"] == 3 and doc["pairs"]["bridging"] >= 1  # and the stranger's nearest
    assert any(e["stage"] == "bridge" for e in doc["edges"])
    for scan in doc["scans"][:4]:
        found = Transform.from_matrix(scan["pose"])
        assert rotation_difference_deg(found, truth[scan["name"]]) < 0.5, scan["name"]
        assert np.linalg.norm(found.translation - truth[scan["name"]].translation) < 0.002, scan["name"]


def test_another_object_is_tried_against_every_group_and_left_out_with_its_reasons(bridged):
    doc, _, _ = bridged
    assert doc["disconnected"] == ["torus"] and doc["scans"][4]["pose"] is None
    assert not any("torus" in (e["source"], e["target"]) for e in doc["edges"])
    tried = {frozenset((s["source"], s["target"])) for s in doc["skipped"] if "torus" in (s["source"], s["target"])}
    assert tried == {frozenset(("torus", other)) for other in ("scan_0", "scan_1", "again_0", "again_1")}
    stages = [s["stage"] for s in doc["skipped"] if "torus" in (s["source"], s["target"])]
    assert stages.count("candidate") == 1 and stages.count("bridge") == 3, stages  # all the others: bridges
    assert all(s["reason"] for s in doc["skipped"])


def test_the_report_draws_the_graph_by_pose_with_the_refused_pairs_dashed(bridged):
    doc, _, page = bridged
    assert "torus (not connected)" in page
    refused = [line for line in page.split("<line")[1:] if 'stroke="#c0504d" stroke-dasharray' in line]
    assert sum("torus → " in line for line in refused) == 4  # each pair tried for it, with its reason
    assert len(refused) == len([s for s in doc["skipped"] if s["kind"] != "no_predicted_overlap"])
    assert "centroids under their poses" in page
