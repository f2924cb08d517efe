"""Each scan's features computed once (pipeline/many_scans/edges/scan_features.py): a pair registered on them is the
pair
``align`` registers, to the byte."""

import numpy as np

from pointalign.io.clouds.formats import read_cloud
from pointalign.pipeline.align import align
from pointalign.pipeline.many_scans.edges import edge as edge_module
from pointalign.pipeline.many_scans.edges.edge import EdgeJob, register_edge
from pointalign.pipeline.many_scans.edges.pair import pair_options, prepare_scans
from pointalign.pipeline.many_scans.edges.scan_features import pair_voxel, prepare_scan
from pointalign.pipeline.many_scans.register import serial_runner
from pointalign.pipeline.options import AlignOptions
from tests.conftest import SAMPLE_DATA

SCANS = SAMPLE_DATA / "scans"


def test_a_pair_on_prepared_scans_is_the_pair_align_registers(monkeypatch):
    # the edge's last ICP (pipeline/many_scans/edges/edge_icp.py, tested on its own) set aside: the verified pose is
    # align's
    monkeypatch.setattr(edge_module, "polish_edge", lambda edge, *_: edge)
    source, target = (read_cloud(str(SCANS / f"scan_{k}.ply")).points for k in (1, 0))
    options = AlignOptions(pairing="features", max_iterations=100_000)
    prepared, voxel = prepare_scans([source, target], 1, options, serial_runner)  # the target's own voxel
    job = EdgeJob(0, 1, source, target, ("a", "b"), pair_options(options, voxel, prepared[1]), 0.25, *prepared)
    edge = register_edge(job).edge
    alone = align(source, target, options)
    assert edge is not None and alone.verification.confident
    assert np.array_equal(edge.transform, alone.transform.matrix)
    assert (edge.fitness, edge.rmse, edge.max_distance) == (alone.icp.fitness, alone.icp.rmse, alone.icp.max_distance)


def test_a_scan_sparser_than_the_set_voxel_is_a_target_at_its_own_voxel():
    points = read_cloud(str(SCANS / "scan_0.ply")).points
    coarse = prepare_scan(points, 1e-5, "numpy")  # a voxel finer than the scan's spacing: no features at it
    assert coarse.normals is None and coarse.fpfh is None and coarse.spacing > 1e-5
    assert pair_voxel(1e-5, coarse) == coarse.auto_voxel
    fine = prepare_scan(points, coarse.auto_voxel, "numpy")
    assert fine.fpfh is not None and fine.fpfh.shape == (fine.down.shape[0], 33)
    assert pair_voxel(coarse.auto_voxel, fine) == coarse.auto_voxel
