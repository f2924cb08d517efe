"""``pointalign register`` on the bundled multi-scan sample and on small synthetic cases, from the CLI."""

import json

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.io.clouds.formats import read_cloud
from pointalign.io.transforms import format_matrix
from pointalign.pipeline.many_scans.graph.pose_graph import Edge, solve
from tests.conftest import SAMPLE_DATA

SCANS = SAMPLE_DATA / "scans"
TRUTH = SAMPLE_DATA / "scans_truth"
THREE = [SCANS / f"scan_{k}.ply" for k in (0, 1, 4)]  # 0 sees 1 and 4 (72 degrees either side)


def _truth(name: str) -> Transform:
    return Transform.from_matrix(np.loadtxt(TRUTH / f"{name}.txt"))


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    """One run on three sample scans with every output; its files and stdout, shared by the checks."""
    from pointalign.cli.main import main

    folder = tmp_path_factory.mktemp("register")
    args = [*map(str, THREE), "-o", str(folder / "merged.ply"), "--poses-out", str(folder / "poses")]
    args += ["--report", str(folder / "r.html"), "-q", "--json"]
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as done:
        main(["register", *args])
    assert done.value.code == 0
    return folder, json.loads(out.getvalue())


@pytest.mark.long
@pytest.mark.xdist_group("register_many_three")
def test_sample_scans_land_on_their_true_poses(three):
    folder, doc = three
    assert doc["schema"] == "pointalign.register/1" and doc["reference"] == "scan_0"
    for scan in doc["scans"]:
        found = Transform.from_matrix(np.loadtxt(folder / "poses" / f"{scan['name']}.txt"))
        truth = _truth(scan["name"])
        assert rotation_difference_deg(found, truth) < 0.5
        assert np.linalg.norm(found.translation - truth.translation) < 0.002
        assert np.allclose(found.matrix, scan["pose"])


@pytest.mark.long  # shares the module's registration of three scans
@pytest.mark.xdist_group("register_many_three")
def test_document_lists_edges_with_information_and_residuals(three):
    _, doc = three
    assert doc["pairs"]["candidates"] == 3 and len(doc["edges"]) == 3 and doc["skipped"] == []
    kinds = sorted(e["kind"] for e in doc["edges"])
    assert kinds == ["loop", "tree", "tree"]
    for edge in doc["edges"]:
        information = np.array(edge["information"])
        assert information.shape == (6, 6) and np.allclose(information, information.T)
        assert np.linalg.eigvalsh(information).min() > 0
        assert 0 < edge["fitness"] <= 1 and edge["residual"]["displacement"] < edge["icp_distance"]
    assert doc["graph"]["nodes"] == 3 and doc["graph"]["edges_pruned"] == 0


@pytest.mark.long  # shares the module's registration of three scans
@pytest.mark.xdist_group("register_many_three")
def test_merged_cloud_keeps_attributes_and_scan_index(three):
    folder, doc = three
    merged = read_cloud(str(folder / "merged.ply"))
    counts = [s["points"] for s in doc["scans"]]
    assert merged.count == sum(counts)
    assert np.array_equal(merged.attributes["scan"], np.repeat(np.arange(len(counts)), counts))
    assert "intensity" in merged.attributes
    page = (folder / "r.html").read_text()
    assert "pose graph" in page and "top view" in page and page.count("<circle") > 3


def test_thinned_merged_cloud(cli, tmp_path):
    run = cli("register", *THREE[:2], "-o", tmp_path / "thin.ply", "--voxel", "0.01", "-q")
    assert run.code == 0, run.err
    thin = read_cloud(str(tmp_path / "thin.ply"))
    full = sum(read_cloud(str(p)).count for p in THREE[:2])
    assert 0 < thin.count < full / 4 and set(thin.attributes["scan"].tolist()) == {0, 1}


def test_stdout_has_each_pose_when_no_output_is_named(cli):
    run = cli("register", *THREE[:2], "--reference", "scan_1", "-q")
    assert run.code == 0, run.err
    lines = run.out.splitlines()
    assert lines[0] == "# scan_0" and lines[5] == "# scan_1"
    found = Transform.from_matrix(np.loadtxt(lines[1:5]))
    truth = _truth("scan_1").inverse().compose(_truth("scan_0"))
    assert rotation_difference_deg(found, truth) < 0.5
    assert np.allclose(np.loadtxt(lines[6:10]), np.eye(4))


@pytest.mark.long
def test_a_foreign_object_stays_unconnected_and_the_others_unchanged(cli, tmp_path, rng):
    box = rng.uniform(-0.1, 0.1, (6000, 3))  # a cloud with no surface: nothing of it lies on the sample object
    lines = ["ply", "format ascii 1.0", "element vertex 6000", "property float x", "property float y",
             "property float z", "end_header"] + [" ".join(f"{v:.6f}" for v in p) for p in box]  # fmt: skip
    (tmp_path / "plate.ply").write_text("\n".join(lines) + "\n")
    scans = [*THREE[:2], tmp_path / "plate.ply"]
    failed = cli("register", *scans, "-q", "--poses-out", tmp_path / "none.json")
    assert failed.code == 1 and "plate" in failed.err and "reached by no verified edge" in failed.err
    assert not (tmp_path / "none.json").exists()
    run = cli("register", *scans, "--allow-disconnected", "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["disconnected"] == ["plate"] and doc["scans"][2]["pose"] is None
    assert {(s["source"], s["target"]) for s in doc["skipped"]} == {("plate", "scan_0"), ("plate", "scan_1")}
    alone = json.loads(cli("register", *THREE[:2], "--json", "-q").out)
    assert doc["scans"][1]["pose"] == alone["scans"][1]["pose"]


@pytest.mark.long
def test_same_bytes_whatever_the_number_of_jobs(cli, tmp_path):
    one = cli("register", *THREE, "--poses-out", tmp_path / "one.json", "-q")
    two = cli("register", *THREE, "--poses-out", tmp_path / "two.json", "--jobs", "2", "-q")
    assert one.code == two.code == 0, two.err
    strip = lambda p: {k: v for k, v in json.loads(p.read_text()).items() if k != "timing_s"}  # noqa: E731
    assert strip(tmp_path / "one.json") == strip(tmp_path / "two.json")


def test_manifest_with_a_fixed_scan(cli, tmp_path):
    for k in (0, 1, 4):
        (tmp_path / f"pose_{k}.txt").write_text(format_matrix(_truth(f"scan_{k}").matrix))
    rows = ["path,pose,fixed"] + [
        f"{THREE[i]},pose_{k}.txt,{'true' if k == 4 else 'false'}" for i, k in enumerate((0, 1, 4))
    ]
    (tmp_path / "scans.csv").write_text("\n".join(rows) + "\n")
    run = cli("register", tmp_path / "scans.csv", "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert [s["fixed"] for s in doc["scans"]] == [False, False, True]
    assert any(e["kind"] == "prior" for e in doc["edges"])
    held = Transform.from_matrix(doc["scans"][2]["pose"])
    assert rotation_difference_deg(held, _truth("scan_4")) < 1e-3


@pytest.mark.parametrize(
    ("rows", "message"),
    [
        ("path,colour\nscan.ply,red\n", "unknown field 'colour'"),
        ("path,fixed\nscan.ply,true\n", "a fixed scan needs its pose"),
        ("name\nx\n", "no path"),
    ],
)
def test_bad_manifests_exit_2_naming_the_line(cli, tmp_path, rows, message):
    (tmp_path / "scans.csv").write_text(rows)
    run = cli("register", tmp_path / "scans.csv")
    assert run.code == 2 and message in run.err and "line 2" in run.err


def test_bad_inputs_exit_2_and_write_nothing(cli, tmp_path):
    assert cli("register", THREE[0]).code == 2
    missing = cli("register", THREE[0], tmp_path / "nope.ply", "-o", tmp_path / "m.ply")
    assert missing.code == 2 and "nope.ply" in missing.err and not (tmp_path / "m.ply").exists()
    (tmp_path / "pairs.txt").write_text("scan_0 scan_1\nscan_0 ghost\n")
    bad = cli("register", *THREE[:2], "--pairs-file", tmp_path / "pairs.txt")
    assert bad.code == 2 and "line 2, column 2: no scan named 'ghost'" in bad.err
    (tmp_path / "m.ply").write_text("x")
    exists = cli("register", *THREE[:2], "-o", tmp_path / "m.ply")
    assert exists.code == 2 and "already exists" in exists.err
    assert cli("register", *THREE[:2], "--reference", "ghost").code == 2


def test_information_matrix_matches_open3d(rng):
    o3d = pytest.importorskip("open3d")
    from pointalign.pipeline.many_scans.edges.information import information_matrix

    source = rng.normal(size=(500, 3))
    turn = Transform(np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]), np.array([0.1, 0.2, 0.3]))
    target = turn.apply(source) + rng.normal(0, 0.01, source.shape)
    mine = information_matrix(source, target, turn.matrix, 0.05)
    pcd = [o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p)) for p in (source, target)]
    theirs = o3d.pipelines.registration.get_information_matrix_from_point_clouds(pcd[0], pcd[1], 0.05, turn.matrix)
    assert np.allclose(mine, np.asarray(theirs), rtol=1e-9, atol=1e-9)


def _edge(source, target, matrix, fitness=0.8):
    return Edge(source, target, matrix, np.eye(6) * 1e4, fitness, 0.001, 0.002, np.zeros(3), np.eye(3) * 0.01)


def test_a_loop_closure_that_disagrees_is_pruned_and_reported():
    poses = [Transform(_turn(10.0 * k), np.array([0.05 * k, 0.0, 0.0])).matrix for k in range(4)]
    edges = [_edge(k + 1, k, np.linalg.inv(poses[k]) @ poses[k + 1], 0.9) for k in range(3)]
    edges.append(_edge(3, 0, np.linalg.inv(poses[0]) @ poses[3]))  # a consistent loop closure
    wrong = Transform(_turn(25.0), np.array([0.02, 0.0, 0.0])).matrix @ np.linalg.inv(poses[0]) @ poses[2]
    edges.append(_edge(2, 0, wrong, 0.5))  # a wrong one
    graph = solve(4, edges, 0)
    assert set(graph.pruned) == {4}
    for k in range(4):
        assert np.allclose(graph.poses[k], poses[k], atol=1e-6)


def _turn(degrees: float) -> np.ndarray:
    a = np.radians(degrees)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


@pytest.mark.long
def test_dask_scheduler_gives_the_same_document(tmp_path):
    distributed = pytest.importorskip("distributed")
    from tests.conftest import run_process

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        dask = run_process("register", *THREE[:2], "--scheduler", cluster.scheduler_address, "--json", "-q")
    local = run_process("register", *THREE[:2], "--json", "-q")
    assert dask.code == local.code == 0, dask.err
    strip = lambda text: {k: v for k, v in json.loads(text).items() if k != "timing_s"}  # noqa: E731
    assert strip(dask.out) == strip(local.out)
    refused = run_process("register", *THREE[:2], "--scheduler", "tcp://127.0.0.1:1", "-q")
    assert refused.code == 2 and "cannot reach the Dask scheduler" in refused.err


@pytest.mark.long
def test_sequential_sweep_with_initial_poses_and_refine(cli, tmp_path):
    poses = tmp_path / "init"
    poses.mkdir()
    for k in (0, 1, 4):
        (poses / f"scan_{k}.txt").write_text(format_matrix(_truth(f"scan_{k}").matrix))
    run = cli("register", *THREE, "--pairs", "sequential", "--window", "1", "--init-poses", poses, "--refine", "--json")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["pairs"]["rule"].startswith("sequential, window 1; 1 loop-closure pairs")
    assert doc["pairs"]["candidates"] == 3
    assert doc["scans"][0]["refine"] is None and doc["scans"][1]["refine"]["moved_deg"] < 0.5
    for scan in doc["scans"]:
        found, truth = Transform.from_matrix(scan["pose"]), _truth(scan["name"])
        assert rotation_difference_deg(found, truth) < 0.5
        assert np.linalg.norm(found.translation - truth.translation) < 0.002


@pytest.mark.long
def test_pairs_file_and_all_pairs(cli, tmp_path):
    (tmp_path / "pairs.txt").write_text("# source target\nscan_1 scan_0\nscan_4, scan_0\n")
    run = cli("register", *THREE, "--pairs-file", tmp_path / "pairs.txt", "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert [(e["source"], e["target"]) for e in doc["edges"]] == [("scan_1", "scan_0"), ("scan_4", "scan_0")]
    assert doc["pairs"]["rule"].startswith("from ")
    every = json.loads(cli("register", *THREE, "--pairs", "all", "--max-iterations", "20000", "--json", "-q").out)
    voxel = every["pairs"].pop("voxel")  # the reference's automatic voxel (as `align scan_k scan_0`)
    assert every["pairs"] == {"rule": "all pairs", "candidates": 3, "bridging": 0, "suggested_by_poses": 0, "edges": 3}
    from pointalign.pipeline.many_scans.edges.scan_features import scan_geometry

    assert voxel == scan_geometry(read_cloud(str(THREE[0])).points)[0]


def test_jsonl_manifest_names_and_a_previous_run_as_initial_poses(cli, tmp_path):
    rows = [{"path": str(THREE[0]), "name": "left"}, {"scan": str(THREE[1]), "name": "right"}]
    (tmp_path / "scans.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    first = cli("register", tmp_path / "scans.jsonl", "--poses-out", tmp_path / "poses.json", "-q")
    assert first.code == 0, first.err
    doc = json.loads((tmp_path / "poses.json").read_text())
    assert [s["name"] for s in doc["scans"]] == ["left", "right"]
    again = cli("register", tmp_path / "scans.jsonl", "--init-poses", tmp_path / "poses.json", "--json", "-q")
    assert again.code == 0, again.err
    redone = json.loads(again.out)  # ICP from the previous poses: the same edge, to rounding
    assert np.allclose(redone["scans"][1]["pose"], doc["scans"][1]["pose"], rtol=0, atol=1e-9)
    assert [e["start"] for e in redone["edges"]] == ["init"] and doc["edges"][0]["start"] == "features"
    (tmp_path / "other.json").write_text('{"scans": [{"name": "left", "pose": null}]}')
    bad = cli("register", tmp_path / "scans.jsonl", "--init-poses", tmp_path / "other.json")
    assert bad.code == 2 and "no pose for scan left" in bad.err


@pytest.mark.long
def test_past_the_budget_nearest_by_shape_then_pairs_the_poses_suggest(cli):
    scans = sorted(SCANS.glob("scan_*.ply"))
    run = cli("register", *scans, "--max-pairs", "4", "--window", "1", "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert "exceed the budget 4" in doc["pairs"]["rule"] and doc["pairs"]["candidates"] < 10
    assert doc["pairs"]["suggested_by_poses"] >= 1
    for scan in doc["scans"]:
        found, truth = Transform.from_matrix(scan["pose"]), _truth(scan["name"])
        assert rotation_difference_deg(found, truth) < 0.5
        assert np.linalg.norm(found.translation - truth.translation) < 0.002


@pytest.mark.long
def test_initial_poses_start_each_pair_and_a_wrong_one_is_found_by_features(cli, tmp_path):
    """ICP from the initial poses first; the pairs of a scan whose initial pose is 90 degrees off fail
    that ICP's verification and are registered by the features instead (edges[].start says which)."""
    poses = tmp_path / "init"
    poses.mkdir()
    for k in (0, 1, 4):
        pose = _truth(f"scan_{k}").matrix
        if k == 4:
            pose = pose @ np.block([[_turn(90.0), np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]])
        (poses / f"scan_{k}.txt").write_text(format_matrix(pose))
    run = cli("register", *THREE, "--pairs", "all", "--init-poses", poses, "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    starts = {(e["source"], e["target"]): e["start"] for e in doc["edges"]}
    assert starts == {("scan_1", "scan_0"): "init", ("scan_4", "scan_0"): "features", ("scan_4", "scan_1"): "features"}
    for scan in doc["scans"]:
        found, truth = Transform.from_matrix(scan["pose"]), _truth(scan["name"])
        assert rotation_difference_deg(found, truth) < 0.5
        assert np.linalg.norm(found.translation - truth.translation) < 0.002
