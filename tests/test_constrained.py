"""Constrained models (yaw, yaw-similarity, planar): closed form against a general optimiser, RANSAC, ICP, CLI."""

import json
import zlib

import numpy as np
import pytest
from scipy.optimize import least_squares

from pointalign.core.estimators.closed_form import estimate, fit
from pointalign.core.estimators.constrained import axes, yaw_rotation
from pointalign.core.geometry.transform import Transform
from pointalign.core.registration.icp import icp
from pointalign.core.robust.ransac import ransac
from pointalign.errors import DegenerateError, InputError
from tests.conftest import random_rotation, write_pairs

MODELS = ("yaw", "yaw-similarity", "planar")


def _truth(model: str, up: str, rng: np.random.Generator) -> Transform:
    angle = rng.uniform(-np.pi, np.pi)
    scale = float(rng.uniform(0.5, 2.0)) if model == "yaw-similarity" else 1.0
    t = rng.normal(0, 10, 3)
    if model == "planar":
        t[axes(up)[2]] = 0.0
    return Transform(yaw_rotation(angle, up), t, scale)


def _optimise(x, y, w, model, up, start):
    """scipy.optimize.least_squares on (angle, t, log s) of the same objective, from ``start``."""
    v = axes(up)[2]

    def unpack(p):
        t = p[1:4].copy()
        if model == "planar":
            t[v] = 0.0
        return Transform(yaw_rotation(p[0], up), t, float(np.exp(p[4])) if model == "yaw-similarity" else 1.0)

    def residuals(p):
        return ((y - unpack(p).apply(x)) * np.sqrt(w)[:, None]).ravel()

    h1, h2, _ = axes(up)
    p0 = np.concatenate([[np.arctan2(start.rotation[h2, h1], start.rotation[h1, h1])], start.translation, [0.0]])
    found = least_squares(residuals, p0, xtol=1e-15, ftol=1e-15, gtol=1e-15)
    return unpack(found.x), float(2 * found.cost)


@pytest.mark.parametrize("up", ["x", "y", "z"])
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("weighted", [False, True])
def test_closed_form_is_the_least_squares_optimum(model, up, weighted):
    rng = np.random.default_rng(zlib.crc32(f"{model}-{up}-{weighted}".encode()))  # hash() of str varies by process
    for _ in range(5):
        n = int(rng.integers(3, 40))
        x = rng.normal(0, 5, (n, 3)) * rng.uniform(0.2, 2, 3) + rng.normal(0, 100, 3)
        truth = _truth(model, up, rng)
        y = truth.apply(x) + rng.normal(0, 0.3, x.shape)  # noise: the optimum is not the truth itself
        w = rng.uniform(0.1, 3.0, n) if weighted else np.ones(n)
        ours = fit(x, y, model, weights=w if weighted else None, up=up)
        cost = float(np.sum(w[:, None] * (y - ours.apply(x)) ** 2))
        # the optimiser starts from a perturbed truth; ours must be at least as good and the same point
        start = Transform(truth.rotation @ yaw_rotation(0.2, up), truth.translation + 1.0)
        optimum, optimum_cost = _optimise(x, y, w, model, up, start)
        assert cost <= optimum_cost * (1 + 1e-9) + 1e-12
        # the same point, to the optimiser's own precision (coordinates ~100 offset from the origin)
        assert np.allclose(ours.matrix, optimum.matrix, atol=1e-5)
        # the rotation is about up only
        v = axes(up)[2]
        assert np.allclose(ours.rotation[:, v], np.eye(3)[v], atol=1e-15)
        assert np.isclose(np.linalg.det(ours.rotation), 1.0)
        if model == "planar":
            assert ours.translation[v] == 0.0
        if model != "yaw-similarity":
            assert ours.scale == 1.0


@pytest.mark.parametrize("model", MODELS)
def test_exact_data_recover_the_truth(model, rng):
    x = rng.uniform(-50, 50, (12, 3))
    truth = _truth(model, "z", rng)
    got = fit(x, truth.apply(x), model)
    assert np.allclose(got.matrix, truth.matrix, atol=1e-9)


def test_yaw_with_height_shift_is_the_weighted_mean_height_difference(rng):
    x = rng.uniform(-5, 5, (10, 3))
    y = x + np.array([0.0, 0.0, 2.0])
    y[:, 2] += rng.normal(0, 0.1, 10)
    w = rng.uniform(0.5, 2, 10)
    got = fit(x, y, "yaw", weights=w)
    assert np.isclose(got.translation[2], np.sum(w * (y[:, 2] - x[:, 2])) / w.sum())


@pytest.mark.parametrize(
    ("model", "equivalent"), [("yaw", "rigid"), ("planar", "rigid"), ("yaw-similarity", "similarity")]
)
def test_two_dimensional_data_are_the_horizontal_plane(model, equivalent, rng):
    """Decision: 2-D points are horizontal, so yaw and planar are the 2-D rigid model, yaw-similarity the 2-D
    similarity; --up must be z there."""
    x = rng.uniform(-5, 5, (15, 2))
    y = 1.2 * x @ random_rotation(rng, 2).T + [3.0, -1.0] + rng.normal(0, 0.1, (15, 2))
    assert np.allclose(fit(x, y, model).matrix, fit(x, y, equivalent).matrix, atol=1e-12)
    with pytest.raises(InputError, match="up axis is z"):
        fit(x, y, model, up="x")


def test_points_on_one_vertical_line_leave_the_yaw_free(rng):
    x = np.column_stack([np.full(6, 1.0), np.full(6, 2.0), np.arange(6.0)])
    with pytest.raises(DegenerateError, match="vertical line"):
        estimate(x, x + 1, model="yaw")
    # collinear but not vertical is fine for yaw (rigid refuses it)
    line = np.column_stack([np.arange(6.0), np.zeros(6), np.arange(6.0) * 0.5])
    truth = Transform(yaw_rotation(0.3, "z"), [1.0, 2.0, 3.0])
    assert np.allclose(fit(line, truth.apply(line), "yaw").matrix, truth.matrix, atol=1e-9)
    with pytest.raises(DegenerateError):
        fit(line, truth.apply(line), "rigid")
    with pytest.raises(DegenerateError, match="at least 2"):
        fit(x[:1], x[:1], "planar")


def test_unknown_up_and_quaternion_method_are_refused(rng):
    x = rng.normal(size=(5, 3))
    with pytest.raises(InputError, match="up axis"):
        fit(x, x, "yaw", up="w")
    with pytest.raises(InputError, match="own closed form"):
        estimate(x, x, "yaw", method="quaternion")


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("up", ["x", "z"])
def test_ransac_finds_the_inliers_with_two_point_samples(model, up, rng):
    n = 60
    x = rng.uniform(-20, 20, (n, 3))
    truth = _truth(model, up, rng)
    y = truth.apply(x) + rng.normal(0, 0.01, x.shape)
    bad = rng.choice(n, 24, replace=False)
    y[bad] += rng.uniform(-30, 30, (24, 3))
    found = ransac(x, y, 0.05, model=model, up=up, seed=3)
    expected = np.ones(n, dtype=bool)
    expected[bad] = False
    assert np.array_equal(found.inliers, expected)
    v = axes(up)[2]
    assert np.allclose(found.transform.rotation[:, v], np.eye(3)[v], atol=1e-15)
    assert np.allclose(found.transform.matrix, truth.matrix, atol=0.02)


@pytest.mark.parametrize("model", ["yaw", "planar", "yaw-similarity"])
@pytest.mark.parametrize("method", ["point", "plane"])
def test_icp_keeps_the_constraint(model, method, rng):
    if model == "yaw-similarity" and method == "plane":
        pytest.skip("point-to-plane has no scale: icp_method_for picks point")
    from pointalign.core.registration.features import estimate_normals

    g = np.linspace(-1, 1, 25)
    gx, gy = np.meshgrid(g, g)
    surface = np.column_stack([gx.ravel(), gy.ravel(), 0.3 * np.sin(3 * gx.ravel()) * np.cos(2 * gy.ravel())])
    truth = Transform(yaw_rotation(0.05, "z"), [0.03, -0.02, 0.0 if model == "planar" else 0.04])
    if model == "yaw-similarity":
        truth = Transform(truth.rotation, truth.translation, 1.02)
    source = truth.inverse().apply(surface)
    normals = estimate_normals(surface, 0.3, 20) if method == "plane" else None
    result = icp(
        source, surface, Transform.identity(3), 0.3, method=method, target_normals=normals, model=model, iterations=200
    )
    assert np.allclose(result.transform.rotation[:, 2], [0, 0, 1], atol=1e-12)
    assert np.allclose(result.transform.matrix, truth.matrix, atol=2e-3)
    if model == "planar":
        assert abs(result.transform.translation[2]) < 1e-12


def test_icp_method_for_constrained_models():
    from pointalign.pipeline.options import AlignOptions

    assert AlignOptions(model="yaw").icp_method_for(3) == "plane"
    assert AlignOptions(model="planar").icp_method_for(3) == "plane"
    assert AlignOptions(model="yaw-similarity").icp_method_for(3) == "point"


def test_library_fit_and_align(rng):
    import pointalign

    x = rng.uniform(-5, 5, (20, 3))
    truth = _truth("yaw", "y", rng)
    y = truth.apply(x)
    assert np.allclose(pointalign.fit(x, y, model="yaw", up="y").matrix, truth.matrix, atol=1e-9)
    res = pointalign.align(np.hstack([x, y]), model="yaw", up="y")
    assert res.model == "yaw" and np.allclose(res.transform.matrix, truth.matrix, atol=1e-9)
    assert res.to_dict()["up"] == "y"


@pytest.mark.parametrize("model", MODELS)
def test_cli_model_and_up(cli, tmp_path, rng, model):
    x = rng.uniform(-5, 5, (20, 3))
    truth = _truth(model, "x", rng)
    path = write_pairs(tmp_path / "p.csv", x, truth.apply(x) + rng.normal(0, 1e-4, x.shape))
    run = cli("align", path, "--model", model, "--up", "x", "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["model"] == model and doc["up"] == "x"
    assert np.allclose(doc["transform"]["matrix"], truth.matrix, atol=1e-3)
    assert np.allclose(np.array(doc["transform"]["rotation"])[:, 0], [1, 0, 0], atol=1e-15)
    # with --ransac too
    run = cli("align", path, "--model", model, "--up", "x", "--ransac", "--threshold", "0.01", "--json", "-q")
    assert run.code == 0, run.err
    assert json.loads(run.out)["inliers"]["count"] == 20


def test_cli_refuses_bad_up_and_vertical_line(cli, tmp_path):
    x = np.column_stack([np.zeros(5), np.zeros(5), np.arange(5.0)])
    path = write_pairs(tmp_path / "line.csv", x, x + 1)
    run = cli("align", path, "--model", "yaw")
    assert run.code == 1 and "vertical line" in run.err
    run = cli("align", path, "--model", "yaw", "--up", "w")
    assert run.code == 2 and "--up" in run.err
    flat = write_pairs(tmp_path / "flat.csv", x[:, :2] + [[0, 0]] + np.arange(10.0).reshape(5, 2), x[:, :2] + 1)
    run = cli("align", flat, "--model", "planar", "--up", "y")
    assert run.code == 2 and "up axis is z" in run.err


@pytest.mark.parametrize(("model", "method"), [("yaw", "plane"), ("planar", "point"), ("yaw-similarity", "point")])
def test_cli_clouds_icp_keeps_the_constraint(cli, tmp_path, model, method):
    gx, gy = np.random.default_rng(5).uniform(-1, 1, (2, 4000))  # scattered, not a grid (grids trap point-to-point)
    surface = np.column_stack([gx, gy, 0.2 * np.sin(3 * gx) * np.cos(2 * gy)])
    truth = Transform(yaw_rotation(np.radians(2.0), "z"), [0.02, -0.01, 0.0 if model == "planar" else 0.015])
    if model == "yaw-similarity":
        truth = Transform(truth.rotation, truth.translation, 1.01)
    source = truth.inverse().apply(surface)
    for name, points in (("src.xyz", source), ("dst.xyz", surface)):
        (tmp_path / name).write_text("\n".join(" ".join(repr(float(v)) for v in p) for p in points) + "\n")
    run = cli(
        "align",
        tmp_path / "src.xyz",
        tmp_path / "dst.xyz",
        "--pairing",
        "nearest",
        "--model",
        model,
        "--icp-method",
        method,
        "--icp-max-distance",
        "0.2",
        "--json",
        "-q",
    )
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["icp"]["method"] == method and doc["model"] == model and doc["uncertainty"] is None
    got = np.array(doc["transform"]["matrix"])
    assert np.allclose(np.array(doc["transform"]["rotation"])[:, 2], [0, 0, 1], atol=1e-12)
    assert np.allclose(got, truth.matrix, atol=2e-3)
