"""A misspelt manifest field gets the nearest name (issue #24), in batch's manifests and in register's."""

from __future__ import annotations

import shutil

from .conftest import SAMPLE_DATA


def test_batch_suggests_the_field_meant(cli, tmp_path):
    shutil.copy(SAMPLE_DATA / "control_points_3d.csv", tmp_path / "p.csv")
    (tmp_path / "m.csv").write_text("pairs,treshold\np.csv,0.05\n")
    run = cli("batch", tmp_path / "m.csv")
    assert "unknown field 'treshold' (did you mean 'threshold'?)" in run.err + run.out


def test_register_suggests_the_field_meant(cli, tmp_path):
    for name in ("scan_0.ply", "scan_1.ply"):
        shutil.copy(SAMPLE_DATA / "scans" / name, tmp_path / name)
    (tmp_path / "m.csv").write_text("path,fixd\nscan_0.ply,true\nscan_1.ply,\n")
    run = cli("register", tmp_path / "m.csv")
    assert run.code == 2 and "unknown field 'fixd' (did you mean 'fixed'?)" in run.err
