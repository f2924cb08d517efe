"""Turning two point files into matched pairs, by id or by index (the other pairings live in register.py)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ...errors import InputError
from ...io.clouds.cloud import Cloud

_LISTED_IDS = 20


@dataclass(frozen=True)
class Paired:
    source: np.ndarray
    target: np.ndarray
    pairing: str
    detail: dict[str, Any]
    ids: list[str] | None


# The contract's ``auto``, rule by rule: the machine name the document carries, and what the summary says.
PAIRING_RULES = {
    "requested": "asked for with --pairing",
    "pairs_file": "one file of matched pairs",
    "id_columns": "both files carry an id column",
    "cloud_format": "clouds without ids are registered, never paired by row",
    "tables_without_ids": "tables or arrays of points without ids are clouds: registered, never paired by row",
}
# Tables of points: delimited text whose header names the columns, and arrays handed to the library. Without
# ids they are clouds too (the contract's "Pairing"): equal counts are the rule for sensor frames, not a sign
# that rows correspond. The rule's name only says which kind of input it saw.
TABLE_FORMATS = ("csv", "txt", "tsv", "array")
# Rows paired by index (--pairing index) whose fit leaves an rmse above this fraction of the target's RMS
# spread about its centroid probably do not correspond: matched control points leave noise, far below it;
# unrelated rows of six or more points leave half the spread or more (a similarity shrinks towards the centroid).
ROWS_DO_NOT_CORRESPOND = 0.2


@dataclass(frozen=True)
class PairingChoice:
    pairing: str
    rule: str  # a key of PAIRING_RULES

    @property
    def reason(self) -> str:
        return PAIRING_RULES[self.rule]


def is_table_of_points(cloud: Cloud) -> bool:
    """Delimited text with named columns (or an array), as opposed to a scan in a cloud format."""
    fmt = cloud.info.format
    return fmt == "array" or (fmt in TABLE_FORMATS and bool(cloud.extras.get("named_columns")))


def pairing_rule(requested: str, source: Cloud, target: Cloud, model: str = "rigid") -> PairingChoice:
    """The contract's ``auto``: id when both files carry ids; else a registration without correspondences
    (``global_pairing``), whatever the format and the counts: rows are paired by index only when asked."""
    if requested != "auto":
        return PairingChoice(requested, "requested")
    if "id" in source.attributes and "id" in target.attributes:
        return PairingChoice("id", "id_columns")
    if not (is_table_of_points(source) and is_table_of_points(target)):
        return PairingChoice(global_pairing(source.dimension, model), "cloud_format")
    return PairingChoice(global_pairing(source.dimension, model), "tables_without_ids")


def global_pairing(dimension: int, model: str) -> str:
    """Phase correlation for 2-D scans (FPFH is 3-D only) and for gravity-aligned 3-D clouds
    (``--model yaw``: yaw and a translation are what it estimates); features otherwise."""
    return "phase" if dimension == 2 or model == "yaw" else "features"


def choose_pairing(requested: str, source: Cloud, target: Cloud, model: str = "rigid") -> str:
    return pairing_rule(requested, source, target, model).pairing


def index_misfit(rmse: float | None, target: np.ndarray) -> float | None:
    """The index fit's rmse over the target's RMS spread, when that says the rows do not correspond."""
    if rmse is None:  # statistics over no points
        return None
    spread = float(np.sqrt(np.mean(np.sum((target - target.mean(axis=0)) ** 2, axis=1)))) if target.size else 0.0
    if spread > 0 and np.isfinite(rmse) and rmse > ROWS_DO_NOT_CORRESPOND * spread:
        return rmse / spread
    return None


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
