"""Per-pair or per-point residual files: ``index,residual,inlier`` (and ``id`` when there are ids)."""

from __future__ import annotations

import numpy as np

from . import residual_columns


def per_point_csv(residuals: np.ndarray, inlier_mask: np.ndarray, ids: list[str] | None) -> bytes:
    if residuals.shape[0] >= residual_columns.COLUMNS_FROM and residual_columns.available():
        return _per_point_columns(residuals, inlier_mask, ids)
    lines = ["index,id,residual,inlier" if ids is not None else "index,residual,inlier"]
    flags = inlier_mask.astype(np.int8).tolist()
    values = residuals.tolist()
    if ids is not None:
        lines.extend(f"{i},{ids[i]},{values[i]!r},{flags[i]}" for i in range(len(values)))
    else:
        lines.extend(f"{i},{values[i]!r},{flags[i]}" for i in range(len(values)))
    return ("\n".join(lines) + "\n").encode()


def _cell(value: float) -> str:
    return "" if not np.isfinite(value) else repr(float(value))


def survey_csv(
    residuals: np.ndarray, inlier_mask: np.ndarray, ids: list[str] | None, table: dict[str, object]
) -> bytes:
    """``per_point_csv``'s columns, then the residual components (target - T(source)), horizontal and
    vertical parts, Baarda's w, the redundancy number, the minimal detectable bias and flags (``;``-joined).
    Empty cells are undefined values (no a-priori sigma for w, or an uncontrolled coordinate)."""
    if residuals.shape[0] >= residual_columns.COLUMNS_FROM and residual_columns.available():
        return _survey_columns(residuals, inlier_mask, ids, table)
    components: np.ndarray = table["residuals"]  # type: ignore[assignment]
    d = components.shape[1]
    vertical = table["vertical"]
    names = ["index", *(["id"] if ids is not None else []), "residual", "inlier"]
    names += [f"d{a}" for a in "xyz"[:d]] + ["horizontal", "vertical", "w", "redundancy", "mdb", "flags"]
    lines = [",".join(names)]
    flags = inlier_mask.astype(np.int8).tolist()
    for i in range(residuals.shape[0]):
        cells = [str(i), *([ids[i]] if ids is not None else []), repr(float(residuals[i])), str(flags[i])]
        cells += [repr(float(v)) for v in components[i]]
        cells.append(repr(float(table["horizontal"][i])))  # type: ignore[index]
        cells.append("" if vertical is None else repr(float(vertical[i])))  # type: ignore[index]
        for key in ("w", "redundancy", "mdb"):
            cells.append(_cell(table[key][i]))  # type: ignore[index]
        cells.append(";".join(table["flags"][i]))  # type: ignore[index]
        lines.append(",".join(cells))
    return ("\n".join(lines) + "\n").encode()


# The same bytes as the writers above, column by column (io.writers.residual_columns): 0.1 s per million rows.


def _per_point_columns(residuals: np.ndarray, inlier_mask: np.ndarray, ids: list[str] | None) -> bytes:
    c = residual_columns
    names = ["index", *(["id"] if ids is not None else []), "residual", "inlier"]
    columns = [c.integers(np.arange(residuals.shape[0])), *([c.texts(ids)] if ids is not None else [])]
    columns += [c.floats(residuals), c.integers(inlier_mask.astype(np.int8))]
    return c.table_bytes(names, columns)


_FLAG_NAMES = ("removed", "outlier", "low_redundancy", "w_above_critical")


def _survey_columns(
    residuals: np.ndarray, inlier_mask: np.ndarray, ids: list[str] | None, table: dict[str, object]
) -> bytes:
    c = residual_columns
    components: np.ndarray = table["residuals"]  # type: ignore[assignment]
    n, d = components.shape
    names = ["index", *(["id"] if ids is not None else []), "residual", "inlier"]
    names += [f"d{a}" for a in "xyz"[:d]] + ["horizontal", "vertical", "w", "redundancy", "mdb", "flags"]
    columns = [c.integers(np.arange(n)), *([c.texts(ids)] if ids is not None else [])]
    columns += [c.floats(residuals), c.integers(inlier_mask.astype(np.int8))]
    columns += [c.floats(components[:, k]) for k in range(d)]
    columns.append(c.floats(table["horizontal"]))  # type: ignore[arg-type]
    vertical = table["vertical"]
    columns.append(c.empty(n) if vertical is None else c.floats(vertical))  # type: ignore[arg-type]
    columns += [c.cells(table[key]) for key in ("w", "redundancy", "mdb")]  # type: ignore[arg-type]
    flags = table["flags"]
    code = np.zeros(n, dtype=np.int64)
    for bit, name in enumerate(_FLAG_NAMES):
        code |= np.asarray(getattr(flags, name), dtype=np.int64) << bit
    joined = [";".join(name for bit, name in enumerate(_FLAG_NAMES) if k >> bit & 1) for k in range(16)]
    columns.append(c.integers(code).replace_strict(list(range(16)), joined, return_dtype=c.texts([]).dtype))
    return c.table_bytes(names, columns)
