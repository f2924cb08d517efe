"""What a ``register`` run hands back: the merged cloud and the result document (pointalign.register/1)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace
from typing import Any

import numpy as np

from ...io.clouds.cloud import Cloud
from .result import SCHEMA, ManyResult


def merged_cloud(result: ManyResult, voxel: float | None) -> Cloud:
    """Every posed scan in the reference frame, one cloud: the attributes all scans share (same kind and
    width), normals turned, and a ``scan`` index; thinned to one point (the first) per ``voxel`` cell."""
    from ...core.geometry.sampling import voxel_downsample

    posed = [s for s in result.scans if s.index in result.poses]
    shared: dict[str, tuple[str, tuple[int, ...]]] = {}
    first = posed[0].cloud.attributes
    for name, values in first.items():
        if name == "scan":
            continue
        if all(
            name in s.cloud.attributes
            and s.cloud.attributes[name].dtype == values.dtype
            and s.cloud.attributes[name].shape[1:] == values.shape[1:]
            for s in posed
        ):
            shared[name] = (values.dtype.str, values.shape[1:])
    pieces = []
    for scan in posed:
        pose = result.poses[scan.index]
        cloud = replace(scan.cloud, attributes={k: scan.cloud.attributes[k] for k in shared}, faces=None)
        pieces.append(cloud.moved(cloud.points @ pose[:3, :3].T + pose[:3, 3], pose[:3, :3]))
    points = np.vstack([p.points for p in pieces])
    attributes = {name: np.concatenate([p.attributes[name] for p in pieces]) for name in shared}
    attributes["scan"] = np.concatenate(
        [np.full(p.count, s.index, dtype=np.int32) for p, s in zip(pieces, posed, strict=True)]
    )
    if voxel is not None:
        _, cell = voxel_downsample(points, voxel)
        keep = np.sort(np.unique(cell, return_index=True)[1])
        points = points[keep]
        attributes = {k: v[keep] for k, v in attributes.items()}
    dtype = np.result_type(*[s.cloud.coordinate_dtype for s in posed])
    return Cloud(points, attributes, coordinate_dtype=dtype)


def _matrix(m: np.ndarray) -> list[list[float]]:
    return [[float(v) for v in row] for row in m]


def _stats(values: Iterable[float]) -> dict[str, float] | None:
    array = np.array(list(values), dtype=np.float64)
    if array.size == 0:
        return None
    return {"count": int(array.size), "mean": float(array.mean()), "max": float(array.max())}


def to_document(result: ManyResult, status: str = "ok") -> dict[str, Any]:
    """The result document (schema pointalign.register/1), docs/register.md describes every key."""
    from ...version import __version__

    graph = result.graph
    scans = []
    for s in result.scans:
        pose = graph.poses.get(s.index)
        scans.append(
            {
                "index": s.index,
                "name": s.name,
                "path": s.cloud.info.path,
                "points": s.cloud.count,
                "sha256": s.cloud.info.sha256,
                "fixed": s.fixed,
                "connected": pose is not None,
                "pose": _matrix(pose) if pose is not None else None,
                "refine": result.refined.get(s.index),
            }
        )
    edges = []
    measured = sum(1 for o in result.outcomes if o.edge is not None)  # the priors of fixed scans follow
    starts = [o.start for o in result.outcomes if o.edge is not None]
    stages = [o.stage for o in result.outcomes if o.edge is not None]
    for k, e in enumerate(result.edges):
        prior = k >= measured
        edges.append(
            {
                "source": result.scans[e.source].name,
                "target": result.scans[e.target].name,
                "kind": "prior" if prior else ("tree" if k in graph.tree else "loop"),
                "matrix": _matrix(e.transform),
                "information": _matrix(e.information),
                "fitness": None if prior else e.fitness,
                "rmse": None if prior else e.rmse,
                "icp_distance": None if prior else e.max_distance,
                "start": None if prior else starts[k],
                "stage": "prior" if prior else stages[k],
                "pruned": k in graph.pruned,
                "pruned_reason": graph.pruned.get(k),
                "last_icp": e.last_icp,
                "residual": {
                    "displacement": graph.displacement.get(k),
                    "rotation_deg": graph.rotation_deg.get(k),
                    "translation": graph.translation.get(k),
                },
            }
        )
    skipped = [
        {
            "source": result.scans[o.source].name,
            "target": result.scans[o.target].name,
            "kind": o.kind,
            "reason": o.skipped,
            "stage": o.stage,
        }
        for o in result.outcomes
        if o.edge is None
    ]
    kept = [k for k in range(len(result.edges)) if k not in graph.pruned and k in graph.displacement]
    return {
        "schema": SCHEMA,
        "version": __version__,
        "status": status,
        "reference": result.scans[result.reference].name,
        "pairs": {
            "rule": result.pair_rule,
            "candidates": result.planned,
            "bridging": result.bridging,
            "suggested_by_poses": len(result.outcomes) - result.planned - result.bridging,
            "edges": len(result.edges),
            "voxel": result.voxel,
        },
        "scans": scans,
        "edges": edges,
        "skipped": skipped,
        "disconnected": [s.name for s in result.disconnected],
        "graph": {
            "nodes": len(graph.poses),
            "edges_kept": len(kept),
            "edges_pruned": len(graph.pruned),
            "tree_edges": len(graph.tree),
            "residual_displacement": _stats(graph.displacement[k] for k in kept),
            "residual_rotation_deg": _stats(graph.rotation_deg[k] for k in kept),
            "residual_translation": _stats(graph.translation[k] for k in kept),
        },
        "timing_s": dict(result.timing),
    }
