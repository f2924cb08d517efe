"""Batch rows whose source and target are trajectories (an estimate and its ground truth).

A row is a trajectory row when it names a trajectory field (``format``, ``t_max_diff``, ``t_offset``, ``association``,
``align_first``, ``align_origin``, ``ape_part``, ``rpe_delta``, ``rpe_unit``, ``max_rpe``, or ``model`` none)
or when either of its files is sniffed as a trajectory. ``source`` is the estimate, ``target`` the ground truth;
``output`` gets the aligned estimate in its own format, ``residuals_out`` the per-pose errors.
"""

from __future__ import annotations

import os
from dataclasses import fields
from typing import Any

from ...errors import InputError
from ..options import Distance
from .option_names import TRAJECTORY_OPTIONS

TRAJECTORY_FIELDS = ("format", *TRAJECTORY_OPTIONS)
_PATHS = ("source", "target", "output", "transform_out", "residuals_out", "expect")
_TRUE = {"true", "yes", "1", "on"}
_FALSE = {"false", "no", "0", "off", ""}


def _path(base: str, value: Any) -> str:
    text = os.path.expanduser(str(value).strip())
    return text if os.path.isabs(text) else os.path.join(base, text)


def is_trajectory_row(values: dict[str, Any], base: str) -> bool:
    """Whether a manifest row (its normalised fields) asks for a trajectory alignment."""
    if any(values.get(k) not in (None, "") for k in TRAJECTORY_FIELDS) or str(values.get("model", "")) == "none":
        return True
    if values.get("source") in (None, "") or values.get("target") in (None, ""):
        return False
    from ...io.trajectories.formats import sniff_trajectory

    return any(sniff_trajectory(_path(base, values[k])) is not None for k in ("source", "target"))


def _value(key: str, kind: str, value: Any) -> Any:
    if isinstance(value, str):
        value = value.strip()
    if value in ("", None):
        return None
    if "Distance" in kind:
        return Distance.parse(value, key)
    if kind == "bool":
        if isinstance(value, bool):
            return value
        if str(value).lower() in _TRUE:
            return True
        if str(value).lower() in _FALSE:
            return False
        raise InputError(f"{key}: expected true or false, got {value!r}")
    if "int" in kind and "float" not in kind:
        number = float(value)
        if not number.is_integer():
            raise InputError(f"{key}: expected a whole number, got {value!r}")
        return int(number)
    if "float" in kind:
        return float(value)
    if key == "columns":
        return tuple(c for c in (value.split(",") if isinstance(value, str) else value) if str(c).strip())
    return str(value)


def trajectory_row_options(values: dict[str, Any], base: str, defaults: dict[str, Any]) -> tuple[dict[str, str], Any]:
    """(paths, TrajectoryOptions) of a trajectory row; unknown or cloud-only fields are InputErrors."""
    from .evaluation import TrajectoryOptions

    kinds = {f.name: str(f.type) for f in fields(TrajectoryOptions)}
    paths: dict[str, str] = {}
    settings = {k: v for k, v in defaults.items() if k in kinds}
    for key, value in values.items():
        if key in _PATHS:
            if value not in ("", None):
                paths[key] = _path(base, value)
        elif key in kinds:
            try:
                converted = _value(key, kinds[key], value)
            except ValueError as exc:
                raise InputError(f"{key}: {exc}") from None
            if converted is not None:
                settings[key] = converted
        elif value not in ("", None):
            raise InputError(f"unknown field {key!r} for a trajectory row")
    if "expect" in paths:
        settings["expect"] = paths.pop("expect")
    if "source" not in paths or "target" not in paths:
        raise InputError("a trajectory row needs source (the estimate) and target (the ground truth)")
    return paths, TrajectoryOptions(**settings)


def run_trajectory_row(
    values: dict[str, Any], base: str, defaults: dict[str, Any], overwrite: bool, skip_existing: bool
) -> dict[str, Any]:
    """{status, exit_code, result} of one trajectory row; errors propagate to run_row, which records them."""
    from ...io.transforms import matrix_bytes
    from ...io.writers.atomic import check_outputs, write_outputs
    from .evaluation import align_trajectories, aligned_estimate_bytes, residuals_csv

    paths, options = trajectory_row_options(values, base, defaults)
    outputs = [paths[k] for k in ("output", "transform_out", "residuals_out") if k in paths]
    if skip_existing and outputs and all(os.path.exists(p) for p in outputs):
        document = {"schema": "pointalign.result/1", "status": "skipped", "outputs": outputs}
        return {"status": "skipped", "exit_code": 0, "result": document}
    check_outputs(outputs, overwrite, make_folders=True)
    result = align_trajectories(paths["source"], paths["target"], options)
    document = result.to_dict()
    payloads: dict[str, bytes] = {}
    if "transform_out" in paths:
        payloads[paths["transform_out"]] = matrix_bytes(paths["transform_out"], result.transform.matrix, document)
    if "residuals_out" in paths:
        payloads[paths["residuals_out"]] = residuals_csv(result)
    if "output" in paths:
        payloads[paths["output"]] = aligned_estimate_bytes(result)
    write_outputs(payloads, overwrite)
    return {"status": result.status, "exit_code": 0 if result.status == "ok" else 3, "result": document}
