"""Two clouds in different units (one in mm, one in m) are told so (issue #24), not refused with an error about
a --voxel the user never gave; a small scan in a big map of the same spacing is not."""

from __future__ import annotations

import numpy as np
import pytest

from pointalign.errors import InputError
from pointalign.io.files import InputInfo
from pointalign.pipeline.clouds.align_clouds import refuse_other_units

from .conftest import SAMPLE_DATA

INPUTS = (InputInfo("a", "ply", 0, ""), InputInfo("b", "ply", 0, ""))


@pytest.mark.parametrize("first", ["scaled", "metres"])
def test_a_cloud_in_millimetres_is_told_its_units(cli, tmp_path, first):
    scale = tmp_path / "mm.txt"
    np.savetxt(scale, np.diag([1000.0, 1000.0, 1000.0, 1.0]))
    assert cli("apply", scale, SAMPLE_DATA / "scan_a.ply", "-o", tmp_path / "a_mm.ply", "-q").code == 0
    pair = [tmp_path / "a_mm.ply", SAMPLE_DATA / "scan_b.ply"]
    run = cli("align", *(pair if first == "scaled" else pair[::-1]))
    assert run.code == 2 and "different units?" in run.err and "--voxel" not in run.err, run.err
    assert "differ 9" in run.err  # about 1000x in spacing (a float32 file's rounding aside)


def test_a_small_scan_in_a_big_map_of_the_same_spacing_is_not_refused():
    grid = np.stack(np.meshgrid(np.arange(400.0), np.arange(400.0), indexing="ij"), axis=-1).reshape(-1, 2)
    target = np.column_stack([grid, np.sin(grid[:, 0] / 7.0)])  # 400 x 400, spacing 1
    source = target[(target[:, 0] < 6) & (target[:, 1] < 6)]  # 36 points, 1/70 of the map's size
    refuse_other_units(source, target, float(np.linalg.norm(np.ptp(target, axis=0))), INPUTS)


def test_the_same_scene_a_thousand_times_bigger_is_refused():
    rng = np.random.default_rng(0)
    target = rng.uniform(0.0, 1.0, size=(3000, 3))
    source = target * 1000.0
    with pytest.raises(InputError, match="different units"):
        refuse_other_units(source, target, float(np.linalg.norm(np.ptp(target, axis=0))), INPUTS)
