"""Turning two point files into matched pairs, by id or by index (the other pairings live in register.py)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ..io.cloud import Cloud

_LISTED_IDS = 20


@dataclass(frozen=True)
class Paired:
    source: np.ndarray
    target: np.ndarray
    pairing: str
    detail: dict[str, Any]
    ids: list[str] | None


def choose_pairing(requested: str, source: Cloud, target: Cloud, model: str = "rigid") -> str:
    """The contract's ``auto``: id when both files carry ids, index when the counts agree, else a
    registration without correspondences (``global_pairing``)."""
    if requested != "auto":
        return requested
    if "id" in source.attributes and "id" in target.attributes:
        return "id"
    if source.count == target.count:
        return "index"
    return global_pairing(source.dimension, model)


def global_pairing(dimension: int, model: str) -> str:
    """Phase correlation for 2-D scans (FPFH is 3-D only) and for gravity-aligned 3-D clouds
    (``--model yaw``: yaw and a translation are what it estimates); features otherwise."""
    return "phase" if dimension == 2 or model == "yaw" else "features"


def _id_positions(points: Cloud) -> dict[str, int]:
    ids = points.ids()
    assert ids is not None
    positions: dict[str, int] = {}
    for i, value in enumerate(ids):
        if value in positions:
            raise InputError(
                f"{points.info.path}: id {value!r} appears more than once (rows {positions[value] + 1} and {i + 1})"
            )
        positions[value] = i
    return positions


def pair_points(pairing: str, source: Cloud, target: Cloud) -> Paired:
    if source.points.shape[1] != target.points.shape[1]:
        raise InputError(
            f"{source.info.path} is {source.points.shape[1]}-D but {target.info.path} is {target.points.shape[1]}-D"
        )
    if pairing == "index":
        ns, nt = source.points.shape[0], target.points.shape[0]
        if ns != nt:
            raise InputError(
                f"--pairing index needs the same number of points, got {ns} in {source.info.path} "
                f"and {nt} in {target.info.path}"
            )
        return Paired(source.points, target.points, "index", {}, source.ids())
    if pairing == "id":
        for cloud in (source, target):
            if "id" not in cloud.attributes:
                raise InputError(f"--pairing id: {cloud.info.path} has no 'id' column")
        src_pos, dst_pos = _id_positions(source), _id_positions(target)
        common = [i for i in src_pos if i in dst_pos]  # source order: deterministic
        only_source = [i for i in src_pos if i not in dst_pos]
        only_target = [i for i in dst_pos if i not in src_pos]
        if not common:
            raise InputError(f"--pairing id: no id is shared by {source.info.path} and {target.info.path}")
        si = np.array([src_pos[i] for i in common])
        ti = np.array([dst_pos[i] for i in common])
        detail = {
            "matched": len(common),
            "unmatched_source": len(only_source),
            "unmatched_target": len(only_target),
            "unmatched_source_ids": only_source[:_LISTED_IDS],
            "unmatched_target_ids": only_target[:_LISTED_IDS],
        }
        return Paired(source.points[si], target.points[ti], "id", detail, common)
    raise InputError(f"pairing {pairing!r} does not match rows: use index or id")
