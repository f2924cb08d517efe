"""Calibration only: while pipeline/verify/recording.py records, every pose a registration visits is refined
and verified like the answer, and handed to the recorder (benchmarks/bench_verification.py labels them)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ...core.geometry.transform import Transform
from ..verify import recording
from .global_registration import graph_fallback, same_pose


def record_visits(
    tries: Any,
    visits: tuple[Any, ...],
    to_global: Callable[[Transform], Transform],
    symmetry: Callable[[Transform, float], Any],
) -> None:
    """``visits``: (the feature search's GlobalResult or None, the final pose, its inlier distance, its
    verification, the half-turned rivals [(axis, pose)]), all in local frames. ``tries``: registration's
    ``_Tries`` (fine ICP and verification of a pose), None without a feature search. ``symmetry(pose,
    distance)``: verify.symmetry.closest_rival of a pose, run from every visited pose as the final pose gets
    it, so that a wrong pose's refusal by its own half-turned rival is measured too (``detail["rival"]``).
    Poses within the search's "same pose" bounds of the final one are the final one and are not recorded
    twice."""
    found, final, distance, verification, half_turns = visits
    recording.record("final", to_global(final), verification)
    if tries is None:
        return
    voxel = tries.plan.voxel
    alternatives = {id(a[1]): a for a in found.alternatives}
    for rank, coarse in enumerate(found.poses, 1):
        if rank == 1:
            consensus, rival, apart = found.ransac, found.detail.get("rival_ratio"), found.detail.get("rival_degrees")
        else:
            consensus, _, rival, apart = alternatives.get(id(coarse), (None, None, None, None))
        refined, _, checked = tries.check(consensus, coarse, rival, apart)
        if not same_pose(refined.transform, final, voxel):
            rival = symmetry(refined.transform, refined.max_distance)
            recording.record("search", to_global(refined.transform), checked, rank=rank, rival=rival)
    for result, coarse, rival, apart in graph_fallback(found, tries.grids, tries.plan, tries.options, []):
        refined, _, checked = tries.check(result, coarse, rival, apart)
        if not same_pose(refined.transform, final, voxel):
            rival = symmetry(refined.transform, refined.max_distance)
            recording.record("graph", to_global(refined.transform), checked, rival=rival)
    for axis, pose in half_turns:
        _, checked = tries.verify_pose(pose, distance, None, None, None)
        recording.record("half_turn", to_global(pose), checked, axis=axis, rival=symmetry(pose, distance))
