"""benchmarks/scan_generator.py: scans cut out of one real cloud, each seen from its own viewpoint (hidden-point
removal, Katz et al. 2007), with known poses, shuffled; ``register`` (from the CLI) poses a dozen of them
within the issue's tolerance (1 degree, 1 % of the scan's extent)."""

from __future__ import annotations

import importlib
import json

import numpy as np
import pytest

from tests.conftest import REPO, needs_realdata


@pytest.fixture
def generator(monkeypatch):
    monkeypatch.syspath_prepend(str(REPO / "benchmarks"))
    return importlib.import_module("scan_generator")


def test_hidden_point_removal_keeps_the_near_plate_and_drops_what_it_hides(generator):
    # A plate 1 m in front of the eye hides the middle of a wall 3 m away; the wall's rim stays visible.
    rng = np.random.default_rng(0)
    plate = np.column_stack([rng.uniform(-0.5, 0.5, (2000, 2)), np.full(2000, 1.0)])
    wall = np.column_stack([rng.uniform(-3, 3, (8000, 2)), np.full(8000, 3.0)])
    points = np.vstack([plate, wall])
    seen = np.zeros(len(points), bool)
    seen[generator.hidden_point_removal(points, np.zeros(3))] = True
    behind = np.flatnonzero(np.all(np.abs(wall[:, :2]) < 1.2, axis=1)) + len(plate)  # in the plate's shadow (1.5)
    rim = np.flatnonzero(np.any(np.abs(wall[:, :2]) > 2.0, axis=1)) + len(plate)
    assert seen[: len(plate)].mean() > 0.95
    assert seen[behind].mean() < 0.05
    assert seen[rim].mean() > 0.8


@pytest.mark.slow
@needs_realdata()
def test_a_dozen_generated_scans_are_connected_and_posed_within_tolerance(generator, cli, tmp_path):
    scans = generator.cut_scans(generator.scene(), 12, radius=10.0, seed=0)
    named = generator.write_scans(generator.shuffled(scans, seed=0), tmp_path)
    assert [s.loop_index for s in named.values()] != list(range(12))  # the files are not in the loop's order
    run = cli("register", *sorted(tmp_path.glob("scan_*.ply")), "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert not doc["disconnected"]
    errors = generator.pose_errors(doc, named)
    assert len(errors) == 12
    worst_degrees = max(e[0] for e in errors.values())
    worst_percent = max(e[1] for e in errors.values())
    assert worst_degrees <= 1.0 and worst_percent <= 1.0, errors


def test_the_walks_tiles_cannot_be_confused_by_a_rigid_pose(generator):
    # Consecutive tiles are mirror images of each other (no rigid pose maps one onto the other); tiles of
    # the same handedness differ in scale by at least TILE_SCALE (a tenth: 1 m over a 10 m scan).
    scales = [generator.tile_scale(k) for k in range(12)]
    assert scales[:6] == pytest.approx([1.0, 1.0, 1.1, 1.1, 0.9, 0.9])
    for hand in (0, 1):
        same = sorted(scales[hand::2])
        assert min(np.diff(same)) >= generator.TILE_SCALE - 1e-9, same
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(0, 10, 500), rng.uniform(0, 10, 500) ** 2 / 10, rng.uniform(0, 1, 500)])
    world, _ = generator.walk_scene(points, 3)
    tiles = np.split(world, 3)
    left = tiles[0][:, :2].mean(axis=0)
    assert abs(tiles[0][:, 1].mean()) > 1.0  # a lopsided tile: its mirror image is told apart
    assert tiles[1][:, 1].mean() == pytest.approx(-tiles[0][:, 1].mean())  # mirrored across the walk (y = 0)
    assert np.ptp(tiles[2][:, 0]) == pytest.approx(1.1 * np.ptp(tiles[0][:, 0]), rel=0.02)
    assert tiles[1][:, 0].min() > left[0] and tiles[2][:, 0].min() > tiles[1][:, 0].max() - 1.0


@pytest.mark.slow
@needs_realdata()
def test_a_walk_with_bounded_loop_closures_is_posed_and_another_scene_is_left_out(generator, cli, tmp_path):
    # Eight scans 2 m apart on the walk, past --max-pairs (so: nearest by shape, bridges, then loop closures
    # at most 2 a scan), and a scan of another scene (the libpointmatcher car park, seen by hidden-point
    # removal from its middle): the walk connected within tolerance, the stranger disconnected with reasons.
    scans = generator.cut_walk(generator.scene(), 8, radius=10.0, seed=0)
    named = generator.write_scans(generator.shuffled(scans, seed=0), tmp_path)
    stranger = generator.stranger_scan(radius=10.0)
    from pointalign.io.clouds.cloud import Cloud
    from pointalign.io.clouds.formats import cloud_bytes

    (tmp_path / "car_park.ply").write_bytes(cloud_bytes(str(tmp_path / "car_park.ply"), Cloud(stranger, {})))
    paths = [*sorted(tmp_path.glob("scan_*.ply")), tmp_path / "car_park.ply"]
    run = cli("register", *paths, "--max-pairs", "10", "--loop-closures", "2", "--allow-disconnected", "--json", "-q")
    assert run.code == 0, run.err
    doc = json.loads(run.out)
    assert doc["disconnected"] == ["car_park"]
    errors = generator.pose_errors(doc, named)
    assert len(errors) == 8
    assert max(e[0] for e in errors.values()) <= 1.0 and max(e[1] for e in errors.values()) <= 1.0, errors
    loops = [e for e in doc["edges"] if e["stage"] == "loop"]
    loops += [s for s in doc["skipped"] if s["stage"] == "loop"]
    assert loops and len(loops) <= 2 * 9, len(loops)
    assert "at most 2 a scan" in doc["pairs"]["rule"]
    refused = [s for s in doc["skipped"] if "car_park" in (s["source"], s["target"])]
    assert refused and all(s["reason"] for s in refused)
    assert not any("car_park" in (e["source"], e["target"]) for e in doc["edges"])


@needs_realdata()
def test_the_tour_walks_through_two_different_scenes_once_each_and_refuses_more_scans_than_fit(generator):
    world, spans = generator.tour_scene()
    assert [name for name, _, _ in spans] == ["small_gicp", "car_park"]
    assert spans[0][1] == 0.0 and spans[0][2] == pytest.approx(spans[1][1])  # in a row, end to end
    for name, start, end in spans:
        piece = world[(world[:, 0] >= start) & (world[:, 0] < end)]
        assert end - start > 20 and abs(np.percentile(piece[:, 2], 5)) < 0.05, name  # its ground at z = 0
    length = float(world[:, 0].max())
    assert generator.tour_step(24, 8.0, length) == pytest.approx((length - 16) / 23)  # less than STEP
    assert generator.tour_step(5, 8.0, length) == generator.STEP
    with pytest.raises(ValueError, match="do not fit"):
        generator.tour_step(1000, 8.0, length)
    scans = generator.cut_tour(world, 3, 8.0, seed=0)
    assert [s.eye[0] for s in scans] == pytest.approx([8.0, 8.0 + generator.STEP, 8.0 + 2 * generator.STEP])
    assert all(s.points.shape[0] > 1000 for s in scans)
