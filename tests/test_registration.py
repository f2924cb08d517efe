"""Clouds without correspondences: features, RANSAC, ICP; from the CLI and against Open3D."""

import itertools
import json

import numpy as np
import pytest

from pointalign.core.geometry.sampling import voxel_downsample
from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.core.registration.features import estimate_normals, fpfh
from pointalign.core.registration.icp import icp
from pointalign.core.registration.nearest import nearest_distances
from pointalign.io.clouds.cloud import Cloud
from pointalign.io.clouds.formats import cloud_bytes, read_cloud
from pointalign.io.transforms import format_matrix
from pointalign.samples.data import _rotation, _scan, _surface
from tests.conftest import SAMPLE_DATA


def _scan_pair(seed: int):
    """Two partial scans of one object, sampled independently, with noise, clutter and shuffled rows."""
    rng = np.random.default_rng(seed)
    points_a, normals_a = _surface(rng, 40_000)
    points_b, normals_b = _surface(rng, 40_000)  # another sampling of the same surface
    a = _scan(points_a, normals_a, np.array([1.0, -0.3, 0.4]), rng)
    b = _scan(points_b, normals_b, np.array([0.1, -1.0, 0.5]), rng)
    clutter = rng.uniform(-0.3, 0.3, (300, 3)) + np.array([0.0, 0.0, 0.35])
    truth = Transform(_rotation([0.1, -0.4, 1.0], 70.0), np.array([0.5, 0.2, -0.1]))
    b = truth.apply(np.vstack([b, clutter]))
    return a[rng.permutation(len(a))], b[rng.permutation(len(b))], truth


def _write_xyz(path, points):
    path.write_bytes(cloud_bytes(str(path), Cloud(points)))
    return path


def test_fpfh_agrees_with_open3d(rng):
    o3d = pytest.importorskip("open3d")
    cloud = read_cloud(str(SAMPLE_DATA / "scan_a.ply"))
    down, _ = voxel_downsample(cloud.points, 0.006)
    normals = estimate_normals(down, 0.012, 30)
    ours = fpfh(down, normals, 0.03, 100)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(down))
    pc.normals = o3d.utility.Vector3dVector(normals)
    theirs = np.asarray(
        o3d.pipelines.registration.compute_fpfh_feature(pc, o3d.geometry.KDTreeSearchParamHybrid(0.03, 100)).data
    ).T
    # Same algorithm; rows may differ by one histogram increment where a pair sits on the knife-edge of
    # Open3D's swap test (|n1.d| == |n2.d| within rounding).
    rows_equal = np.mean(np.abs(ours - theirs).max(axis=1) < 1e-9)
    assert rows_equal > 0.8, rows_equal
    assert np.abs(ours - theirs).max() < 5.0 and np.median(np.abs(ours - theirs).sum(axis=1)) < 1e-9


def test_nearest_distances_are_exact_near_and_far(rng):
    from scipy.spatial.distance import cdist

    from pointalign.core.registration.nearest import NearestTree

    surface, _ = _surface(rng, 3000)
    queries = np.vstack([surface[:200] + rng.normal(0, 1e-3, (200, 3)), rng.uniform(-2, 2, (300, 3))])
    distances = nearest_distances(NearestTree(surface), queries, near=5e-3)
    assert np.isfinite(distances).all()
    np.testing.assert_allclose(distances, cdist(queries, surface).min(axis=1), rtol=1e-12)
    assert (distances > 5e-3).sum() >= 250  # both passes ran


def test_features_in_blocks_are_the_same_bytes(rng, monkeypatch):
    from pointalign.core.registration import features

    points, _ = _surface(rng, 3000)
    normals = estimate_normals(points, 0.02, 30)
    whole = fpfh(points, normals, 0.05, 100)
    monkeypatch.setattr(features, "_PAIRS_PER_BLOCK", 777)  # blocks of 7 points, a boundary mid-neighbourhood
    assert np.array_equal(fpfh(points, normals, 0.05, 100), whole)
    assert np.array_equal(estimate_normals(points, 0.02, 30), normals)


def test_icp_point_and_plane_from_a_perturbed_start(rng):
    cloud = read_cloud(str(SAMPLE_DATA / "scan_b.ply")).points
    truth = Transform(_rotation([1.0, 2.0, 0.5], 4.0), np.array([0.004, -0.003, 0.002]))
    source = truth.inverse().apply(cloud[::2])
    normals = estimate_normals(cloud, 0.006, 30)
    for method in ("point", "plane"):
        result = icp(
            source,
            cloud,
            Transform.identity(),
            0.02,
            method=method,
            target_normals=normals,
            iterations=200,
            final_distance=0.002,
        )
        assert result.converged and rotation_difference_deg(result.transform, truth) < 0.05
        assert np.linalg.norm(result.transform.translation - truth.translation) < 2e-4


@pytest.mark.parametrize("seed", [1, 2])
def test_synthetic_partial_overlap_pair_cli(cli, tmp_path, seed):
    a, b, truth = _scan_pair(seed)
    src, dst = _write_xyz(tmp_path / "a.xyz", a), _write_xyz(tmp_path / "b.xyz", b)
    run = cli("align", src, dst, "--json", "-q", "-o", tmp_path / "moved.ply", "--residuals-out", tmp_path / "res.csv")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    found = Transform.from_matrix(doc["transform"]["matrix"])
    assert rotation_difference_deg(found, truth) < 0.5
    assert np.linalg.norm(found.translation - truth.translation) < 0.002
    assert doc["pairing"] == "features" and doc["ransac"]["iterations"] > 0
    assert doc["icp"]["converged"] and 0.3 < doc["icp"]["fitness"] <= 1.0
    assert doc["inliers"]["total"] == len(a) and doc["inliers"]["threshold"] == doc["icp"]["max_distance"]
    moved = read_cloud(str(tmp_path / "moved.ply"))
    assert np.allclose(moved.points, found.apply(a), atol=1e-5)  # float32 PLY keeps the input's precision
    rows = (tmp_path / "res.csv").read_text().splitlines()
    assert rows[0] == "index,residual,inlier" and len(rows) == len(a) + 1


@pytest.mark.long
def test_nearest_pairing_from_init_and_icp_options(cli, tmp_path):
    a, b, truth = _scan_pair(3)
    src, dst = _write_xyz(tmp_path / "a.xyz", a), _write_xyz(tmp_path / "b.xyz", b)
    rough = truth.compose(Transform(_rotation([0.0, 1.0, 0.0], 3.0), np.array([0.004, 0.0, -0.003])))
    init = tmp_path / "rough.txt"
    init.write_text(format_matrix(rough.matrix))
    for extra in (
        [],
        ["--icp-method", "point"],
        ["--icp-weighting", "trimmed"],
        ["--icp-weighting", "huber"],
        ["--icp-max-distance", "2%"],
    ):
        run = cli("align", src, dst, "--pairing", "nearest", "--init", init, "--json", "-q", *extra)
        assert run.code == 0, (extra, run.err)
        doc = json.loads(run.out)
        assert doc["pairing"] == "nearest" and doc["ransac"] is None
        found = Transform.from_matrix(doc["transform"]["matrix"])
        assert rotation_difference_deg(found, truth) < 0.5, extra
    run = cli("align", src, dst, "--pairing", "nearest", "--init", init, "--icp-iterations", "1", "--json")
    assert run.code == 0 and "did not converge" in run.err
    assert json.loads(run.out)["icp"]["converged"] is False and json.loads(run.out)["warnings"]
    run = cli("align", src, dst, "--pairing", "nearest", "--init", init, "--icp-iterations", "1", "--require-converged")
    assert run.code == 1 and "did not converge" in run.err


def _room_scan(rng, centre, count):
    """A 2-D laser scan of an L-shaped room with a pillar: points on the walls seen from ``centre``."""
    corners = np.array([[0, 0], [8, 0], [8, 3], [5, 3], [5, 6], [0, 6], [0, 0]], dtype=float)
    walls = [np.linspace(p, q, 400, endpoint=False) for p, q in itertools.pairwise(corners)]
    angle = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    pillar = np.array([2.0, 2.0]) + 0.4 * np.column_stack([np.cos(angle), np.sin(angle)])
    points = np.vstack([*walls, pillar])
    points = points[np.linalg.norm(points - centre, axis=1) < 6.0]  # the scanner's range: partial overlap
    picked = rng.choice(points.shape[0], size=min(count, points.shape[0]), replace=False)
    return points[np.sort(picked)] + rng.normal(0, 0.005, (min(count, points.shape[0]), 2))


def test_2d_scans_register_with_nearest_icp(cli, tmp_path, rng):
    a = _room_scan(rng, np.array([2.5, 1.5]), 1500)
    b_world = _room_scan(rng, np.array([3.5, 2.5]), 1400)
    angle = np.radians(6.0)
    truth = Transform(
        np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]), np.array([0.3, -0.2])
    )
    b = truth.apply(b_world)  # target frame: the world moved by truth, so source (world) -> target is truth
    src, dst = tmp_path / "a.csv", tmp_path / "b.csv"
    np.savetxt(src, a, delimiter=",", header="x,y", comments="")
    np.savetxt(dst, b, delimiter=",", header="x,y", comments="")
    run = cli("align", src, dst, "--pairing", "nearest", "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    found = Transform.from_matrix(doc["transform"]["matrix"])
    assert doc["dimension"] == 2 and doc["icp"]["method"] == "point" and doc["icp"]["converged"]
    assert rotation_difference_deg(found, truth) < 0.1
    assert np.linalg.norm(found.translation - truth.translation) < 0.01
    run = cli("align", src, dst, "--json")  # auto: phase correlation for 2-D clouds of different sizes (#16)
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["pairing"] == "phase"
    assert rotation_difference_deg(Transform.from_matrix(doc["transform"]["matrix"]), truth) < 0.1
    run = cli("align", src, dst, "--pairing", "features")  # FPFH is 3-D only, and it says what to do
    assert run.code == 2 and "--pairing phase" in run.err and "--pairing nearest" in run.err


@pytest.mark.parametrize("matching", ["mutual", "ratio", "nearest"])
def test_matching_choices_register_the_pair(cli, tmp_path, matching):
    a, b, truth = _scan_pair(6)
    src, dst = _write_xyz(tmp_path / "a.xyz", a), _write_xyz(tmp_path / "b.xyz", b)
    run = cli("align", src, dst, "--matching", matching, "--match-ratio", "0.95", "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["pairing_detail"]["matching"] == matching
    assert rotation_difference_deg(Transform.from_matrix(doc["transform"]["matrix"]), truth) < 0.5
    run = cli("align", src, dst, "--matching", "lowe")
    assert run.code == 2 and "--matching" in run.err


def test_open3ds_fpfh_registers_like_ours(cli, tmp_path):
    pytest.importorskip("open3d")
    a, b, truth = _scan_pair(7)
    src, dst = _write_xyz(tmp_path / "a.xyz", a), _write_xyz(tmp_path / "b.xyz", b)
    found = {}
    for engine in ("numpy", "open3d"):
        run = cli("align", src, dst, "--fpfh", engine, "--json", "-q")
        assert run.code == 0, run.err
        doc = json.loads(run.out)
        assert doc["pairing_detail"]["fpfh"] == engine
        found[engine] = Transform.from_matrix(doc["transform"]["matrix"])
        assert rotation_difference_deg(found[engine], truth) < 0.5
    assert rotation_difference_deg(found["numpy"], found["open3d"]) < 0.05


@pytest.mark.long
def test_no_icp_and_similarity(cli, tmp_path):
    a, b, truth = _scan_pair(4)
    src, dst = _write_xyz(tmp_path / "a.xyz", a), _write_xyz(tmp_path / "b.xyz", b)
    doc = json.loads(cli("align", src, dst, "--no-icp", "--json", "-q").out)
    assert doc["icp"] is None and doc["ransac"] is not None
    assert rotation_difference_deg(Transform.from_matrix(doc["transform"]["matrix"]), truth) < 3.0
    scaled = _write_xyz(tmp_path / "b2.xyz", 2.5 * b)
    doc = json.loads(cli("align", src, scaled, "--model", "similarity", "--json", "-q").out)
    found = Transform.from_matrix(doc["transform"]["matrix"])
    assert found.scale == pytest.approx(2.5, rel=0.01) and rotation_difference_deg(found, truth) < 1.0


def test_cloud_option_errors(cli, tmp_path):
    a, b, _ = _scan_pair(5)
    src, dst = _write_xyz(tmp_path / "a.xyz", a), _write_xyz(tmp_path / "b.xyz", b)
    for args, fragment in [
        (["--init", tmp_path / "nope.txt"], "--init is the starting transform of --pairing nearest"),
        (["--pairing", "nearest", "--init", tmp_path / "nope.txt"], "no such file"),
        (["--voxel", "0"], "positive"),
        (["--icp-method", "curve"], "curve"),
        (["-o", tmp_path / "out.stl"], "STL output needs faces"),
        (["-o", tmp_path / "out.xyzw"], "unsupported cloud file type"),
        (["--pairing", "nearest", "--init", tmp_path / "flat.txt"], "is a 2-D transform and the clouds are 3-D"),
        (["--voxel", "1e-6"], "is below the target's point spacing"),
    ]:
        (tmp_path / "flat.txt").write_text("1 0 0\n0 1 0\n0 0 1\n")
        run = cli("align", src, dst, *args)
        assert run.code == 2 and fragment in run.err, (args, run.err)
    assert not (tmp_path / "out.stl").exists()
    run = cli("align", src, dst, "--voxel", "60%")  # a voxel that leaves a handful of cells
    assert run.code == 1 and "too few for features" in run.err


@pytest.mark.parametrize("shape", ["collinear", "coincident"])
def test_degenerate_clouds_are_refused_before_registration(cli, tmp_path, shape):
    _, b, _ = _scan_pair(5)
    t = np.linspace(0, 1, 400)[:, None]
    flat = t * np.array([[1.0, 2.0, 3.0]]) if shape == "collinear" else np.ones((400, 3))
    line, dst = _write_xyz(tmp_path / "line.xyz", flat), _write_xyz(tmp_path / "b.xyz", b)
    for pairing in ("features", "nearest"):
        run = cli("align", line, dst, "--pairing", pairing)
        assert run.code == 1 and f"{shape} points: " in run.err, run.err


@pytest.mark.parametrize("shape", ["cube", "cylinder"])
def test_symmetric_shapes_are_ambiguous_not_a_guess(cli, tmp_path, rng, shape):
    def sample(n):
        if shape == "cube":  # the surface of a cube: 24 rotations map it onto itself
            points = rng.uniform(-1, 1, (n, 3))
            points[np.arange(n), rng.integers(0, 3, n)] = np.sign(rng.uniform(-1, 1, n))
            return points
        angle = rng.uniform(0, 2 * np.pi, n)  # a cylinder: any turn about its axis
        return np.column_stack([np.cos(angle), np.sin(angle), rng.uniform(-2, 2, n)])

    turn = Transform(_rotation([0.0, 0.0, 1.0], 40.0), np.array([0.3, 0.1, 0.0]))
    src, dst = _write_xyz(tmp_path / "a.xyz", sample(6000)), _write_xyz(tmp_path / "b.xyz", turn.apply(sample(5500)))
    run = cli("align", src, dst, "--max-iterations", "100000")  # no budget settles a cylinder's matches
    assert run.code == 1 and "ambiguous registration: two poses" in run.err, run.err
    assert run.out == ""


@pytest.mark.long
def test_cloud_registration_is_byte_identical_across_thread_counts():
    from tests.conftest import run_process

    outputs = set()
    for threads in ("1", "2"):
        env = {"OPENBLAS_NUM_THREADS": threads, "OMP_NUM_THREADS": threads, "MKL_NUM_THREADS": threads}
        run = run_process("align", SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply", "-q", env=env)
        assert run.code == 0, run.err
        outputs.add(run.out)
    assert len(outputs) == 1


def test_scans_in_utm_coordinates(cli, tmp_path):
    """Clouds 4,000 km from the origin register as well as near it: the steps run in centred frames."""
    offset = np.array([512_345.0, 4_101_234.0, 112.0])
    a = read_cloud(str(SAMPLE_DATA / "scan_a.ply")).points + offset
    b = read_cloud(str(SAMPLE_DATA / "scan_b.ply")).points + offset
    src, dst = tmp_path / "a.ply", tmp_path / "b.ply"
    src.write_bytes(cloud_bytes(str(src), Cloud(a)))
    dst.write_bytes(cloud_bytes(str(dst), Cloud(b)))
    local = Transform.from_matrix(np.loadtxt(SAMPLE_DATA / "scan_b_from_a_truth.txt"))
    truth = Transform(local.rotation, local.translation + offset - local.rotation @ offset)
    for extra in ([], ["--icp-method", "point"]):
        run = cli("align", src, dst, "--json", "-q", *extra)
        doc = json.loads(run.out)
        found = Transform.from_matrix(doc["transform"]["matrix"])
        assert run.code == 0 and doc["icp"]["converged"], extra
        assert rotation_difference_deg(found, truth) < 0.2, extra
        # Far from the origin a translation is mostly the lever arm of the rotation: compare at the data.
        assert np.abs(found.apply(a) - truth.apply(a)).max() < 1e-3, extra


def test_automatic_voxel_on_a_sample_matches_the_whole_cloud(rng, monkeypatch):
    from pointalign.pipeline.clouds import voxels as register

    points, _ = _surface(rng, 450_000)
    sampled, _ = register.automatic_voxel(points)
    monkeypatch.setattr(register, "_VOXEL_SAMPLE", 10**9)
    whole, _ = register.automatic_voxel(points)
    assert abs(sampled / whole - 1) < 0.02
    cells = voxel_downsample(points, sampled)[0].shape[0]
    assert 0.9 * register.TARGET_CELLS < cells < 1.1 * register.TARGET_CELLS
