"""Pose association: which estimated pose goes with which ground-truth pose.

By timestamp, as evo's ``sync.associate_trajectories`` (nearest time, ``max_diff`` 0.01 s, ``offset_2`` added
to the second trajectory's stamps) does it, vectorised: the shorter trajectory's poses are each matched to the
nearest stamp of the longer one (the later stamp only when it is strictly nearer), within ``max_diff``.
evo can give one pose of the longer trajectory to two poses of the shorter one (repeated stamps, or a shorter
trajectory locally denser): by default (``POLICIES[0]``, "evo") those pairs are kept, as evo keeps them, so that
every figure is evo's. The "one-to-one" policy keeps the nearer of the two (the earlier on a tie) and drops the
other. Either way ``duplicates`` counts the pairs that share a pose with a nearer pair.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ..geometry.transform import FloatArray

_LINEAR_CHUNK = 2048  # rows of the stamp-difference matrix per step on unsorted stamps
POLICIES = ("evo", "one-to-one")  # what to do with a pose that two poses of the other trajectory match


@dataclass(frozen=True)
class Association:
    """Matched pose indices, ``first[k]`` with ``second[k]``, in the order of the first trajectory."""

    first: np.ndarray
    second: np.ndarray
    duplicates: int  # pairs that share a pose with a nearer pair (kept by "evo", dropped by "one-to-one")
    sorted_stamps: bool  # False: the longer trajectory's stamps were unsorted (evo's linear search)

    @property
    def count(self) -> int:
        return int(self.first.shape[0])


def matching_time_indices(
    stamps_1: FloatArray, stamps_2: FloatArray, max_diff: float = 0.01, offset_2: float = 0.0
) -> tuple[np.ndarray, np.ndarray, bool]:
    """evo's ``sync.matching_time_indices``: for each stamp of ``stamps_1`` the nearest of ``stamps_2 + offset_2``
    within ``max_diff`` (indices into both, and whether stamps_2 was sorted)."""
    s1 = np.asarray(stamps_1, dtype=np.float64)
    s2 = np.asarray(stamps_2, dtype=np.float64) + offset_2
    if s2.size == 0 or s1.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), True
    if not np.all(np.diff(s2) >= 0):
        # evo's fallback: argmin of |s2 - s1| per stamp (the first minimum)
        best = np.empty(s1.size, dtype=np.int64)
        diff = np.empty(s1.size)
        for start in range(0, s1.size, _LINEAR_CHUNK):
            block = np.abs(s2[None, :] - s1[start : start + _LINEAR_CHUNK, None])
            best[start : start + _LINEAR_CHUNK] = np.argmin(block, axis=1)
            diff[start : start + _LINEAR_CHUNK] = block[np.arange(block.shape[0]), best[start : start + _LINEAR_CHUNK]]
        keep = diff <= max_diff
        return np.flatnonzero(keep), best[keep], False
    inside = ~((s1 < s2[0] - max_diff) | (s1 > s2[-1] + max_diff))
    upper = np.minimum(np.searchsorted(s2, s1, side="right"), s2.size - 1)
    diff_ub = s2[upper] - s1
    diff_lb = np.where(upper > 0, s1 - s2[np.maximum(upper - 1, 0)], np.inf)
    take_ub = (diff_ub <= max_diff) & (diff_ub < diff_lb)
    take_lb = ~take_ub & (diff_lb <= max_diff) & (diff_lb <= diff_ub)
    keep = inside & (take_ub | take_lb)
    index_2 = np.where(take_ub, upper, upper - 1)
    return np.flatnonzero(keep), index_2[keep].astype(np.int64), True


def associate_by_time(
    stamps_1: FloatArray,
    stamps_2: FloatArray,
    max_diff: float = 0.01,
    offset_2: float = 0.0,
    policy: str = "evo",
) -> Association:
    """evo's ``associate_trajectories(traj_1, traj_2, max_diff, offset_2)`` (nearest_time); ``policy``
    "one-to-one" drops a pair whose pose a nearer pair already has.

    As in evo the search starts from the trajectory with fewer poses (the second when they are equal),
    and the offset is added to the second trajectory's stamps (subtracted from the first's when the first
    is the longer one, exactly as evo computes it).
    """
    s1 = np.asarray(stamps_1, dtype=np.float64)
    s2 = np.asarray(stamps_2, dtype=np.float64)
    second_longer = s2.size > s1.size
    if second_longer:
        short, long_, offset = s1, s2, offset_2
    else:
        short, long_, offset = s2, s1, -offset_2
    if policy not in POLICIES:
        raise InputError(f"--association must be one of {', '.join(POLICIES)}, got {policy!r}")
    index_short, index_long, is_sorted = matching_time_indices(short, long_, max_diff, offset)
    duplicates = int(index_long.size - np.unique(index_long).size)
    if duplicates and policy == "one-to-one":
        delta = np.abs((long_[index_long] + offset) - short[index_short])
        order = np.lexsort((index_short, delta, index_long))  # by long pose, then nearest, then earliest
        first_of_each = np.ones(order.size, dtype=bool)
        first_of_each[1:] = index_long[order][1:] != index_long[order][:-1]
        kept = np.sort(order[first_of_each])
        index_short, index_long = index_short[kept], index_long[kept]
    if second_longer:
        return Association(index_short, index_long, duplicates, is_sorted)
    # evo returns (traj_long reduced, traj_short reduced) in the order of the short trajectory's matches
    return Association(index_long, index_short, duplicates, is_sorted)


def associate_by_index(count_1: int, count_2: int) -> Association:
    """Poses matched by line number (KITTI): pose i with pose i."""
    n = min(count_1, count_2)
    index = np.arange(n, dtype=np.int64)
    return Association(index, index.copy(), 0, True)
