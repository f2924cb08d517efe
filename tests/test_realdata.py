"""Peer test vectors and PCL data from ../shared/realdata (skipped when it is absent)."""

import json

import numpy as np
import pytest

from pointalign import DegenerateError, fit, ransac, read_transform
from pointalign.core.geometry.transform import Transform
from tests.conftest import REALDATA, needs_realdata

pytestmark = [needs_realdata(), pytest.mark.realdata]


def _cases():
    if not REALDATA.is_dir():
        return []
    return json.loads((REALDATA / "peer_vectors.json").read_text())["cases"]


def _by_id(case_id):
    return next(c for c in _cases() if c["id"] == case_id)


ODEMIS = [c["id"] for c in _cases() if c["id"].startswith("odemis_known_")]
EVO = [c["id"] for c in _cases() if c["id"].startswith("evo_umeyama_units_")]


@pytest.mark.parametrize("case_id", ODEMIS)
def test_odemis_known_values(case_id):
    case = _by_id(case_id)
    t = fit(case["src"], case["dst"], model=case["kind"])
    expected = case["expected"]
    assert np.allclose(t.scale * t.rotation, expected["M"], atol=1e-9)
    assert np.allclose(t.translation, expected["t"], atol=1e-9)
    assert t.scale == pytest.approx(expected["scale"], rel=1e-9)
    assert np.allclose(t.apply(case["src"]), case["dst"], atol=1e-9)


@pytest.mark.parametrize("case_id", EVO)
def test_evo_unit_scale(case_id):
    case = _by_id(case_id)
    t = fit(case["src"], case["dst"], model=case["kind"])
    expected = case["expected"]
    magnitude = float(np.abs(case["src"]).max())
    assert np.abs(t.rotation - expected["R"]).max() < 1e-12
    assert np.abs(t.translation - expected["t"]).max() / magnitude < 1e-12
    assert t.scale == pytest.approx(expected["scale"], rel=1e-12)


@pytest.mark.parametrize(
    "case_id", ["evo_collinear_reject_mag1", "evo_collinear_reject_mag1e-09", "skimage_degenerate_all_zero"]
)
def test_degenerate_sets_are_refused(case_id):
    case = _by_id(case_id)
    for model in ("rigid", "similarity"):
        with pytest.raises(DegenerateError):
            fit(case["src"], case["dst"], model=model)


def test_umeyama_paper_example():
    case = _by_id("umeyama1991_paper_example")
    t = fit(case["src"], case["dst"], model="similarity")
    assert t.scale == pytest.approx(case["verified_here"]["c"], abs=1e-12)
    assert np.allclose(t.rotation, case["verified_here"]["R"], atol=1e-11)
    assert np.allclose(t.translation, case["expected"]["t"], atol=1e-12)
    rigid = fit(case["src"], case["dst"])
    assert np.allclose(rigid.translation, case["extra_computed_here"]["rigid_no_scale"]["t"], atol=1e-11)


def test_skimage_cases():
    exact = _by_id("skimage_similarity_exact_2pts")
    t = fit(exact["src"], exact["dst"], model="similarity")
    assert np.allclose(t.apply(exact["src"]), exact["dst"], atol=1e-7)
    shift = _by_id("skimage_euclidean_exact_translation_2pts")
    t = fit(shift["src"], shift["dst"])
    assert np.allclose(t.rotation, shift["expected"]["R"]) and np.allclose(t.translation, shift["expected"]["t"])
    for case_id, model in (
        ("skimage_rigid_overdetermined_SRC_DST", "rigid"),
        ("skimage_similarity_overdetermined_SRC_DST", "similarity"),
    ):
        case = _by_id(case_id)
        t = fit(case["src"], case["dst"], model=model)
        v = case["verified_here"]
        assert t.scale == pytest.approx(v["c"], rel=1e-9)
        assert np.allclose(t.rotation, v["R"], atol=1e-9) and np.allclose(t.translation, v["t"], rtol=1e-9)


def test_trimesh_cases():
    far = _by_id("trimesh_procrustes_box_far_translation")
    assert np.allclose(fit(far["src"], far["dst"]).matrix, far["expected"]["T"], atol=1e-8)
    weighted = _by_id("trimesh_procrustes_box_float_weights")
    t = fit(weighted["src"], weighted["dst"], weights=weighted["weights"])
    assert np.allclose(t.matrix, weighted["expected"]["T"], atol=1e-8)
    mirror = _by_id("trimesh_reflection_flag_cube_y_mirror")
    t = fit(mirror["src"], mirror["dst"])
    assert np.linalg.det(t.rotation) == pytest.approx(1.0)
    rms = float(np.sqrt(np.mean(np.sum((t.apply(mirror["src"]) - np.array(mirror["dst"])) ** 2, axis=1))))
    # The best proper rotation of a unit cube onto its mirror image leaves every vertex exactly 1 away
    # (a brute-force search over rotations finds nothing better); the peer file's 0.8165 measures
    # the residual differently, so only the reflection-free verdict is compared with it.
    assert rms == pytest.approx(1.0, abs=1e-9)
    assert mirror["verified_here"]["forbidden_det"] == pytest.approx(np.linalg.det(t.rotation))


def test_open3d_many_to_one_correspondences():
    case = _by_id("open3d_t_transformation_estimation_p2p")
    source = np.array(case["source_points"])
    target = np.array(case["target_points"])[case["correspondences_source_i_to_target"]]
    t = fit(source, target)
    rmse = float(np.sqrt(np.mean(np.sum((t.apply(source) - target) ** 2, axis=1))))
    assert rmse == pytest.approx(case["expected"]["rmse_after_p2p_fit"], abs=1e-4)
    assert np.allclose(t.matrix, case["verified_here"]["T"], atol=1e-9)


def test_pcl_reciprocal_correspondences_cli(cli):
    case = _by_id("pcl_bun0_bun4_svd_reciprocal_correspondences")
    run = cli("align", REALDATA / "pcl_test/derived/correspondences_reciprocal_xyz.csv", "-q")
    assert run.code == 0, run.err
    m = np.loadtxt(run.out.splitlines())
    assert np.abs(m - np.array(case["expected"]["T_source_to_target"])).max() < 1e-6


def test_pcl_bun4_transformed_by_t_ref_index_pairing(cli):
    derived = REALDATA / "pcl_test/derived"
    # Two tables of the same points without ids: clouds under --pairing auto (issue #22); row i matches row i
    # only when asked, as here (the case is PCL's index-paired SVD test).
    pair = [derived / "bun4.csv", derived / "bun4_transformed_by_T_ref.csv"]
    run = cli("align", *pair, "--pairing", "index", "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["pairing"] == "index" and doc["pairing_rule"] == "requested"
    expected = read_transform(str(derived / "T_ref_bun4_to_transformed.txt"))
    assert np.abs(np.array(doc["transform"]["matrix"]) - expected.matrix).max() < 1e-6
    case = _by_id("pcl_TransformationEstimationSVD_bun4_T_ref")
    assert np.allclose(doc["transform"]["rotation"], case["expected"]["R"], atol=1e-6)


def test_pcl_ransac_rejection_on_nearest_neighbour_pairs():
    case = _by_id("pcl_bun0_bun4_ransac_rejection")
    derived = REALDATA / "pcl_test/derived"
    source = np.loadtxt(derived / "bun0.csv", delimiter=",", skiprows=1)
    target = np.loadtxt(derived / "bun4.csv", delimiter=",", skiprows=1)
    pairs = np.loadtxt(REALDATA / "pcl_test/correspondences_original.csv", delimiter=",", skiprows=1, dtype=int)
    x, y = source[pairs[:, 0]], target[pairs[:, 1]]
    tau = case["params"]["inlier_threshold"]
    r = ransac(x, y, threshold=tau)
    # Nearest neighbours at the identity pose are not true matches: several consensus sets exist, and
    # PCL's own answer depends on its RNG. Ours must be at least as good on the same objective.
    reference = Transform.from_matrix(case["verified_here"]["kabsch_refit_on_97_inliers"])

    def inliers_and_cost(t):
        residual = np.linalg.norm(t.apply(x) - y, axis=1)
        return int((residual <= tau).sum()), float(np.minimum(residual**2, tau**2).sum())

    ours, theirs = inliers_and_cost(r.transform), inliers_and_cost(reference)
    assert ours[0] >= case["expected"]["n_inliers"] and ours[1] <= theirs[1]
    expected_pairs = np.loadtxt(REALDATA / "pcl_test/correspondences_sac.csv", delimiter=",", skiprows=1, dtype=int)
    shared = {tuple(p) for p in pairs[r.inliers]} & {tuple(p) for p in expected_pairs}
    assert len(shared) >= 0.7 * len(expected_pairs)
