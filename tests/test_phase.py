"""Phase correlation (De Castro & Morandi 1987): 2-D scans, gravity-aligned clouds, grey images."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.core.registration.phase import correlation_surface, pulses, rasterise, spectrum, tukey_window
from pointalign.samples.scenes import floor_plan, laser_scan, moved_image, sample_image, scan_pair
from tests.conftest import REALDATA, needs_realdata


def _write_scan(path, points):
    np.savetxt(path, points, delimiter=",", header="x,y", comments="", fmt="%.6f")
    return path


def _errors(document, truth: Transform, extent: float) -> tuple[float, float]:
    found = Transform.from_matrix(document["transform"]["matrix"])
    return rotation_difference_deg(found, truth), float(np.linalg.norm(found.translation - truth.translation)) / extent


def test_a_shifted_raster_gives_a_pulse_at_its_shift(rng):
    """eq. (3): target(x) = source(x - s) puts the pulse at s, to a fraction of a cell."""
    points = rng.uniform(-20, 20, (300, 2))
    shift = np.array([3.4, -7.7])  # cells of 1.0
    a, b = rasterise(points, 1.0, 64), rasterise(points + shift, 1.0, 64)
    window = tukey_window(a.shape)
    found = pulses(correlation_surface(spectrum(a, window), spectrum(b, window), a.shape))
    assert np.allclose(found[0].shift, shift, atol=0.5)
    assert found[0].height > 5 * found[1].height


@pytest.mark.parametrize(
    ("kind", "turns"), [("rooms", (0.0, 137.0, 251.0)), ("corridor", (33.0, 181.0, 300.0)), ("posts", (90.0, 359.0))]
)
def test_2d_scans_are_registered_from_any_rotation(cli, tmp_path, kind, turns):
    rng = np.random.default_rng(sum(map(ord, kind)))
    for turn in turns:
        source, target, truth = scan_pair(kind, turn, rng)
        a, b = _write_scan(tmp_path / "a.csv", source), _write_scan(tmp_path / "b.csv", target)
        run = cli("align", a, b, "--pairing", "phase", "--json", "-q")
        assert run.code == 0, (kind, turn, run.err)
        document = json.loads(run.out)
        rotation, translation = _errors(document, truth, float(np.linalg.norm(np.ptp(target, axis=0))))
        assert rotation < 0.5 and translation < 0.01, (kind, turn, rotation, translation)
        assert document["pairing"] == "phase" and document["pairing_detail"]["phase_peak"] > 0


def test_auto_uses_phase_for_2d_clouds_of_different_sizes(cli, tmp_path):
    source, target, truth = scan_pair("rooms", 64.0, np.random.default_rng(5))  # 1440 and 1080 beams
    run = cli("align", _write_scan(tmp_path / "a.csv", source), _write_scan(tmp_path / "b.csv", target), "--json")
    assert run.code == 0, run.err
    document = json.loads(run.out)
    assert document["pairing"] == "phase"
    assert _errors(document, truth, 10.0)[0] < 0.5


def test_a_square_room_is_ambiguous(cli, tmp_path):
    source, target, _ = scan_pair("square", 40.0, np.random.default_rng(2))
    run = cli("align", _write_scan(tmp_path / "a.csv", source), _write_scan(tmp_path / "b.csv", target), "--pairing",
              "phase")
    assert run.code == 1
    assert "ambiguous registration" in run.err


def test_a_featureless_corridor_is_ambiguous(cli, tmp_path):
    walls = np.array([[[0, 0], [40, 0]], [[0, 2], [40, 2]]], dtype=float)
    rng = np.random.default_rng(4)
    source = laser_scan(walls, np.array([18.0, 1.0]), 0.3, rng, max_range=8.0)
    target = laser_scan(walls, np.array([20.0, 1.0]), 0.0, rng, max_range=8.0)
    run = cli("align", _write_scan(tmp_path / "a.csv", source), _write_scan(tmp_path / "b.csv", target), "--pairing",
              "phase")
    assert run.code == 1
    assert "ambiguous registration" in run.err


def test_clouds_on_a_few_cells_are_refused(cli, tmp_path):
    points = np.random.default_rng(1).normal(0, 1e-3, (500, 2))
    a, b = _write_scan(tmp_path / "a.csv", points), _write_scan(tmp_path / "b.csv", points[:400] + 1.0)
    run = cli("align", a, b, "--pairing", "phase", "--phase-cell", "0.5")
    assert run.code == 1
    assert "too few to correlate" in run.err


def test_phase_refuses_a_scale(cli, tmp_path):
    source, target, _ = scan_pair("rooms", 10.0, np.random.default_rng(2))
    run = cli("align", _write_scan(tmp_path / "a.csv", source), _write_scan(tmp_path / "b.csv", target), "--pairing",
              "phase", "--model", "similarity")
    assert run.code == 2
    assert "not a scale" in run.err


def _save_png(path, image):
    from PIL import Image

    Image.fromarray(np.round(image * 255).astype(np.uint8)).save(path)
    return path


@pytest.mark.parametrize(("angle", "shift"), [(0.0, (9.0, -4.5)), (33.0, (12.3, -7.6)), (-121.0, (-20.0, 6.0))])
def test_images_rotated_and_shifted(cli, tmp_path, angle, shift):
    image = sample_image(np.random.default_rng(11))
    # the paper's edge case: the scene fills the field, and rotating it cuts its corners off
    moved, truth = moved_image(image, angle, shift)
    a, b = _save_png(tmp_path / "a.png", image), _save_png(tmp_path / "b.png", moved)
    run = cli("align", a, b, "--pairing", "phase", "--json")
    assert run.code == 0, run.err
    document = json.loads(run.out)
    rotation, translation = _errors(document, truth, 256.0)
    assert rotation < 0.5 and translation < 0.01, (rotation, translation)
    assert document["dimension"] == 2 and document["pairing"] == "phase"


def test_the_image_summary_names_the_pulse_not_an_overlap(cli, tmp_path):
    image = sample_image(np.random.default_rng(11))
    moved, _ = moved_image(image, 33.0, (12.3, -7.6))
    run = cli("align", _save_png(tmp_path / "a.png", image), _save_png(tmp_path / "b.png", moved))
    assert run.code == 0
    assert "phase correlation" in run.err and "chance reaches" in run.err and "no overlap" not in run.err
    assert json.loads(cli("align", tmp_path / "a.png", tmp_path / "b.png", "--json").out)["residuals"]["rmse"] is None


def test_a_small_picture_inside_a_larger_frame(cli, tmp_path):
    image = np.zeros((256, 256))
    image[64:192, 64:192] = sample_image(np.random.default_rng(3), 128)
    moved, truth = moved_image(image, 75.0, (5.0, 8.0))
    run = cli("align", _save_png(tmp_path / "a.png", image), _save_png(tmp_path / "b.png", moved), "--json")
    assert run.code == 0, run.err
    rotation, translation = _errors(json.loads(run.out), truth, 256.0)
    assert rotation < 0.5 and translation < 0.01


def test_uniform_and_unrelated_images_are_refused(cli, tmp_path):
    grey = _save_png(tmp_path / "grey.png", np.full((64, 64), 0.5))
    scene = _save_png(tmp_path / "scene.png", sample_image(np.random.default_rng(1), 64))
    run = cli("align", scene, grey)
    assert run.code == 1 and "uniform" in run.err
    rng = np.random.default_rng(9)
    noise_a = _save_png(tmp_path / "na.png", rng.random((128, 128)))
    noise_b = _save_png(tmp_path / "nb.png", rng.random((128, 128)))
    run = cli("align", noise_a, noise_b)
    assert run.code == 1
    assert "no pulse above chance" in run.err or "ambiguous" in run.err


def test_a_broken_image_is_bad_input(cli, tmp_path):
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 40)
    good = _save_png(tmp_path / "good.png", sample_image(np.random.default_rng(1), 64))
    run = cli("align", broken, good)
    assert run.code == 2
    assert "broken.png" in run.err and "Traceback" not in run.err


def _yawed(points: np.ndarray, degrees: float, shift) -> tuple[np.ndarray, Transform]:
    angle = np.radians(degrees)
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    moved = Transform(rotation, np.asarray(shift, dtype=float))
    return moved.apply(points), moved


def _lidar_case(tmp_path, source_path, target_path, truth_path, degrees):
    from pointalign.io.clouds.formats import read_cloud

    source = read_cloud(str(source_path)).points
    turned, turn = _yawed(source, degrees, (6.0, -4.0, 0.3))
    path = tmp_path / f"turned_{degrees:g}.xyz"
    np.savetxt(path, turned, fmt="%.5f")
    truth = Transform.from_matrix(np.loadtxt(truth_path)).compose(turn.inverse())
    return path, truth


@needs_realdata()
@pytest.mark.realdata
@pytest.mark.parametrize(
    ("folder", "source", "target", "degrees", "model"),
    [
        ("small_gicp", "source.ply", "target.ply", 90.0, "yaw"),
        ("small_gicp", "source.ply", "target.ply", 200.0, "rigid"),
        ("fast_gicp", "251371071.pcd", "251370668.pcd", 200.0, "yaw"),
        ("fast_gicp", "251371071.pcd", "251370668.pcd", 90.0, "rigid"),
    ],
)
def test_lidar_pairs_turned_by_a_known_yaw(cli, tmp_path, folder, source, target, degrees, model):
    """The references are 6-DoF poses with a small tilt (0.05-0.15 degrees): the 4-DoF yaw model cannot
    take it, and over a 50 m scan that tilt is centimetres of height; so the yaw model is held to 5 cm
    across, and the rigid refinement from the same phase start to 5 cm in 3-D."""
    base = REALDATA / folder
    turned, truth = _lidar_case(tmp_path, base / source, base / target, base / "T_target_source.txt", degrees)
    run = cli("align", turned, base / target, "--pairing", "phase", "--model", model, "--json")
    assert run.code == 0, run.err
    found = Transform.from_matrix(json.loads(run.out)["transform"]["matrix"])
    assert rotation_difference_deg(found, truth) < 0.5
    error = found.translation - truth.translation
    assert np.linalg.norm(error[:2] if model == "yaw" else error) < 0.05


@needs_realdata()
@pytest.mark.realdata
def test_overlapping_crops_of_one_scan_moved_by_a_yaw(cli, tmp_path):
    from pointalign.io.clouds.formats import read_cloud

    points = read_cloud(str(REALDATA / "small_gicp" / "target.ply")).points
    x = points[:, 0] - np.median(points[:, 0])
    left, right = points[x < 8.0], points[x > -8.0]  # two crops sharing a 16 m wide band
    moved, truth = _yawed(left, 137.0, (-3.0, 12.0, -0.5))
    a, b = tmp_path / "left.xyz", tmp_path / "right.xyz"
    np.savetxt(a, moved, fmt="%.5f")
    np.savetxt(b, right, fmt="%.5f")
    run = cli("align", a, b, "--model", "yaw", "--json")  # auto: phase for the yaw model
    assert run.code == 0, run.err
    document = json.loads(run.out)
    assert document["pairing"] == "phase"
    found = Transform.from_matrix(document["transform"]["matrix"])
    assert rotation_difference_deg(found, truth.inverse()) < 0.5
    assert np.linalg.norm(found.translation - truth.inverse().translation) < 0.05


def test_floor_plans_are_what_the_tests_assume():
    assert floor_plan("square").shape == (4, 2, 2)
    with pytest.raises(ValueError):
        floor_plan("cathedral")
