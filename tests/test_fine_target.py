"""The fine ICP level's target (pipeline.clouds.fine_target): the full cloud for scans as sparse as the fine level, a
finer voxel grid of bounded size for dense ones; the same accuracy, the same bytes whatever the thread count."""

import json

import numpy as np
import pytest

from pointalign.core.geometry.sampling import voxel_downsample
from pointalign.core.geometry.spacing import median_spacing
from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from pointalign.core.registration.nearest import NearestTree
from pointalign.io.clouds.cloud import Cloud
from pointalign.io.clouds.formats import cloud_bytes, read_cloud
from pointalign.pipeline.clouds import fine_target as fine_module
from pointalign.pipeline.clouds import refine
from tests.conftest import SAMPLE_DATA, run_process

VOXEL = 0.007  # about the automatic voxel of the sample scans
TRUTH = Transform.from_matrix(np.loadtxt(SAMPLE_DATA / "scan_b_from_a_truth.txt"))


def _scan(name: str) -> np.ndarray:
    return read_cloud(str(SAMPLE_DATA / f"{name}.ply")).points


def _dense(points: np.ndarray, count: int, seed: int) -> np.ndarray:
    """``count`` jittered copies of the scan's points (0.1 mm, a tenth of its 1 mm spacing): a dense scan."""
    rng = np.random.default_rng(seed)
    return points[rng.integers(0, points.shape[0], count)] + rng.normal(0.0, 1e-4, (count, 3))


def _coarse(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cell of each point, a unit normal per coarse voxel): what the fine level is given."""
    centroids, cell = voxel_downsample(points, VOXEL)
    normals = np.random.default_rng(0).normal(size=centroids.shape)
    return cell, normals / np.linalg.norm(normals, axis=1, keepdims=True)


def test_a_scan_as_sparse_as_the_fine_level_keeps_every_point() -> None:
    scan = _scan("scan_b")
    tree = NearestTree(scan)
    cell, normals = _coarse(scan)
    fine = fine_module.fine_target(scan, tree, cell, normals, 3.0 * median_spacing(scan))
    assert fine.voxel is None and fine.points is scan and fine.tree is tree
    picked = np.array([0, 17, scan.shape[0] - 1])
    assert np.array_equal(fine.normals[picked], normals[cell[picked]])  # type: ignore[index]


def test_a_dense_target_gets_a_grid_whose_size_does_not_grow_with_the_target() -> None:
    scan = _scan("scan_b")
    distance = VOXEL / 2.0  # the final distance of a dense scan: half a voxel
    sizes = []
    for count in (400_000, 1_200_000):
        dense = _dense(scan, count, count)
        cell, normals = _coarse(dense)
        fine = fine_module.fine_target(dense, NearestTree(dense), cell, normals, distance)
        again = fine_module.fine_target(dense, NearestTree(dense), cell, normals, distance)
        assert fine.voxel == pytest.approx(distance / 6.0)
        stride = -(-count // fine_module.SAMPLE)
        assert fine.points.shape[0] * fine_module.MIN_MERGED <= -(-count // stride)  # 4+ points per cell
        assert fine.tree.n == fine.points.shape[0]
        assert np.array_equal(fine.points, again.points) and np.array_equal(fine.normals, again.normals)  # type: ignore[arg-type]
        # each centroid's normal: the lowest-numbered coarse voxel among its points'
        centroids, member = voxel_downsample(dense[::stride], fine.voxel)
        assert np.array_equal(centroids, fine.points)
        for i in (0, 1, centroids.shape[0] // 2, centroids.shape[0] - 1):
            lowest = cell[::stride][member == i].min()
            assert np.array_equal(fine.normals[i], normals[lowest])  # type: ignore[index]
        sizes.append(fine.points.shape[0])
    # three times the points, about the same grid: the cost of each fine step does not grow with the target
    assert sizes[1] <= 1.25 * sizes[0]


def _dense_pair(folder) -> tuple:  # type: ignore[no-untyped-def]
    a, b = _dense(_scan("scan_a"), 400_000, 1), _dense(_scan("scan_b"), 400_000, 2)
    paths = folder / "a.ply", folder / "b.ply"
    for path, points in zip(paths, (a, b), strict=True):
        path.write_bytes(cloud_bytes(str(path), Cloud(points)))
    turn = np.radians(2.0)
    nudge = Transform(
        np.array([[np.cos(turn), -np.sin(turn), 0.0], [np.sin(turn), np.cos(turn), 0.0], [0.0, 0.0, 1.0]]),
        np.array([0.003, -0.002, 0.001]),
    )
    init = folder / "init.txt"
    np.savetxt(init, nudge.compose(TRUTH).matrix)
    return a, b, paths, init


def _error(found: Transform) -> tuple[float, float]:
    return rotation_difference_deg(found, TRUTH), float(np.linalg.norm(found.translation - TRUTH.translation))


@pytest.mark.long
def test_the_grid_is_as_accurate_as_the_full_dense_target(tmp_path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import pointalign

    a, b, _, init = _dense_pair(tmp_path)
    used = []
    made = refine.fine_target

    def spy(*args, **kwargs):  # type: ignore[no-untyped-def]
        fine = made(*args, **kwargs)
        used.append(fine.voxel)
        return fine

    monkeypatch.setattr(refine, "fine_target", spy)
    grid = pointalign.align(a, b, pairing="nearest", init=str(init))
    monkeypatch.setattr(fine_module, "MIN_MERGED", float("inf"))  # never a grid: the full 400k-point target
    full = pointalign.align(a, b, pairing="nearest", init=str(init))
    assert used[0] is not None and used[1] is None
    for result in (grid, full):
        degrees, metres = _error(result.transform)
        assert degrees < 0.2 and metres < 3e-4, (degrees, metres)  # the scan is 0.24 m across, 1 mm spacing
    assert abs(_error(grid.transform)[0] - _error(full.transform)[0]) < 0.05


@pytest.mark.long
def test_a_dense_pair_from_the_cli_gives_the_same_bytes_whatever_the_thread_count(tmp_path) -> None:  # type: ignore[no-untyped-def]
    _, _, (a, b), init = _dense_pair(tmp_path)
    documents = []
    for threads in ("1", "2"):
        env = {"OMP_NUM_THREADS": threads, "OPENBLAS_NUM_THREADS": threads}
        run = run_process("align", a, b, "--pairing", "nearest", "--init", init, "--json", "-q", env=env)
        assert run.code == 0, run.err
        document = json.loads(run.out)
        document.pop("timing_s")
        documents.append(document)
    assert documents[0] == documents[1]
    degrees, metres = _error(Transform.from_matrix(documents[0]["transform"]["matrix"]))
    assert degrees < 0.2 and metres < 3e-4, (degrees, metres)
    assert documents[0]["verification"]["verdict"] == "confident"
