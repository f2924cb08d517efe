"""Transforms on disk: ``.txt`` (matrix rows), ``.npy`` (float64) and ``.json`` (the result document)."""

from __future__ import annotations

import io
import json

import numpy as np

from ..core.geometry.orthonormal import nearest_similarity
from ..core.geometry.transform import Transform
from ..errors import InputError
from .files import extension, read_bytes
from .npy import load_npy

TRANSFORM_EXTENSIONS = ("txt", "npy", "json", "proj")  # and .pdal.json (io.writers.geodetic)


def format_matrix(matrix: np.ndarray) -> str:
    """Rows of full-precision numbers (shortest round-trip repr), as numpy.loadtxt, CloudCompare
    ``-APPLY_TRANS`` and PDAL ``filters.transformation`` read them."""
    return "".join(" ".join(repr(float(v)) for v in row) + "\n" for row in matrix)


def matrix_bytes(path: str, matrix: np.ndarray, document: dict[str, object] | None) -> bytes:
    """The bytes of a transform file whose format follows ``path``'s extension."""
    ext = extension(path)
    if ext == "proj" or path.lower().endswith(".pdal.json"):
        return _geodetic_bytes(path, matrix, document)
    if ext == "txt":
        return format_matrix(matrix).encode()
    if ext == "npy":
        buffer = io.BytesIO()
        np.save(buffer, np.asarray(matrix, dtype=np.float64), allow_pickle=False)
        return buffer.getvalue()
    if ext == "json":
        if document is None:
            raise InputError(f"{path}: a .json transform needs a result document")
        return (json.dumps(document, indent=2) + "\n").encode()
    raise InputError(f"{path}: unsupported transform file type '.{ext}' (use .txt, .npy, .json, .proj or .pdal.json)")


def _geodetic_bytes(path: str, matrix: np.ndarray, document: dict[str, object] | None) -> bytes:
    """``.proj`` (a PROJ Helmert step, in the document's chosen convention) or ``.pdal.json``."""
    from .writers.geodetic import is_pdal, pdal_bytes, proj_bytes

    if is_pdal(path):
        return pdal_bytes(matrix)
    helmert = document.get("helmert") if document is not None else None
    convention = helmert.get("convention", "position_vector") if isinstance(helmert, dict) else "position_vector"
    written = helmert.get(convention, {}).get("proj") if isinstance(helmert, dict) else None
    if isinstance(written, str):  # the document's string: from the fitted parts, not re-split from the matrix
        return (written + "\n").encode()
    try:
        transform = Transform.from_matrix(matrix)
    except ValueError as exc:
        raise InputError(f"{path}: {exc}") from None
    return proj_bytes(transform, str(convention))


def _json_rows(document: object) -> object:
    """The matrix of a JSON transform: a result document's transform.matrix, an object's ``matrix`` (the
    document's own transform block, or what a script writes), or the document itself when it is a list of
    rows (``json.dump(T.tolist())``)."""
    if isinstance(document, list):
        return document
    if isinstance(document, dict):
        transform = document.get("transform")
        if isinstance(transform, dict) and "matrix" in transform:
            return transform["matrix"]
        if "matrix" in document:
            return document["matrix"]
    raise KeyError("transform.matrix")


def _json_matrix(path: str, data: bytes) -> np.ndarray:
    """The matrix of a JSON transform (``_json_rows``): rows of JSON numbers only (no null, string, boolean,
    NaN)."""

    def refuse(constant: str) -> None:
        raise ValueError(f"{constant} is not a JSON number")

    try:
        rows = _json_rows(json.loads(data, parse_constant=refuse))
    except RecursionError:
        raise InputError(f"{path}: not a pointalign result document (JSON nested too deeply)") from None
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(
            f"{path}: not a transform: expected a result document with transform.matrix, an object with "
            f"'matrix', or a list of rows ({exc})"
        ) from None
    if not isinstance(rows, list) or not all(isinstance(row, list) for row in rows):
        raise InputError(f"{path}: transform.matrix is not a list of rows")
    for i, row in enumerate(rows):
        for j, value in enumerate(row):
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise InputError(f"{path}: transform.matrix[{i}][{j}] is {value!r}, expected a number")
    try:
        return np.array(rows, dtype=np.float64)
    except (ValueError, OverflowError) as exc:
        raise InputError(f"{path}: transform.matrix is not a matrix of numbers ({exc})") from None


# One line of row-major values (PDAL's ``filters.transformation`` matrix is such a string of 16; a KITTI
# pose line holds 12): its width tells the shape, (d+1) x (d+1) or d x (d+1), for d = 2 or 3.
_ONE_ROW_SHAPES = {16: (4, 4), 12: (3, 4), 9: (3, 3), 6: (2, 3)}


def _one_row_as_matrix(matrix: np.ndarray) -> np.ndarray:
    if matrix.ndim == 2 and matrix.shape[0] == 1 and matrix.shape[1] in _ONE_ROW_SHAPES:
        return matrix.reshape(_ONE_ROW_SHAPES[matrix.shape[1]])
    return matrix


def read_transform(path: str) -> Transform:
    """A transform from ``.txt``, ``.npy`` or a result document ``.json``."""
    return read_transform_noted(path)[0]


def read_transform_noted(path: str) -> tuple[Transform, str | None]:
    """The transform of ``path`` and, when its rotation was orthonormal only to a few digits (published
    ground truth) and was replaced by the nearest rotation, one line that says so."""
    ext = extension(path)
    if ext not in TRANSFORM_EXTENSIONS:
        raise InputError(
            f"{path}: unsupported transform file type '.{ext}' (use .txt, .npy, .json, .proj or .pdal.json)"
        )
    data, _ = read_bytes(path)
    if ext == "proj":
        from .writers.geodetic import read_proj

        return read_proj(path, data.decode("utf-8", errors="replace")), None
    if path.lower().endswith(".pdal.json"):
        from .writers.geodetic import read_pdal

        matrix = read_pdal(path, data)
    elif ext == "npy":
        matrix = load_npy(path, data)
    elif ext == "json":
        matrix = _json_matrix(path, data)
    else:
        from .text_table import read_table

        table = read_table(path, data)
        matrix = _one_row_as_matrix(table.numeric)
    if not np.isfinite(matrix).all():
        raise InputError(f"{path}: the matrix holds NaN or infinite values")
    if matrix.ndim == 2 and matrix.shape[1] == matrix.shape[0] + 1:  # d x (d+1): the last row is implied
        matrix = np.vstack([matrix, np.eye(1, matrix.shape[1], matrix.shape[0])])
    try:
        found = nearest_similarity(matrix)
    except ValueError as exc:
        raise InputError(f"{path}: {exc}") from None
    if not found.projected:
        return found.transform, None
    return found.transform, (
        f"{path}: the rotation is orthonormal only to {found.deviation:.2g}; "
        "projected onto the nearest rotation (SVD)"
    )
