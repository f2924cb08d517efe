"""Correspondence files: one row per matched pair, source and target coordinates side by side."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ...core.geometry.moments import WEIGHT_LIMIT
from ...errors import InputError, NotPairsLayoutError
from ..columns import NAN_POLICIES, find_named, finite_rows, lower_names, resolve_column
from ..files import COORDINATE_LIMIT, InputInfo, check_magnitude, extension, read_bytes
from ..npy import load_npy
from ..text_table import PolarsParse, Table, read_table_or
from .csv_columns import pairs_from_parse, plain_layout
from .npy_blocks import read_npy_pairs
from .precision import PairPrecision, precision_columns, read_precision

_AXES = ("x", "y", "z")
_SOURCE_PREFIXES = ("s", "src_", "source_")
_TARGET_PREFIXES = ("t", "dst_", "target_")


@dataclass(frozen=True)
class PairSet:
    """Matched pairs read from a file: ``target[i] ~ T(source[i])``."""

    source: np.ndarray
    target: np.ndarray
    weights: np.ndarray | None
    ids: list[str] | None
    dropped: int
    info: InputInfo
    sigmas: np.ndarray | None = None  # a-priori sigma of each pair's coordinates (a ``sigma`` column)
    precision: PairPrecision | None = None  # per-axis sigmas or a covariance of the target coordinates


def _named_layout(names: list[str]) -> list[int] | None:
    """Source then target coordinate columns found by header name; 2-D when neither side has z."""
    sides = []
    for prefixes in (_SOURCE_PREFIXES, _TARGET_PREFIXES):
        sides.append([find_named(names, [p + axis for p in prefixes]) for axis in _AXES])
    (sx, sy, sz), (tx, ty, tz) = sides
    if None in (sx, sy, tx, ty) or (sz is None) != (tz is None):
        return None
    if sz is None:
        return [sx, sy, tx, ty]  # type: ignore[list-item]
    return [sx, sy, sz, tx, ty, tz]  # type: ignore[list-item]


def _layout(table: Table, columns: Sequence[str] | None) -> tuple[list[int], int | None]:
    """Coordinate column indices (source then target) and the default weight column."""
    names = lower_names(table)
    if columns:
        if len(columns) % 2 or len(columns) < 2:
            raise InputError(f"--columns needs source then target coordinates (2d names), got {len(columns)}")
        return [resolve_column(table, c, "coordinate") for c in columns], None
    if names is not None:
        layout = _named_layout(names)
        if layout is None:
            raise NotPairsLayoutError(
                f"{table.path}: header has no source/target coordinate names (expected sx,sy[,sz],tx,ty[,tz], "
                f"src_x.../dst_x... or source_x.../target_x...; found {', '.join(table.names or [])}); "
                "use --columns to choose"
            )
        return layout, find_named(names, ["weight", "w"])
    if table.columns == 4:
        return [0, 1, 2, 3], None
    if table.columns == 6:
        return list(range(6)), None
    if table.columns == 7:
        return list(range(6)), 6
    raise NotPairsLayoutError(
        f"{table.path}: expected 4 (2-D), 6 (3-D) or 7 (3-D and weight) columns without a header, "
        f"found {table.columns}; add a header or use --columns"
    )


def _refuse_transform_matrix(table: Table) -> None:
    """A headerless square table whose last row is (0, ..., 0, 1) is a homogeneous transform (a 4x4 read as
    four 2-D pairs would give a confident nonsense fit): say so instead."""
    m = table.numeric
    if table.names is not None or m.ndim != 2 or m.shape[0] != m.shape[1] or m.shape[0] < 3:
        return
    last = np.zeros(m.shape[1])
    last[-1] = 1.0
    if np.array_equal(m[-1], last):
        n = m.shape[0]
        raise InputError(
            f"{table.path}: a {n}x{n} matrix whose last row is ({', '.join(['0'] * (n - 1))}, 1): it looks like a "
            "transform, not a file of pairs (use it with apply, check --transform, --expect or --init; if these "
            "really are pairs, add a header such as sx,sy,tx,ty)"
        )


def _all_finite(numeric: np.ndarray) -> bool:
    """True when every cell is finite, from one sequential sum (a NaN or an infinity makes it non-finite; an
    overflow of finite values too, and then finite_rows looks column by column)."""
    with np.errstate(over="ignore", invalid="ignore"):
        return bool(np.isfinite(np.add.reduce(numeric, axis=None)))


def _columns(numeric: np.ndarray, picks: list[int]) -> np.ndarray:
    """The columns ``picks`` as a C-ordered copy: a slice when they are consecutive (one copy, not an
    index gather and then a second copy into C order). A view would save the copy but not the bits: BLAS
    sums strided rows in another order."""
    first = picks[0]
    if picks == list(range(first, first + len(picks))):
        return np.ascontiguousarray(numeric[:, first : first + len(picks)])
    return np.ascontiguousarray(numeric[:, picks])


def _check_pair_magnitude(path: str, source: np.ndarray, target: np.ndarray) -> None:
    """check_magnitude of the pairs side by side, from each side's largest and smallest value (no copy of
    the pairs; the rows are only searched when one is beyond the limit)."""
    limit = COORDINATE_LIMIT
    if all(side.max() <= limit and side.min() >= -limit for side in (source, target)):
        return
    check_magnitude(path, np.hstack([source, target]), "pair")


def _table_from_npy(path: str, data: bytes) -> Table:
    array = load_npy(path, data)
    return Table(path, ",", None, array, {}, None)  # an array has rows, not lines


def read_pairs(
    path: str,
    columns: Sequence[str] | None = None,
    weights_column: str | None = None,
    nan: str = "error",
) -> PairSet:
    """Read a correspondence file (delimited text or ``.npy`` of shape (N, 2d))."""
    if nan not in NAN_POLICIES:
        raise InputError(f"--nan must be one of {', '.join(NAN_POLICIES)}, got {nan!r}")
    ext = extension(path)
    if ext == "npy" and columns is None and weights_column is None:
        one_pass = read_npy_pairs(path)  # the common big file, in one pass (None: read it the general way)
        if one_pass is not None:
            source, target, sha256 = one_pass
            info = InputInfo(path=path, format="npy", points=int(source.shape[0]), sha256=sha256)
            return PairSet(source, target, None, None, 0, info)
    data, digest = read_bytes(path)
    if ext == "npy":
        table = _table_from_npy(path, data)
        fmt = "npy"
        if columns is None and table.columns % 2:
            raise InputError(
                f"{path}: expected shape (N, 2d) with source then target columns, found {table.numeric.shape}"
            )
        if columns is None:
            columns = [str(i + 1) for i in range(table.columns)]
    else:
        as_named = columns is None and weights_column is None  # the layout comes from the header alone

        def from_frame(parse: PolarsParse) -> PairSet | None:
            """The plain big table: both sides from polars' columns (io.pairs.csv_columns), no Table."""
            lower = None if parse.names is None else [n.strip().lower() for n in parse.names]
            layout = None if lower is None or not as_named or not plain_layout(lower) else _named_layout(lower)
            sides = None if layout is None else pairs_from_parse(parse, layout)
            if sides is None:
                return None
            fmt = {",": "csv", ";": "csv", "\t": "tsv", " ": "txt"}[parse.delimiter]
            info = InputInfo(path=path, format=fmt, points=int(sides[0].shape[0]), sha256=digest.hexdigest())
            return PairSet(sides[0], sides[1], None, None, 0, info)

        read = read_table_or(path, data, {"id"}, from_frame)
        if isinstance(read, PairSet):
            return read
        table = read
        fmt = {",": "csv", ";": "csv", "\t": "tsv", " ": "txt"}[table.delimiter]
    _refuse_transform_matrix(table)
    coords, weight_index = _layout(table, columns)
    if weights_column is not None:
        weight_index = resolve_column(table, weights_column, "weight")
    d = len(coords) // 2
    if d not in (2, 3):  # --columns or an .npy can name any even count: only 2-D and 3-D pairs are fitted
        raise InputError(f"{path}: {len(coords)} coordinate columns make {d}-D pairs; pairs are 2-D or 3-D")
    sigma_index = None if table.names is None else find_named(lower_names(table) or [], ["sigma"])
    precision_at = precision_columns(lower_names(table), d, path)
    if precision_at is not None and (sigma_index is not None or weight_index is not None):
        other = "sigma" if sigma_index is not None else "weight"
        raise InputError(
            f"{path}: a {other} column and {precision_at[0].replace('_', '/')} precision columns both weight the "
            "pairs: give one of them"
        )
    used = coords + ([weight_index] if weight_index is not None else [])
    used += [sigma_index] if sigma_index is not None else []
    used += precision_at[1] if precision_at is not None else []
    keep, dropped = (None, 0) if _all_finite(table.numeric) else finite_rows(table, used, nan)
    numeric = table.numeric if keep is None else table.numeric[keep]
    if numeric.shape[0] == 0:
        raise InputError(f"{path}: no pairs left after dropping {dropped} rows with NaN or infinite values")
    weights = None
    if weight_index is not None:
        weights = numeric[:, weight_index]
        negative = np.flatnonzero((weights < 0) | (weights > WEIGHT_LIMIT))
        if negative.size:
            row = int(negative[0])
            line = table.line_of(row) if keep is None else None
            where = f"line {line}" if line is not None else f"pair {row + 1}"
            wanted = f">= 0 and at most {WEIGHT_LIMIT:g} (they are relative)"
            raise InputError(
                f"{path}: {where}, {table.column_label(weight_index)}: weights must be {wanted}, "
                f"found {float(weights[row])!r}"
            )
    sigmas = None
    if sigma_index is not None:
        sigmas = np.ascontiguousarray(numeric[:, sigma_index])
        bad = np.flatnonzero(~(sigmas > 0))
        if bad.size:
            row = int(bad[0])
            line = table.line_of(row) if keep is None else None
            where = f"line {line}" if line is not None else f"pair {row + 1}"
            raise InputError(
                f"{path}: {where}, {table.column_label(sigma_index)}: a sigma must be > 0, found {sigmas[row]!r}"
            )
    precision = None
    if precision_at is not None:
        precision = read_precision(table, numeric, precision_at[0], precision_at[1], keep is None)
    ids = None
    id_index = None if table.names is None else find_named(lower_names(table) or [], ["id"])
    if id_index is not None and id_index in table.text:
        ids = table.text[id_index]
        if keep is not None:
            ids = [v for v, k in zip(ids, keep, strict=True) if k]
    source = _columns(numeric, coords[:d])
    target = _columns(numeric, coords[d:])
    _check_pair_magnitude(path, source, target)
    info = InputInfo(path=path, format=fmt, points=int(source.shape[0]), sha256=digest.hexdigest())
    return PairSet(source, target, weights, ids, dropped, info, sigmas, precision)
