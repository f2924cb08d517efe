"""One pair of a ``register`` run through the two-cloud pipeline, on the scans' prepared features.

``pair_registration`` is what ``align(source, target, pairing="features")`` does with two arrays of
points (one BLAS thread, the clouds' conditioning, pipeline/clouds/registration.py's ``register`` with its
verification and fallbacks), minus the result document, and with each scan's local frame, grid, normals
and FPFH from pipeline/many_scans/edges/scan_features.py instead of computed again for every pair. ``prepare_scans``
computes those once per scan for the whole set, at one voxel.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any

import numpy as np

from ....core.geometry.transform import Transform
from ...clouds.registration import Registration
from ...options import AlignOptions, Distance
from .scan_features import PreparedPair, ScanFeatures, pair_voxel, prepare_scan, scan_geometry

Runner = Callable[[Callable[[Any], Any], list[Any]], Iterator[tuple[int, Any]]]


def _prepare(item: tuple[np.ndarray, float, str, tuple[float, float]]) -> ScanFeatures:
    return prepare_scan(*item)


def prepare_scans(
    clouds: list[np.ndarray], reference: int, options: AlignOptions, runner: Runner
) -> tuple[list[ScanFeatures], float]:
    """Every scan's features at one voxel, and that voxel: ``options.features.voxel`` (a percentage: of the
    reference scan's bounding-box diagonal), else the reference scan's automatic voxel (about 2500 cells
    of it), what ``align SCAN REFERENCE`` uses; so a scan added to the set changes nobody else's pairs.
    Each scan is one job of ``runner``; the results are put back in the scans' order."""
    from ....core.geometry.sampling import bounding_diagonal

    geometry: list[Any] = [None] * len(clouds)
    for i, found in runner(scan_geometry, clouds):
        geometry[i] = found
    if options.features.voxel is not None:
        voxel = options.features.voxel.resolve_within(bounding_diagonal(clouds[reference]), "--feature-voxel")
    else:
        voxel = geometry[reference][0]
    prepared: list[Any] = [None] * len(clouds)
    items = [(c, voxel, options.features.fpfh, g) for c, g in zip(clouds, geometry, strict=True)]
    for i, scan in runner(_prepare, items):
        prepared[i] = scan
    return prepared, voxel


def pair_options(options: AlignOptions, voxel: float, target: ScanFeatures) -> AlignOptions:
    """The options a pair runs with: feature pairing at the set's voxel (``pair_voxel``), absolute."""
    return replace(options, pairing="features", voxel=Distance(pair_voxel(voxel, target)))


def pair_registration(
    source: ScanFeatures,
    target: ScanFeatures,
    source_points: np.ndarray,
    target_points: np.ndarray,
    options: AlignOptions,
    init: np.ndarray | None = None,
    matches: Any = None,
    turned_rivals: bool = True,
) -> Registration:
    """The two-cloud pipeline on one pair: ``features`` (FPFH matches, RANSAC, the verification of each
    distinct pose, coarse-to-fine ICP), or with ``init`` (the source's pose in the target's frame) ICP
    from there (``--pairing nearest --init``), with the same verification (``turned_rivals`` False: without
    the symmetry's turned rivals of the final pose). Raises what ``align`` raises."""
    from threadpoolctl import threadpool_limits

    from ...clouds.align_clouds import cloud_conditioning
    from ...clouds.registration import register

    with threadpool_limits(limits=1, user_api="blas"):  # as align: the same bytes whatever the threads
        cloud_conditioning(source_points, target_points, options.estimation.model)
        pairing = "features" if init is None else "nearest"
        start = None if init is None else Transform.from_matrix(init)
        return register(
            source_points,
            target_points,
            pairing,
            replace(options, pairing=pairing),
            init=start,
            prepared=PreparedPair(source, target, matches, turned_rivals),
        )


def shared_features(source: ScanFeatures, target: ScanFeatures) -> tuple[float, Any] | None:
    """The share of the smaller grid's cells whose FPFH descriptors are mutual nearest matches between the
    two scans: a pose-free sign of overlap from the features each scan already has (on the ten bunny scans
    its rank correlation with the true overlap is 0.62; the D2 shape distance's is 0.06); and the matches
    (the pair's registration searches the same ones). None without features."""
    from ....core.registration.features import descriptor_matches

    if source.fpfh is None or target.fpfh is None or source.engine != target.engine:
        return None
    matches = descriptor_matches(source.fpfh, target.fpfh)
    return float(matches[1].sum()) / min(source.fpfh.shape[0], target.fpfh.shape[0]), matches


def order_by_shared_features(
    pairs: list[tuple[int, int]], scans: list[ScanFeatures]
) -> tuple[list[tuple[int, int]], dict[tuple[int, int], Any]]:
    """The pairs, most shared features first (ties and pairs without features keep their order, last),
    and each pair's descriptor matches."""
    found = [shared_features(scans[s], scans[t]) for s, t in pairs]
    order = sorted(range(len(pairs)), key=lambda k: (found[k] is None, -(found[k] or (0.0,))[0], k))
    matches = {pairs[k]: f[1] for k, f in enumerate(found) if f is not None}
    return [pairs[k] for k in order], matches
