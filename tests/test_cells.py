"""core.geometry.cells: the automatic voxel's cell counts are the cell counts of voxel_downsample, for every voxel."""

from __future__ import annotations

import numpy as np
import pytest

from pointalign.core.geometry.cells import OccupiedCells
from pointalign.core.geometry.sampling import voxel_downsample
from pointalign.pipeline.clouds.voxels import automatic_voxel


@pytest.mark.parametrize(
    "points",
    [
        np.random.default_rng(0).normal(size=(5000, 3)) * [30.0, 1.0, 0.01],  # a long, thin, flat cloud
        np.random.default_rng(1).uniform(-1e3, 1e3, size=(3000, 2)),
        np.round(np.random.default_rng(2).normal(size=(4000, 3)), 2),  # points on a 1 cm lattice: cell borders
        np.zeros((7, 3)),
        np.ones((1, 3)),
    ],
)
def test_counts_are_voxel_downsamples(points: np.ndarray) -> None:
    cells = OccupiedCells(points)
    for voxel in np.geomspace(1e-4, 1e3, 40):
        assert cells.count(float(voxel)) == voxel_downsample(points, float(voxel))[0].shape[0]


def test_an_empty_set_occupies_nothing() -> None:
    assert OccupiedCells(np.empty((0, 3))).count(0.5) == 0


def test_the_automatic_voxel_leaves_about_its_target_cells() -> None:
    rng = np.random.default_rng(5)
    surface = rng.uniform(0.0, 10.0, size=(60_000, 3)) * [1.0, 1.0, 0.0]  # a 10 x 10 plane
    voxel, spacing = automatic_voxel(surface)
    assert 0.0 < spacing < voxel
    assert 1500 < voxel_downsample(surface, voxel)[0].shape[0] < 4000  # TARGET_CELLS = 2500
