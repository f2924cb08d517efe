"""The library behaves as the CLI does: same defaults, same inputs, only PointAlignError on failure."""

from __future__ import annotations

import json

import numpy as np
import pytest

import pointalign
from pointalign.pipeline.options import AlignOptions

from .conftest import random_rotation, write_pairs


def _cli_defaults() -> dict[str, object]:
    from pointalign.cli.lazy_group import import_commands

    import_commands()  # every command module: their decorators register them
    from pointalign.cli.main import cli

    command = cli.commands["align"]
    return {p.name: p.default for p in command.params if p.name}


def test_library_and_cli_share_every_default():
    cli_defaults = _cli_defaults()
    options = AlignOptions.defaults()
    shared = [
        n
        for n in options
        if n in cli_defaults and isinstance(options[n], (int, float, str)) and not isinstance(options[n], bool)
    ]
    assert {"max_iterations", "confidence", "seed", "icp_iterations", "model", "pairing", "match_ratio", "up"} <= set(
        shared
    )
    for name in shared:
        assert cli_defaults[name] == options[name], name
    import inspect

    import pointalign.core.robust.ransac  # the module itself: nothing above needs it loaded

    core = inspect.signature(pointalign.core.robust.ransac.ransac).parameters
    assert core["max_iterations"].default == options["max_iterations"] == cli_defaults["max_iterations"]
    assert core["confidence"].default == options["confidence"]


def test_library_ransac_budget_is_the_clis(cli, tmp_path, rng):
    x = rng.uniform(-10, 10, (60, 3))
    y = x @ random_rotation(rng, 3).T + 2.0
    y[40:] = rng.uniform(-10, 10, (20, 3))
    pairs = write_pairs(tmp_path / "p.csv", x, y)
    library = pointalign.align(str(pairs), ransac=True, threshold=0.05).to_dict()
    run = cli("align", pairs, "--ransac", "--threshold", "0.05", "--json", "-q")
    assert run.code == 0, run.err
    from_cli = json.loads(run.out)
    assert library["ransac"]["max_iterations"] == from_cli["ransac"]["max_iterations"] == 10_000_000
    assert library["transform"]["matrix"] == from_cli["transform"]["matrix"]
    assert library["ransac"]["iterations"] == from_cli["ransac"]["iterations"]


def _rigid(rng, n=60):
    x = rng.uniform(-1, 1, (n, 3))
    r = random_rotation(rng, 3)
    return x, x @ r.T + np.array([0.5, -0.25, 2.0]), r


def test_fit_and_ransac_take_open3d_trimesh_and_duck_typed_clouds(rng, tmp_path):
    o3d = pytest.importorskip("open3d")
    trimesh = pytest.importorskip("trimesh")
    x, y, r = _rigid(rng)
    target_file = tmp_path / "y.csv"
    target_file.write_text("x,y,z\n" + "\n".join(",".join(repr(float(v)) for v in p) for p in y))

    class Duck:
        def __init__(self, vertices):
            self.vertices = vertices

    sources = [x, o3d.geometry.PointCloud(o3d.utility.Vector3dVector(x)), trimesh.PointCloud(x), Duck(x)]
    faces = np.array([[0, 1, 2], [1, 2, 3]])
    sources.append(trimesh.Trimesh(vertices=x, faces=faces, process=False))
    for source in sources:
        for target in (y, trimesh.PointCloud(y), target_file, str(target_file)):
            t = pointalign.fit(source, target)
            assert np.allclose(t.rotation, r, atol=1e-10), (type(source), type(target))
    robust = pointalign.ransac(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(x)), y, threshold=0.01)
    assert robust.inliers.all() and np.allclose(robust.transform.rotation, r, atol=1e-10)


def test_align_with_open3d_clouds_registers_them_as_clouds(rng):
    o3d = pytest.importorskip("open3d")
    from pointalign.io.clouds.formats import read_cloud

    from .conftest import SAMPLE_DATA

    a = read_cloud(str(SAMPLE_DATA / "scan_a.ply")).points
    truth = pointalign.read_transform(str(SAMPLE_DATA / "scan_b_from_a_truth.txt"))
    b = truth.apply(a[::-1])  # reversed rows: the same count, no row in common
    result = pointalign.align(o3d.geometry.PointCloud(o3d.utility.Vector3dVector(a)), trimesh_cloud(b))
    assert result.pairing == "features" and result.pairing_rule == "cloud_format"
    from pointalign.core.geometry.transform import rotation_difference_deg

    assert rotation_difference_deg(result.transform, truth) < 0.01


def trimesh_cloud(points):
    import trimesh

    return trimesh.PointCloud(points)


def test_ransac_takes_a_percentage_threshold_as_align_does(rng):
    x, y, _ = _rigid(rng, 80)
    y[60:] += rng.uniform(1, 3, (20, 3))
    by_percent = pointalign.ransac(x, y, threshold="1%")
    diagonal = float(np.linalg.norm(y.max(axis=0) - y.min(axis=0)))
    assert by_percent.threshold == pytest.approx(0.01 * diagonal)
    assert np.count_nonzero(by_percent.inliers) == 60
    by_number = pointalign.ransac(x, y, threshold=0.01 * diagonal)
    assert np.array_equal(by_percent.transform.matrix, by_number.transform.matrix)
    result = pointalign.align(np.hstack([x, y]), ransac=True, threshold="1%")
    assert result.inlier_count == 60 and result.inlier_threshold == pytest.approx(0.01 * diagonal)


def test_every_failure_is_a_pointalign_error(rng, tmp_path):
    x, y, _ = _rigid(rng)
    cases = {
        "did you mean 'threshold'": lambda: pointalign.ransac(x, y, threshhold=0.1),
        "did you mean 'max_iterations'": lambda: pointalign.align(x, y, max_iteration=10),
        "did you mean 'model'": lambda: pointalign.fit(x, y, modle="rigid"),
        "missing a required argument": lambda: pointalign.fit(x),
        "not finite": lambda: pointalign.fit(x, np.full_like(y, np.nan)),
        "same shape": lambda: pointalign.fit(x, y[:5]),
        "(N, d)": lambda: pointalign.fit(np.zeros(4), y),
        "(N, 2) or (N, 3)": lambda: pointalign.align(np.zeros((4, 5)), np.zeros((4, 5))),
        "expected an (N, 2) or (N, 3) array": lambda: pointalign.fit(object(), y),
        "no such file": lambda: pointalign.align(tmp_path / "missing.ply", y),
        "positive number": lambda: pointalign.ransac(x, y, threshold="-1"),
        "unknown model": lambda: pointalign.fit(x, y, model="affine"),
        "collinear": lambda: pointalign.fit(np.outer(np.arange(5.0), [1, 1, 1]), np.outer(np.arange(5.0), [1, 1, 1])),
    }
    for fragment, call in cases.items():
        with pytest.raises(pointalign.PointAlignError) as caught:
            call()
        assert fragment in str(caught.value), (fragment, str(caught.value))


def test_unexpected_failures_arrive_as_internal_errors(monkeypatch, rng):
    import pointalign.core.estimators.closed_form as closed_form

    def boom(*args, **kwargs):
        raise RuntimeError("synthetic bug")

    monkeypatch.setattr(closed_form, "fit", boom)
    x, y, _ = _rigid(rng)
    with pytest.raises(pointalign.InternalError) as caught:
        pointalign.fit(x, y)
    assert isinstance(caught.value.__cause__, RuntimeError) and "synthetic bug" in str(caught.value)


def test_align_result_has_a_short_repr(rng):
    x, y, _ = _rigid(rng)
    text = repr(pointalign.align(x, y, pairing="index"))
    assert text.startswith("AlignResult(status='ok', model='rigid'") and "rmse=" in text and "inliers=60/60" in text
    assert "rotation_deg=" in text and "array(" not in text and len(text) < 200


def test_py_typed_marker_ships_with_the_package():
    import tomllib

    from .conftest import REPO

    assert (REPO / "src" / "pointalign" / "py.typed").is_file()
    config = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert "py.typed" in config["tool"]["setuptools"]["package-data"]["pointalign"]


def test_api_page_names_every_public_name_and_option():
    from .conftest import REPO

    page = (REPO / "docs" / "api.md").read_text()
    for name in pointalign.__all__:
        if name != "__version__":
            assert f"pointalign.{name}" in page or f"`{name}`" in page, name
    for name in AlignOptions.names():
        assert f"| `{name}` |" in page, name
