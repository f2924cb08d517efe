"""Transforms that geodetic and point-cloud tools read: a PROJ Helmert step (``.proj``) and a PDAL
``filters.transformation`` stage (``.pdal.json``); and reading both back."""

from __future__ import annotations

import json
import math

import numpy as np

from ...core.estimators.helmert import ARCSEC, CONVENTIONS, parameters
from ...core.geometry.transform import Transform
from ...errors import InputError

PDAL_SUFFIX = ".pdal.json"


def is_pdal(path: str) -> bool:
    return path.lower().endswith(PDAL_SUFFIX)


def proj_string(transform: Transform, convention: str = "position_vector") -> str:
    """``+proj=helmert +x +y +z +rx +ry +rz +s +exact +convention=...`` (arc-seconds, ppm), full precision.

    ``+exact`` makes PROJ use the exact rotation matrix of the three angles (not the small-angle one), so
    that PROJ reproduces the fitted transform to rounding whatever the angles."""
    if convention not in CONVENTIONS:
        raise InputError(f"unknown Helmert convention {convention!r}: expected one of {', '.join(CONVENTIONS)}")
    if transform.dimension != 3:
        raise InputError(
            f"a PROJ Helmert step (.proj) holds a 3-D transform, this one is {transform.dimension}-D: use .txt or .json"
        )
    p = parameters(transform, convention)
    terms = " ".join(f"+{name}={p[name]!r}" for name in ("x", "y", "z", "rx", "ry", "rz", "s"))
    return f"+proj=helmert {terms} +exact +convention={convention}"


def proj_bytes(transform: Transform, convention: str) -> bytes:
    return (proj_string(transform, convention) + "\n").encode()


def _rotation_xyz(a: float, b: float, c: float) -> np.ndarray:
    ca, sa, cb, sb, cc, sc = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(c), math.sin(c)
    rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    rz = np.array([[cc, -sc, 0], [sc, cc, 0], [0, 0, 1]])
    return rx @ ry @ rz


def read_proj(path: str, text: str) -> Transform:
    """A transform from a ``+proj=helmert`` string (as written by :func:`proj_string`; without ``+exact``
    the exact matrix of the angles is used, which differs from PROJ's small-angle one at second order)."""
    values: dict[str, float] = {}
    flags: dict[str, str] = {}
    for token in text.split():
        if not token.startswith("+"):
            raise InputError(f"{path}: expected +key=value terms of a PROJ string, found {token!r}")
        key, _, value = token[1:].partition("=")
        if key in ("x", "y", "z", "rx", "ry", "rz", "s"):
            try:
                values[key] = float(value)
            except ValueError:
                raise InputError(f"{path}: +{key}: expected a number, found {value!r}") from None
        else:
            flags[key] = value
    if flags.get("proj") != "helmert":
        raise InputError(f"{path}: expected a +proj=helmert step, found +proj={flags.get('proj', '')!r}")
    convention = flags.get("convention")
    if convention not in CONVENTIONS:
        raise InputError(f"{path}: +convention must be position_vector or coordinate_frame, found {convention!r}")
    angles = [values.get(k, 0.0) * ARCSEC for k in ("rx", "ry", "rz")]
    rotation = _rotation_xyz(*angles)
    if convention == "coordinate_frame":
        rotation = rotation.T
    scale = 1.0 + values.get("s", 0.0) * 1e-6
    return Transform(rotation, np.array([values.get(k, 0.0) for k in ("x", "y", "z")]), scale)


def pdal_bytes(matrix: np.ndarray) -> bytes:
    """A PDAL pipeline of one ``filters.transformation`` stage: ``matrix`` is the 4x4 row-major matrix as
    16 space-separated numbers (PDAL's documented form). 2-D transforms keep z unchanged."""
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape == (3, 3):
        full = np.eye(4)
        full[:2, :2], full[:2, 3] = m[:2, :2], m[:2, 2]
        m = full
    stage = {"type": "filters.transformation", "matrix": " ".join(repr(float(v)) for v in m.reshape(-1))}
    return (json.dumps([stage], indent=2) + "\n").encode()


def read_pdal(path: str, data: bytes) -> np.ndarray:
    """The 4x4 matrix of the first ``filters.transformation`` stage of a PDAL pipeline (array or
    ``{"pipeline": [...]}``)."""
    try:
        document = json.loads(data)
    except ValueError as exc:
        raise InputError(f"{path}: not JSON ({exc})") from None
    stages = document.get("pipeline") if isinstance(document, dict) else document
    if not isinstance(stages, list):
        raise InputError(f"{path}: a PDAL pipeline is a list of stages or {{'pipeline': [...]}}")
    for stage in stages:
        if isinstance(stage, dict) and stage.get("type") == "filters.transformation":
            try:
                numbers = [float(v) for v in str(stage["matrix"]).split()]
            except (KeyError, ValueError):
                raise InputError(f"{path}: filters.transformation needs a 'matrix' of 16 numbers") from None
            if len(numbers) != 16:
                raise InputError(f"{path}: filters.transformation matrix has {len(numbers)} numbers, expected 16")
            return np.array(numbers).reshape(4, 4)
    raise InputError(f"{path}: no filters.transformation stage")
