"""Uncertainty of correspondence fits: Monte Carlo calibration, an independent Jacobian, the global test, the CLI."""

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pointalign.core.estimators.closed_form import fit
from pointalign.core.estimators.constrained import yaw_rotation
from pointalign.core.estimators.uncertainty import adjust, global_test, point_covariance
from pointalign.core.geometry.transform import Transform
from tests.conftest import write_pairs

REPLICAS = 2000


def _parameters(estimated: Transform, truth: Transform, model: str, d: int) -> np.ndarray:
    """The estimate in the adjustment's parameters: the small-angle vector of R_est R_true^T, t, s."""
    delta = estimated.rotation @ truth.rotation.T
    if d == 2:
        omega = [np.arctan2(delta[1, 0], delta[0, 0])]
    else:
        omega = Rotation.from_matrix(delta).as_rotvec()
        if model in ("yaw", "yaw-similarity"):
            omega = omega[2:]
    scale = [estimated.scale] if model in ("similarity", "yaw-similarity") else []
    return np.concatenate([omega, estimated.translation, scale])


@pytest.mark.parametrize(
    ("model", "d"), [("rigid", 3), ("similarity", 3), ("yaw-similarity", 3), ("rigid", 2), ("similarity", 2)]
)
def test_monte_carlo_calibration(model, d):
    """2000 noisy replicas of one control network with known sigma: the empirical std of every parameter is
    within 10 % of the predicted one, the mean sigma0 within 2 % of sigma, the global test rejects 5 % +- 1.5 %."""
    rng = np.random.default_rng(7 if d == 3 else 8)
    n, sigma = 20, 0.004
    # a site network at UTM-like coordinates (large offsets are part of the test)
    source = rng.uniform(0, 300, (n, d)) + (np.array([5e5, 4.1e6, 100.0])[:d])
    if d == 3:
        source[:, 2] = 100 + rng.uniform(0, 20, n)
        rotation = (
            yaw_rotation(0.6, "z")
            if model == "yaw-similarity"
            else Rotation.from_rotvec([0.01, -0.02, 0.6]).as_matrix()
        )
    else:
        rotation = np.array([[np.cos(0.6), -np.sin(0.6)], [np.sin(0.6), np.cos(0.6)]])
    scale = 1.00002 if "similarity" in model else 1.0
    truth = Transform(rotation, rng.normal(0, 50, d), scale)
    exact = truth.apply(source)
    estimates, sigma0, rejected = [], [], 0
    predicted = None
    for _ in range(REPLICAS):
        target = exact + rng.normal(0, sigma, exact.shape)
        fitted = fit(source, target, model)
        adjustment = adjust(fitted, source, target, model, sigma_apriori=sigma)
        estimates.append(_parameters(fitted, truth, model, d))
        sigma0.append(adjustment.sigma0)
        rejected += not global_test(adjustment, sigma, 0.05).passed
        if predicted is None:
            predicted = adjustment.std
    empirical = np.std(np.array(estimates), axis=0)
    assert np.all(np.abs(empirical / predicted - 1) < 0.10), empirical / predicted
    # E[sigma0] is sigma times c4(r) (about 1 - 1/(4r)): within 2 %
    assert abs(np.mean(sigma0) / sigma - 1) < 0.02
    assert 0.035 <= rejected / REPLICAS <= 0.065


def test_covariance_matches_an_independent_jacobian(rng):
    """The cofactor matrix equals (J^T P J)^-1 with J the numerical Jacobian of the weighted residuals in
    (omega, t, s), uncentred: the centring and its back-mapping change nothing."""
    n = 9
    x = rng.uniform(-30, 30, (n, 3)) + np.array([1e3, 2e3, 50])
    truth = Transform(Rotation.from_rotvec([0.2, -0.1, 0.5]).as_matrix(), [3.0, -2.0, 1.0], 1.1)
    y = truth.apply(x) + rng.normal(0, 0.05, x.shape)
    w = rng.uniform(0.5, 2.0, n)
    for model in ("rigid", "similarity", "yaw", "yaw-similarity", "planar", "translation"):
        fitted = fit(x, y, model, weights=w)
        adj = adjust(fitted, x, y, model, weights=w)
        names = adj.parameters

        def predict(p, fitted=fitted, names=names):
            values = dict(zip(names, p, strict=True))
            omega = np.array([values.get(k, 0.0) for k in ("rx", "ry", "rz")])
            rotation = Rotation.from_rotvec(omega).as_matrix() @ fitted.rotation
            t = np.array([values.get(k, 0.0) for k in ("tx", "ty", "tz")])
            return values.get("s", 1.0) * x @ rotation.T + t

        p0 = np.zeros(len(names))
        for k, name in enumerate(names):
            if name.startswith("t"):
                p0[k] = fitted.translation["xyz".index(name[1])]
            if name == "s":
                p0[k] = fitted.scale
        jac = np.empty((3 * n, len(names)))
        for k in range(len(names)):
            h = np.zeros(len(names))
            h[k] = 1e-6
            jac[:, k] = ((predict(p0 + h) - predict(p0 - h)) / 2e-6).ravel()
        weights = np.repeat(w, 3)
        expected = np.linalg.inv(jac.T @ (jac * weights[:, None]))
        assert np.allclose(adj.cofactor, expected, rtol=1e-4, atol=1e-8 * np.abs(expected).max()), model
        assert np.isclose(np.nansum(adj.redundancy_numbers), adj.redundancy)


def test_point_covariance_is_the_propagated_parameter_covariance(rng):
    x = rng.uniform(-10, 10, (8, 3))
    y = x + rng.normal(0, 0.01, x.shape)
    fitted = fit(x, y, "rigid")
    adj = adjust(fitted, x, y, "rigid")
    cov = point_covariance(adj.covariance, fitted, x, "rigid")
    # the centroid moves with the translation std of the centred model: sigma^2/N per axis
    centre = point_covariance(adj.covariance, fitted, x.mean(axis=0, keepdims=True), "rigid")[0]
    assert np.allclose(np.diag(centre), adj.sigma0**2 / 8, rtol=1e-9)
    assert np.all(np.linalg.eigvalsh(cov) > 0)


def test_no_redundancy_gives_null_sigma0(cli, tmp_path):
    x = np.array([[0.0, 0, 0], [1, 0, 0]])
    path = write_pairs(tmp_path / "two.csv", x, x + 1)
    run = cli("align", path, "--model", "yaw-similarity", "--json", "-q")
    assert run.code == 0, run.err
    u = json.loads(run.out)["uncertainty"]
    assert u["redundancy"] == 1 and u["sigma0"] is not None
    path = write_pairs(tmp_path / "one.csv", x[:1], x[:1] + 1)
    run = cli("align", path, "--model", "translation", "--sigma", "0.01", "--json", "-q")
    u = json.loads(run.out)["uncertainty"]
    assert u["redundancy"] == 0 and u["sigma0"] is None and u["global_test"] is None
    assert "no redundancy" in " ".join(u["warnings"])


def _tilted(rng, degrees):
    n = 25
    x = np.column_stack([rng.uniform(0, 200, n), rng.uniform(0, 200, n), rng.uniform(0, 40, n)])
    tilt = Rotation.from_rotvec([np.radians(degrees), 0, 0]).as_matrix() @ yaw_rotation(0.4, "z")
    return x, x @ tilt.T + np.array([10.0, 20.0, 3.0]) + rng.normal(0, 0.005, x.shape)


def test_yaw_fit_of_tilted_data_fails_the_global_test_rigid_passes(cli, tmp_path, rng):
    x, y = _tilted(rng, 2.0)
    path = write_pairs(tmp_path / "tilt.csv", x, y)
    yaw = json.loads(cli("align", path, "--model", "yaw", "--sigma", "0.005", "--json", "-q").out)["uncertainty"]
    rigid = json.loads(cli("align", path, "--model", "rigid", "--sigma", "0.005", "--json", "-q").out)["uncertainty"]
    assert yaw["sigma0"] > 100 * 0.005 and not yaw["global_test"]["passed"]
    assert rigid["global_test"]["passed"] and abs(rigid["sigma0"] / 0.005 - 1) < 0.3
    run = cli("align", path, "--model", "yaw", "--sigma", "0.005", "--require-global-test", "-q")
    assert run.code == 3 and "global_test" in run.err
    assert cli("align", path, "--model", "rigid", "--sigma", "0.005", "--require-global-test", "-q").code == 0


def test_uncertainty_block_in_the_document(cli, tmp_path, rng):
    x, y = _tilted(rng, 0.0)
    path = write_pairs(tmp_path / "p.csv", x, y, extra={"id": np.arange(25)})
    doc = json.loads(cli("align", path, "--sigma", "0.005", "--json", "-q").out)
    u = doc["uncertainty"]
    assert u["parameters"] == ["rx", "ry", "rz", "tx", "ty", "tz"]
    assert u["observations"] == 75 and u["unknowns"] == 6 and u["redundancy"] == 69
    assert u["covariance_scaled_by"] == "a_priori" and np.array(u["covariance"]).shape == (6, 6)
    assert set(u["std"]) == set(u["parameters"]) and all(v > 0 for v in u["std"].values())
    test = u["global_test"]
    assert test["dof"] == 69 and test["alpha"] == 0.05 and test["critical"] == pytest.approx(89.391, abs=1e-3)
    points = u["points"]
    assert len(points) == 25 and [p["w"] for p in points] == sorted((p["w"] for p in points), reverse=True)
    first = points[0]
    assert set(first) >= {"dx", "dy", "dz", "horizontal", "vertical", "w", "redundancy", "mdb", "flags", "id"}
    assert first["horizontal"] == pytest.approx(np.hypot(first["dx"], first["dy"]))
    assert first["vertical"] == first["dz"]
    # without --sigma: covariance from sigma0, no global test; w studentised by sigma0 (Pope's tau)
    u = json.loads(cli("align", path, "--json", "-q").out)["uncertainty"]
    assert u["covariance_scaled_by"] == "sigma0" and u["global_test"] is None and u["points"][0]["w"] > 0
    # clouds have no uncertainty block
    assert doc["helmert"]["convention"] == "position_vector"


def test_vertical_follows_up(cli, tmp_path, rng):
    x, y = _tilted(rng, 0.0)
    path = write_pairs(tmp_path / "p.csv", x, y)
    u = json.loads(cli("align", path, "--model", "yaw", "--up", "z", "--json", "-q").out)["uncertainty"]
    assert u["parameters"] == ["rz", "tx", "ty", "tz"] and u["redundancy"] == 71
    p = json.loads(cli("align", path, "--model", "planar", "--up", "x", "--json", "-q").out)["uncertainty"]
    assert p["parameters"] == ["rx", "ty", "tz"]
    assert all(
        q["vertical"] == q["dx"] and q["horizontal"] == pytest.approx(np.hypot(q["dy"], q["dz"])) for q in p["points"]
    )


def test_two_dimensional_points_have_no_vertical(cli, tmp_path, rng):
    x = rng.uniform(0, 100, (10, 2))
    path = write_pairs(tmp_path / "p2.csv", x, x + np.array([1.0, 2.0]) + rng.normal(0, 0.01, x.shape))
    doc = json.loads(cli("align", path, "--sigma", "0.01", "--json", "-q").out)
    u = doc["uncertainty"]
    assert u["parameters"] == ["r", "tx", "ty"] and u["redundancy"] == 17
    assert all(p["vertical"] is None for p in u["points"]) and "helmert" not in doc


def test_sigma_column_weights_the_pairs(cli, tmp_path, rng):
    x = rng.uniform(0, 100, (20, 3))
    sig = np.where(np.arange(20) < 10, 0.002, 0.02)
    y = x + np.array([1.0, 2.0, 3.0]) + rng.normal(0, 1, x.shape) * sig[:, None]
    path = write_pairs(tmp_path / "s.csv", x, y, extra={"sigma": sig})
    doc = json.loads(cli("align", path, "--sigma", "0.002", "--json", "-q").out)
    weighted = fit(x, y, "rigid", weights=(0.002 / sig) ** 2)
    assert np.allclose(doc["transform"]["matrix"], weighted.matrix, atol=1e-12)
    u = doc["uncertainty"]
    assert u["sigma_apriori"] == 0.002 and u["global_test"]["passed"]
    # the same test statistic whatever sigma of unit weight is named: sum v^2 / sigma_i^2
    other = json.loads(cli("align", path, "--json", "-q").out)["uncertainty"]
    assert other["global_test"]["statistic"] == pytest.approx(u["global_test"]["statistic"], rel=1e-9)
    both = write_pairs(tmp_path / "b.csv", x, y, extra={"sigma": sig, "weight": np.ones(20)})
    run = cli("align", both)
    assert run.code == 2 and "sigma column" in run.err
    bad = sig.copy()
    bad[3] = -1
    run = cli("align", write_pairs(tmp_path / "bad.csv", x, y, extra={"sigma": bad}))
    assert run.code == 2 and "line 5" in run.err and "sigma" in run.err


def test_require_global_test_needs_a_sigma(cli, tmp_path, rng):
    x = rng.uniform(0, 10, (6, 3))
    run = cli("align", write_pairs(tmp_path / "p.csv", x, x), "--require-global-test")
    assert run.code == 2 and "--sigma" in run.err


def test_residuals_out_has_components(cli, tmp_path, rng):
    x, y = _tilted(rng, 0.0)
    path = write_pairs(tmp_path / "p.csv", x, y)
    out = tmp_path / "r.csv"
    assert cli("align", path, "--sigma", "0.005", "--residuals-out", out, "-q").code == 0
    rows = [line.split(",") for line in out.read_text().splitlines()]
    header = rows[0]
    assert header == [
        "index",
        "residual",
        "inlier",
        "dx",
        "dy",
        "dz",
        "horizontal",
        "vertical",
        "w",
        "redundancy",
        "mdb",
        "flags",
    ]
    values = np.array([[float(c) for c in r[:11]] for r in rows[1:]])
    assert np.allclose(np.linalg.norm(values[:, 3:6], axis=1), values[:, 1])
    assert np.allclose(values[:, 6], np.hypot(values[:, 3], values[:, 4]))


def test_apply_covariance_writes_a_sigma_column(cli, tmp_path, rng):
    x, y = _tilted(rng, 0.0)
    doc_path = tmp_path / "T.json"
    assert cli("align", write_pairs(tmp_path / "p.csv", x, y), "--sigma", "0.005", "-t", doc_path, "-q").code == 0
    points = tmp_path / "pts.csv"
    points.write_text("x,y,z\n" + "\n".join(",".join(repr(float(v)) for v in row) for row in x[:5]) + "\n")
    out = tmp_path / "moved.csv"
    run = cli("apply", doc_path, points, "-o", out, "--covariance")
    assert run.code == 0, run.err
    lines = out.read_text().splitlines()
    header = lines[0].split(",")
    assert header[-4:] == ["sigma_x", "sigma_y", "sigma_z", "sigma"]
    document = json.loads(doc_path.read_text())
    t = Transform.from_matrix(document["transform"]["matrix"])
    cov = np.array(document["uncertainty"]["covariance"])
    expected = point_covariance(cov, t, x[:5], "rigid")
    got = np.array([[float(c) for c in line.split(",")] for line in lines[1:]])
    assert np.allclose(got[:, :3], t.apply(x[:5]), atol=1e-9)
    assert np.allclose(got[:, -1], np.sqrt(np.trace(expected, axis1=1, axis2=2)), rtol=1e-9)
    run = cli("apply", doc_path, points, "-o", tmp_path / "inv.csv", "--covariance", "--inverse")
    assert run.code == 2 and "--inverse" in run.err
    # a transform without uncertainty cannot give one
    txt = tmp_path / "T.txt"
    txt.write_text("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    run = cli("apply", txt, points, "-o", tmp_path / "m2.csv", "--covariance")
    assert run.code == 2 and "uncertainty" in run.err
