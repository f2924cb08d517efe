"""What ``register_many`` gives: the scans, the outcome of every pair registered, the edges, the solved
graph; and the rule that a scan no kept edge reaches is an error (exit 1) unless the user allows it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...errors import NoConsensusError
from .edges.edge import EdgeOutcome
from .graph.pose_graph import Edge, Graph
from .scan_set import Scan

SCHEMA = "pointalign.register/1"


class DisconnectedError(NoConsensusError):
    """Some scans are reached by no verified edge (exit 1 unless --allow-disconnected)."""

    kind = "disconnected"


@dataclass(frozen=True)
class ManyResult:
    scans: list[Scan]
    reference: int
    pair_rule: str
    outcomes: list[EdgeOutcome]  # in the order of the candidate pairs
    edges: list[Edge]  # the outcomes' edges, in that order (plus priors of fixed scans at the end)
    graph: Graph
    refined: dict[int, dict[str, Any]] = field(default_factory=dict)
    timing: dict[str, float] = field(default_factory=dict)
    planned: int = 0  # outcomes of the candidate pairs; those after them are pairs the poses suggested
    voxel: float | None = None  # the pairs' registration voxel (pipeline/many_scans/edges/scan_features.py)
    bridging: int = 0  # outcomes after the candidates': pairs tried to join groups of scans not connected

    @property
    def poses(self) -> dict[int, np.ndarray]:
        return self.graph.poses

    @property
    def disconnected(self) -> list[Scan]:
        return [s for s in self.scans if s.index not in self.graph.poses]


def require_connected(result: ManyResult, allow: bool) -> None:
    missing = result.disconnected
    if missing and not allow:
        names = ", ".join(s.name for s in missing)
        raise DisconnectedError(
            f"{len(missing)} of {len(result.scans)} scans are reached by no verified edge from "
            f"{result.scans[result.reference].name}: {names} (see the skipped pairs; --allow-disconnected "
            "lists them without a pose)"
        )
