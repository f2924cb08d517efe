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
