"""Fixed scans (manifest ``fixed: true``, with a ``pose``): edges of kind ``prior`` that hold them."""

from __future__ import annotations

import numpy as np

from ..scan_set import Scan
from .pose_graph import Edge


def prior_edges(scans: list[Scan], reference: int, edges: list[Edge]) -> list[Edge]:
    """A fixed scan is tied to the reference by its given relative pose, with an information a million
    times the largest edge's: the optimisation holds it (its deviation is reported as a residual)."""
    fixed = [s for s in scans if s.fixed and s.index != reference]
    if not fixed:
        return []
    scale = max([float(np.trace(e.information)) for e in edges] + [1.0]) * 1e6
    base = scans[reference].init
    assert base is not None
    out = []
    for scan in fixed:
        assert scan.init is not None
        relative = np.linalg.inv(base.matrix) @ scan.init.matrix
        points = scan.cloud.points
        out.append(
            Edge(
                scan.index,
                reference,
                relative,
                np.eye(6) * scale / 6.0,
                1.0,
                0.0,
                max([e.max_distance for e in edges] + [1e-9]),
                points.mean(axis=0),
                np.cov(points.T, bias=True),
            )
        )
    return out
