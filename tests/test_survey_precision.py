"""Per-axis sigmas, horizontal/vertical sigmas and full covariances of the target (control) points in a
correspondence file: read, checked (exit 2 naming file, line and column), and honoured by the adjustment, the
w-tests and ``apply --covariance``; the per-test and familywise rates of data snooping."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

SIGMA_H, SIGMA_V = 0.01, 0.03


def _network(seed: int = 7, n: int = 12) -> tuple[np.ndarray, np.ndarray, Rotation, np.ndarray]:
    rng = np.random.default_rng(seed)
    source = np.column_stack([rng.uniform(-800, 800, (n, 2)), rng.uniform(-15, 15, n)])
    rotation = Rotation.from_rotvec([3e-5, -1e-5, 0.2])
    translation = np.array([5000.0, 2000.0, 80.0])
    target = rotation.apply(source) + translation + rng.normal(size=(n, 3)) * [SIGMA_H, SIGMA_H, SIGMA_V]
    return source, target, rotation, translation


def _write(path, source, target, extra: dict[str, np.ndarray] | None = None) -> str:
    extra = extra or {}
    names = ["id", "sx", "sy", "sz", "tx", "ty", "tz", *extra]
    lines = [",".join(names)]
    for i in range(source.shape[0]):
        cells = [f"p{i}", *(repr(float(v)) for v in (*source[i], *target[i]))]
        cells += [repr(float(values[i])) for values in extra.values()]
        lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def _oracle(source, target, covariances):
    """Generalised least squares by scipy (rotation vector + translation), its covariance (J^T J)^-1 in the
    whitened problem, and a function propagating it to T(p) by finite differences."""
    factors = np.linalg.cholesky(np.linalg.inv(covariances))  # C^-1 = L L^T: whiten with L^T

    def transform(params, points):
        return Rotation.from_rotvec(params[:3]).apply(points) + params[3:]

    def whitened(params):
        v = target - transform(params, source)
        return np.einsum("nji,nj->ni", factors, v).ravel()

    start = np.concatenate(
        [Rotation.align_vectors(target - target.mean(0), source - source.mean(0))[0].as_rotvec(), [0, 0, 0]]
    )
    start[3:] = (target - Rotation.from_rotvec(start[:3]).apply(source)).mean(0)
    fit = least_squares(whitened, start, xtol=1e-15, ftol=1e-15, gtol=1e-15, x_scale="jac")
    cov = np.linalg.inv(fit.jac.T @ fit.jac)

    def propagate(points):
        out = []
        for p in points:
            jac = np.empty((3, 6))
            for k in range(6):
                h = np.zeros(6)
                h[k] = 1e-7 if k < 3 else 1e-4
                jac[:, k] = (transform(fit.x + h, p[None])[0] - transform(fit.x - h, p[None])[0]) / (2 * h[k])
            out.append(np.sqrt(np.diag(jac @ cov @ jac.T)))
        return np.array(out)

    return fit.x, cov, propagate


def _axes_covariances(n: int) -> np.ndarray:
    c = np.zeros((n, 3, 3))
    c[:, [0, 1, 2], [0, 1, 2]] = [SIGMA_H**2, SIGMA_H**2, SIGMA_V**2]
    return c


def _document(cli, path, *args):
    run = cli("align", path, "--json", "-q", *args)
    assert run.code == 0, run.err
    return json.loads(run.out)


def test_horizontal_vertical_sigmas_are_the_generalised_least_squares_fit(cli, tmp_path):
    source, target, _, _ = _network()
    n = source.shape[0]
    path = _write(tmp_path / "hv.csv", source, target, {"sigma_h": np.full(n, SIGMA_H), "sigma_v": np.full(n, SIGMA_V)})
    document = _document(cli, path)
    u = document["uncertainty"]
    assert u["stochastic_model"] == "horizontal_vertical"
    params, cov, _ = _oracle(source, target, _axes_covariances(n))
    matrix = np.array(document["transform"]["matrix"])
    assert np.allclose(matrix[:3, 3], params[3:], atol=1e-7)
    assert abs(Rotation.from_matrix(matrix[:3, :3]).as_rotvec() - params[:3]).max() < 1e-9  # 1 µm over the network
    # the a-priori covariance (the sigmas) gives the parameters' std: the translation's equals the oracle's
    std = u["std"]
    for k, name in enumerate(("tx", "ty", "tz")):
        assert std[name] == pytest.approx(np.sqrt(cov[3 + k, 3 + k]), rel=1e-6)
    # the global test compares v^T C^-1 v with chi2(r)
    whitened = sum(
        float(v @ np.linalg.solve(c, v))
        for v, c in zip(target - (source @ matrix[:3, :3].T + matrix[:3, 3]), _axes_covariances(n), strict=True)
    )
    assert u["global_test"]["statistic"] == pytest.approx(whitened, rel=1e-9)


def test_axes_and_covariance_columns_agree_with_horizontal_vertical(cli, tmp_path):
    source, target, _, _ = _network()
    n = source.shape[0]
    h, v = np.full(n, SIGMA_H), np.full(n, SIGMA_V)
    zero = np.zeros(n)
    hv = _document(cli, _write(tmp_path / "hv.csv", source, target, {"sigma_h": h, "sigma_v": v}))
    axes = _document(cli, _write(tmp_path / "ax.csv", source, target, {"sigma_x": h, "sigma_y": h, "sigma_z": v}))
    columns = {"cov_xx": h * h, "cov_xy": zero, "cov_xz": zero, "cov_yy": h * h, "cov_yz": zero, "cov_zz": v * v}
    cov = _document(cli, _write(tmp_path / "cov.csv", source, target, columns))
    assert axes["uncertainty"]["stochastic_model"] == "axes"
    assert cov["uncertainty"]["stochastic_model"] == "covariance"
    for other in (axes, cov):
        assert np.allclose(other["transform"]["matrix"], hv["transform"]["matrix"], rtol=0, atol=1e-9)
        assert np.allclose(other["uncertainty"]["covariance"], hv["uncertainty"]["covariance"], rtol=1e-9, atol=0)


def test_correlated_covariance_is_whitened(cli, tmp_path):
    source, target, _, _ = _network(seed=3)
    n = source.shape[0]
    rng = np.random.default_rng(5)
    blocks = []
    for _ in range(n):
        a = rng.normal(size=(3, 3)) * 0.01
        blocks.append(a @ a.T + np.diag([1e-4, 1e-4, 4e-4]))
    c = np.array(blocks)
    names = {"cov_xx": (0, 0), "cov_xy": (0, 1), "cov_xz": (0, 2), "cov_yy": (1, 1), "cov_yz": (1, 2), "cov_zz": (2, 2)}
    path = _write(tmp_path / "cov.csv", source, target, {k: c[:, i, j] for k, (i, j) in names.items()})
    document = _document(cli, path, "--sigma", "0.01")
    params, cov, _ = _oracle(source, target, c)
    matrix = np.array(document["transform"]["matrix"])
    assert np.allclose(matrix[:3, 3], params[3:], atol=1e-7)
    for k, name in enumerate(("tx", "ty", "tz")):
        assert document["uncertainty"]["std"][name] == pytest.approx(np.sqrt(cov[3 + k, 3 + k]), rel=1e-6)


def test_apply_covariance_propagates_the_per_axis_model(cli, tmp_path):
    source, target, _, _ = _network()
    n = source.shape[0]
    path = _write(tmp_path / "hv.csv", source, target, {"sigma_h": np.full(n, SIGMA_H), "sigma_v": np.full(n, SIGMA_V)})
    doc = tmp_path / "T.json"
    assert cli("align", path, "-t", doc, "-q").code == 0
    points = np.array([[0.0, 0.0, 0.0], [1500.0, -900.0, 30.0], [-300.0, 400.0, -10.0]])
    cloud = tmp_path / "pts.csv"
    cloud.write_text("x,y,z\n" + "\n".join(",".join(repr(float(v)) for v in p) for p in points) + "\n")
    run = cli("apply", doc, cloud, "-o", tmp_path / "moved.csv", "--covariance")
    assert run.code == 0, run.err
    rows = (tmp_path / "moved.csv").read_text().splitlines()
    header = rows[0].split(",")
    got = np.array([[float(c) for c in r.split(",")] for r in rows[1:]])
    sigmas = got[:, [header.index(f"sigma_{a}") for a in "xyz"]]
    _, _, propagate = _oracle(source, target, _axes_covariances(n))
    assert np.allclose(sigmas, propagate(points), rtol=1e-4)
    assert sigmas[0, 2] > 2 * sigmas[0, 0]  # the height is worse than the position, as the control points


def test_w_test_of_a_coordinate_uses_its_own_sigma(cli, tmp_path):
    """A 6 cm error is 6 sigma horizontally but 2 sigma vertically: snooping removes the first, keeps the second."""
    source, target, rotation, translation = _network(seed=11, n=15)
    target = rotation.apply(source) + translation  # exact, then two planted errors
    target[3, 0] += 0.06
    target[8, 2] += 0.06
    n = source.shape[0]
    path = _write(tmp_path / "b.csv", source, target, {"sigma_h": np.full(n, SIGMA_H), "sigma_v": np.full(n, SIGMA_V)})
    u = _document(cli, path, "--robust", "snooping")["uncertainty"]
    assert [r["id"] for r in u["snooping"]["removed"]] == ["p3"]
    kept = next(p for p in u["points"] if p["id"] == "p8")
    assert kept["flags"] == [] and abs(kept["w"]) < u["snooping"]["critical"]
    assert u["snooping"]["removed"][0]["w"] > u["snooping"]["critical"]


@pytest.mark.parametrize(
    ("extra", "line", "fragment"),
    [
        (
            {"sigma_x": [0.01, -0.01], "sigma_y": [0.01, 0.01], "sigma_z": [0.03, 0.03]},
            3,
            "column 8 (sigma_x): a sigma must be > 0",
        ),
        ({"sigma_h": [0.01, 0.01], "sigma_v": [0.03, 0.0]}, 3, "column 9 (sigma_v): a sigma must be > 0"),
        ({"sigma_h": [0.01, 0.01], "sigma_v": [float("nan"), 0.03]}, 2, "column 9 (sigma_v): expected a finite number"),
        (
            {
                "cov_xx": [1e-4, 1e-4],
                "cov_xy": [0.0, 2e-4],
                "cov_xz": [0.0, 0.0],
                "cov_yy": [1e-4, 1e-4],
                "cov_yz": [0.0, 0.0],
                "cov_zz": [9e-4, 9e-4],
            },
            3,
            "column 9 (cov_xy): the covariance (cov_xx, cov_xy, cov_xz, cov_yy, cov_yz, cov_zz) is not positive "
            "definite",
        ),
        (
            {
                "cov_xx": [1e-4, 1e-4],
                "cov_xy": [0.0, 0.0],
                "cov_xz": [0.0, 0.0],
                "cov_yy": [1e-4, 1e-4],
                "cov_yz": [0.0, 0.0],
                "cov_zz": [9e-4, float("inf")],
            },
            3,
            "column 13 (cov_zz): expected a finite number",
        ),
    ],
)
def test_bad_precision_values_exit_2_naming_line_and_column(cli, tmp_path, extra, line, fragment):
    source, target, _, _ = _network(n=2)
    path = _write(tmp_path / "bad.csv", source, target, {k: np.array(v) for k, v in extra.items()})
    out = tmp_path / "T.json"
    run = cli("align", path, "-t", out)
    assert run.code == 2, run.err
    assert f"{path}: line {line}, {fragment}" in run.err
    assert "Traceback" not in run.err and not out.exists()


@pytest.mark.parametrize(
    ("extra", "fragment"),
    [
        ({"sigma_x": 0.01, "sigma_y": 0.01}, "column sigma_z is missing"),
        ({"sigma_h": 0.01}, "column sigma_v is missing"),
        ({"sigma_x": 0.01, "sigma_y": 0.01, "sigma_z": 0.03, "sigma_v": 0.03}, "describe the precision twice"),
        ({"sigma": 0.01, "sigma_h": 0.01, "sigma_v": 0.03}, "a sigma column and horizontal/vertical precision"),
        ({"weight": 1.0, "sigma_x": 0.01, "sigma_y": 0.01, "sigma_z": 0.03}, "a weight column and axes precision"),
    ],
)
def test_inconsistent_precision_columns_exit_2(cli, tmp_path, extra, fragment):
    source, target, _, _ = _network(n=5)
    path = _write(tmp_path / "bad.csv", source, target, {k: np.full(5, v) for k, v in extra.items()})
    run = cli("align", path)
    assert run.code == 2 and fragment in run.err, run.err


def test_alpha0_help_and_summary_give_the_familywise_rate(cli, tmp_path):
    run = cli("align", "--help")
    text = " ".join(run.out.split())
    assert "per w-test" in text and "familywise rate 1-(1-alpha0)^n" in text
    source, target, _, _ = _network(n=20)
    path = _write(
        tmp_path / "p.csv", source, target, {"sigma_h": np.full(20, SIGMA_H), "sigma_v": np.full(20, SIGMA_V)}
    )
    document = _document(cli, path, "--robust", "snooping")
    snooping = document["uncertainty"]["snooping"]
    assert snooping["tests"] == 60
    assert snooping["familywise_alpha"] == pytest.approx(1 - (1 - 0.001) ** 60, rel=1e-12)  # 5.8 %
    run = cli("align", path, "--robust", "snooping")
    assert "alpha0 0.001 per test (familywise 5.8 % over 60 tests)" in " ".join(run.err.split())


@pytest.mark.parametrize("dimension", [2, 3])
@pytest.mark.parametrize("model", ["rigid", "similarity", "translation", "yaw", "yaw-similarity", "planar"])
def test_equal_axis_sigmas_reduce_to_the_one_sigma_column(cli, tmp_path, model, dimension):
    """sigma_x = sigma_y (= sigma_z) = sigma_i is the one-sigma model: the same fit, covariance and w-tests."""
    rng = np.random.default_rng(9)
    n = 14
    source = np.column_stack([rng.uniform(-400, 400, (n, 2)), rng.uniform(-10, 10, n)])[:, :dimension]
    angle = 0.0 if model == "translation" else 0.3
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    target = source @ rotation[:dimension, :dimension].T + [30.0, -20.0, 0.0][:dimension]
    sigmas = rng.uniform(0.005, 0.02, n)
    target += rng.normal(size=target.shape) * sigmas[:, None]
    names = ["sx", "sy", "sz"][:dimension] + ["tx", "ty", "tz"][:dimension]

    def write(path, extra):
        lines = [",".join([*names, *extra])]
        for i in range(n):
            lines.append(",".join(repr(float(v)) for v in (*source[i], *target[i], *(c[i] for c in extra.values()))))
        path.write_text("\n".join(lines) + "\n")
        return path

    axes = {f"sigma_{a}": sigmas for a in "xyz"[:dimension]}
    one = _document(cli, write(tmp_path / "one.csv", {"sigma": sigmas}), "--model", model, "--robust", "snooping")
    per_axis = _document(cli, write(tmp_path / "axes.csv", axes), "--model", model, "--robust", "snooping")
    assert np.allclose(per_axis["transform"]["matrix"], one["transform"]["matrix"], rtol=0, atol=1e-9)
    a, b = per_axis["uncertainty"], one["uncertainty"]
    assert np.allclose(a["covariance"], b["covariance"], rtol=1e-6, atol=1e-18)
    assert a["sigma0"] == pytest.approx(b["sigma0"], rel=1e-6)
    by_id = {p["index"]: p for p in b["points"]}
    for p in a["points"]:
        assert p["w"] == pytest.approx(by_id[p["index"]]["w"], rel=1e-5, abs=1e-9)
        assert p["mdb"] == pytest.approx(by_id[p["index"]]["mdb"], rel=1e-5)
        assert p["redundancy"] == pytest.approx(by_id[p["index"]]["redundancy"], rel=1e-5, abs=1e-9)


def test_ransac_then_the_per_axis_fit_of_its_inliers(cli, tmp_path):
    source, target, _, _ = _network(seed=4, n=15)
    target[2] += [5.0, -3.0, 2.0]  # gross: RANSAC's
    n = source.shape[0]
    extra = {"sigma_h": np.full(n, SIGMA_H), "sigma_v": np.full(n, SIGMA_V)}
    path = _write(tmp_path / "r.csv", source, target, extra)
    document = _document(cli, path, "--ransac", "--threshold", "0.5")
    assert document["inliers"]["count"] == n - 1
    keep = np.arange(n) != 2
    clean = _document(
        cli, _write(tmp_path / "c.csv", source[keep], target[keep], {k: v[keep] for k, v in extra.items()})
    )
    assert np.allclose(document["transform"]["matrix"], clean["transform"]["matrix"], rtol=0, atol=1e-9)
    assert document["uncertainty"]["sigma0"] == pytest.approx(clean["uncertainty"]["sigma0"], rel=1e-9)


def test_two_dimensional_precision(cli, tmp_path):
    rng = np.random.default_rng(2)
    source = rng.uniform(-100, 100, (8, 2))
    target = source + [3.0, 4.0] + rng.normal(size=(8, 2)) * 0.01
    rows = ["sx,sy,tx,ty,sigma_h"] + [
        ",".join(repr(float(v)) for v in (*s, *t, 0.01)) for s, t in zip(source, target, strict=True)
    ]
    (tmp_path / "h.csv").write_text("\n".join(rows) + "\n")
    u = _document(cli, tmp_path / "h.csv")["uncertainty"]
    assert u["stochastic_model"] == "horizontal_vertical" and u["sigma_apriori"] == pytest.approx(0.01)
    rows = ["sx,sy,tx,ty,cov_xx,cov_xy,cov_yy"] + [
        ",".join(repr(float(v)) for v in (*s, *t, 1e-4, 0.0, 1e-4)) for s, t in zip(source, target, strict=True)
    ]
    (tmp_path / "c.csv").write_text("\n".join(rows) + "\n")
    c = _document(cli, tmp_path / "c.csv")["uncertainty"]
    assert np.allclose(c["covariance"], u["covariance"], rtol=1e-9, atol=0)
    rows[0] = "sx,sy,tx,ty,sigma_x,sigma_y,sigma_z"
    rows[1:] = [
        r + ",0.01,0.01,0.01"
        for r in (",".join(repr(float(v)) for v in (*s, *t)) for s, t in zip(source, target, strict=True))
    ]
    (tmp_path / "z.csv").write_text("\n".join(rows) + "\n")
    run = cli("align", tmp_path / "z.csv")
    assert run.code == 2 and "column sigma_z does not apply to 2-D pairs" in run.err


@pytest.mark.parametrize("model", ["rigid", "similarity"])
def test_small_network_at_geocentric_coordinates_converges(cli, tmp_path, model):
    """40 m of control points 6378 km from the origin: Gauss-Newton stops at the target's rounding (1e-9 m),
    and with equal sigmas gives the one-sigma fit."""
    rng = np.random.default_rng(3)
    n = 10
    up = np.array([np.cos(0.84) * np.cos(0.19), np.cos(0.84) * np.sin(0.19), np.sin(0.84)])
    source = 6378137.0 * up + rng.uniform(-20, 20, (n, 3))
    rotation = Rotation.from_rotvec([1e-6, 2e-6, -1.5e-6])
    target = rotation.apply(source) * (1.00001 if model == "similarity" else 1.0) + [-100.0, 50.0, 80.0]
    target += rng.normal(size=(n, 3)) * 0.01
    sigmas = np.full(n, 0.01)
    per_axis = {"sigma_x": sigmas, "sigma_y": sigmas * 1.2, "sigma_z": sigmas * 1.5}
    anisotropic = _document(cli, _write(tmp_path / "a.csv", source, target, per_axis), "--model", model)
    assert anisotropic["uncertainty"]["stochastic_model"] == "axes"
    equal = {"sigma_x": sigmas, "sigma_y": sigmas, "sigma_z": sigmas}
    a = _document(cli, _write(tmp_path / "e.csv", source, target, equal), "--model", model)
    b = _document(cli, _write(tmp_path / "o.csv", source, target, {"sigma": sigmas}), "--model", model)
    ma, mb = np.array(a["transform"]["matrix"]), np.array(b["transform"]["matrix"])
    assert np.abs(ma[:3, :3] - mb[:3, :3]).max() < 1e-9  # the translation is far away: compare the moved points
    assert np.abs((source @ ma[:3, :3].T + ma[:3, 3]) - (source @ mb[:3, :3].T + mb[:3, 3])).max() < 1e-6
