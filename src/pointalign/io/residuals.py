"""Per-pair or per-point residual files: ``index,residual,inlier`` (and ``id`` when there are ids)."""

from __future__ import annotations

import numpy as np


def per_point_csv(residuals: np.ndarray, inlier_mask: np.ndarray, ids: list[str] | None) -> bytes:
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
