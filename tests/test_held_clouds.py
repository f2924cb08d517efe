"""Big float32 clouds held narrow during their registration (pipeline/clouds/held_clouds.py): the same result bytes,
the same points given back, and clouds that are not float32 numbers kept as they are."""

from __future__ import annotations

import json

import numpy as np

from pointalign.io.clouds.cloud import Cloud
from pointalign.io.clouds.formats import read_cloud
from pointalign.pipeline.clouds import held_clouds
from pointalign.pipeline.clouds.held_clouds import HeldCloud, float32_copy
from tests.import_probe import sample_scans


def test_float32_numbers_are_held_narrow_and_given_back_exactly(monkeypatch):
    monkeypatch.setattr(held_clouds, "HELD_FROM", 10)
    points = np.random.default_rng(3).normal(size=(600_000, 3)).astype(np.float32).astype(np.float64)
    held = HeldCloud(Cloud(points, {"intensity": np.arange(600_000, dtype=np.uint16)}))
    taken = held.take()
    assert taken is points
    assert held._points is None  # handed over: the holder keeps no float64 reference
    back = held.cloud()
    assert back.points is not points and back.points.dtype == np.float64 and back.points.flags.c_contiguous
    assert np.array_equal(back.points, points) and np.array_equal(np.signbit(back.points), np.signbit(points))
    assert np.array_equal(back.attributes["intensity"], np.arange(600_000, dtype=np.uint16))


def test_values_that_are_not_float32_numbers_are_kept(monkeypatch):
    monkeypatch.setattr(held_clouds, "HELD_FROM", 10)
    points = np.random.default_rng(4).normal(size=(300_000, 3)).astype(np.float32).astype(np.float64)
    points[299_999, 2] += 1e-12  # one value in the last chunk is no float32 number
    assert float32_copy(points) is None
    held = HeldCloud(Cloud(points))
    assert held.take() is points and held.points is points and held.cloud().points is points


def test_small_clouds_are_not_copied():
    points = np.zeros((50, 3))
    held = HeldCloud(Cloud(points))
    assert held.take() is points and held.cloud().points is points


def test_align_document_and_points_are_the_same_when_held(monkeypatch, cli):
    """The bundled scans (float32 PLY) through the CLI and the library with every cloud held: the same
    document (but its timings), and the result's points are the file's."""
    from pointalign.pipeline.align import align

    a, b = sample_scans()
    plain = cli("align", a, b, "--json", "-q")
    monkeypatch.setattr(held_clouds, "HELD_FROM", 1)
    held = cli("align", a, b, "--json", "-q")
    assert plain.code == held.code == 0, held.err
    first, second = json.loads(plain.out), json.loads(held.out)
    first.pop("timing_s"), second.pop("timing_s")
    assert first == second
    result = align(a, b)
    assert np.array_equal(result.source_points, read_cloud(a).points)
    assert np.array_equal(result.target_points, read_cloud(b).points)
    assert result.source_cloud is not None and result.source_cloud.points is result.source_points
