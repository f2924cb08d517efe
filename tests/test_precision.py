"""Moved clouds keep the precision their input held: float64 when float32 cannot hold the moved coordinates."""

from __future__ import annotations

import json

import numpy as np

from pointalign.core.geometry.transform import Transform
from pointalign.io.clouds.formats import read_cloud

from .conftest import SAMPLE_DATA, random_rotation

UTM = np.array([512345.678, 4123456.789, 95.25])


def _header(path) -> str:
    data = path.read_bytes()
    return data[: data.index(b"end_header")].decode()


def _to_utm(tmp_path, rng) -> tuple:
    m = np.eye(4)
    m[:3, :3] = random_rotation(rng, 3)
    m[:3, 3] = UTM
    path = tmp_path / "to_utm.txt"
    np.savetxt(path, m, fmt="%.17g")
    return path, Transform.from_matrix(m)


def test_apply_into_utm_writes_float64_and_says_so(cli, tmp_path, rng):
    t_path, transform = _to_utm(tmp_path, rng)
    source = SAMPLE_DATA / "scan_a.ply"  # float32 coordinates around the origin
    assert "property float x" in _header(source)
    for ext in ("ply", "pcd"):
        out = tmp_path / f"utm.{ext}"
        run = cli("apply", t_path, source, "-o", out)
        assert run.code == 0, run.err
        assert "float64" in run.err and "float32 would round" in run.err
        expected = transform.apply(read_cloud(str(source)).points)
        assert np.abs(read_cloud(str(out)).points - expected).max() < 1e-8  # float32 here: errors up to 0.25 m
    assert "property double x" in _header(tmp_path / "utm.ply")


def test_small_moves_keep_float32_unless_double_is_asked(cli, tmp_path, rng):
    m = np.eye(4)
    m[:3, :3] = random_rotation(rng, 3)
    m[:3, 3] = [0.01, -0.02, 0.005]
    t_path = tmp_path / "small.txt"
    np.savetxt(t_path, m, fmt="%.17g")
    out = tmp_path / "moved.ply"
    run = cli("apply", t_path, SAMPLE_DATA / "scan_a.ply", "-o", out)
    assert run.code == 0 and "float64" not in run.err
    assert "property float x" in _header(out)
    run = cli("apply", t_path, SAMPLE_DATA / "scan_a.ply", "-o", out, "--overwrite", "--precision", "double")
    assert run.code == 0 and "--precision double" in run.err
    assert "property double x" in _header(out)


def test_align_output_into_utm_is_float64(cli, tmp_path, rng):
    t_path, _ = _to_utm(tmp_path, rng)
    target = tmp_path / "target_utm.ply"
    assert cli("apply", t_path, SAMPLE_DATA / "scan_a.ply", "-o", target, "-q").code == 0
    out = tmp_path / "a_in_utm.ply"
    run = cli("align", SAMPLE_DATA / "scan_a.ply", target, "-o", out, "--json")
    assert run.code == 0, run.err
    assert "float64" in run.err and "property double x" in _header(out)
    found = Transform.from_matrix(json.loads(run.out)["transform"]["matrix"])
    moved = read_cloud(str(out)).points
    assert np.abs(moved - found.apply(read_cloud(str(SAMPLE_DATA / "scan_a.ply")).points)).max() < 1e-8


def test_float32_only_mesh_formats_say_what_they_round(cli, tmp_path, rng):
    t_path, _ = _to_utm(tmp_path, rng)
    out = tmp_path / "utm.glb"
    run = cli("apply", t_path, SAMPLE_DATA / "scan_a.ply", "-o", out)
    assert run.code == 0, run.err
    assert "GLB stores float32 coordinates" in run.err and "write .ply or .pcd" in run.err


def test_the_readmes_align_keeps_float32_for_a_small_change(cli, tmp_path):
    """Issue #24: the README's third command moved scan_a from ±0.18 m to ±0.35 m, float32's step went from
    1.5e-8 to 3e-8 m, and the file was widened to float64 (twice the size). Twice the input's own resolution
    is not a loss worth doubling the file for: float32 is kept, and no note."""
    out = tmp_path / "scan_a_moved.ply"
    run = cli("align", SAMPLE_DATA / "scan_a.ply", SAMPLE_DATA / "scan_b.ply", "-o", out, "-t", tmp_path / "T.txt")
    assert run.code == 0, run.err
    assert "property float x" in _header(out) and "float64" not in run.err
    assert out.stat().st_size < 0.6 * (SAMPLE_DATA / "scan_a.ply").stat().st_size * 2


def _shifted(tmp_path, x):
    m = np.eye(4)
    m[0, 3] = x
    path = tmp_path / f"shift_{x}.txt"
    np.savetxt(path, m, fmt="%.17g")
    return path


def test_widening_starts_past_four_times_the_inputs_resolution(cli, tmp_path):
    """scan_a's largest coordinate is 0.176 (float32 step 1.49e-8): moved to ~0.67 the step is 4x (kept), to ~1.4
    it is 8x (widened to float64, and the note gives both steps)."""
    source = SAMPLE_DATA / "scan_a.ply"
    kept, widened = tmp_path / "kept.ply", tmp_path / "widened.ply"
    run = cli("apply", _shifted(tmp_path, 0.5), source, "-o", kept)
    assert run.code == 0 and "float64" not in run.err and "property float x" in _header(kept)
    run = cli("apply", _shifted(tmp_path, 1.2), source, "-o", widened)
    assert run.code == 0 and "property double x" in _header(widened)
    assert "float32 would round the moved coordinates by up to 5.96e-08 (the input held them to 7.45e-09)" in run.err
