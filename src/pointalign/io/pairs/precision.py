"""The a-priori precision of each pair beyond one sigma: per-axis sigmas (``sigma_x sigma_y [sigma_z]``),
horizontal and vertical sigmas (``sigma_h [sigma_v]``) or a full covariance (``cov_xx cov_xy ...``).

Like the one-sigma ``sigma`` column, they describe the target (control) coordinates of the pair: the source
coordinates are held fixed in the adjustment (core.estimators.uncertainty). Every value is checked here, where
the file's
line and column are known: sigmas > 0 and finite, a covariance symmetric positive definite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...core.estimators.constrained import axes
from ...errors import InputError
from ..text_table import Table

AXES_KIND, HV_KIND, COVARIANCE_KIND = "axes", "horizontal_vertical", "covariance"
_AXIS_NAMES = ("sigma_x", "sigma_y", "sigma_z")
_HV_NAMES = ("sigma_h", "sigma_v")
_COVARIANCE_NAMES = {
    2: ("cov_xx", "cov_xy", "cov_yy"),
    3: ("cov_xx", "cov_xy", "cov_xz", "cov_yy", "cov_yz", "cov_zz"),
}
_ALL_COVARIANCE = _COVARIANCE_NAMES[3]
# Where each upper-triangle entry of the covariance sits (row, column).
_ENTRIES = {2: ((0, 0), (0, 1), (1, 1)), 3: ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))}
PRECISION_NAMES = (*_AXIS_NAMES, *_HV_NAMES, *_ALL_COVARIANCE)


@dataclass(frozen=True)
class PairPrecision:
    """The columns found and their values (rows as kept after ``--nan drop``)."""

    kind: str  # AXES_KIND, HV_KIND or COVARIANCE_KIND
    columns: tuple[str, ...]  # header names, in the order of ``values``' columns
    values: np.ndarray  # (N, len(columns))

    def covariances(self, up: str = "z") -> np.ndarray:
        """(N, d, d) covariance of each pair's target coordinates; sigma_h on both axes across ``up``."""
        n = self.values.shape[0]
        if self.kind == COVARIANCE_KIND:
            d = 3 if len(self.columns) == 6 else 2
            out = np.empty((n, d, d))
            for k, (i, j) in enumerate(_ENTRIES[d]):
                out[:, i, j] = out[:, j, i] = self.values[:, k]
            return out
        if self.kind == AXES_KIND:
            sigmas = self.values
        else:  # horizontal (and vertical, in 3-D)
            d = 3 if len(self.columns) == 2 else 2
            sigmas = np.empty((n, d))
            horizontal = axes(up)[:2] if d == 3 else (0, 1)
            sigmas[:, list(horizontal)] = self.values[:, :1]
            if d == 3:
                sigmas[:, axes(up)[2]] = self.values[:, 1]
        d = sigmas.shape[1]
        out = np.zeros((n, d, d))
        out[:, np.arange(d), np.arange(d)] = sigmas * sigmas
        return out


def precision_columns(names: list[str] | None, d: int, path: str) -> tuple[str, list[int]] | None:
    """(kind, column indices) of the precision columns in a header (lower-case names), or None without any.
    Refuses a mix of kinds, an incomplete set, or a z-column in a 2-D file."""
    if names is None:
        return None
    present = [n for n in PRECISION_NAMES if n in names]
    if not present:
        return None
    kinds = {
        kind
        for kind, group in ((AXES_KIND, _AXIS_NAMES), (HV_KIND, _HV_NAMES), (COVARIANCE_KIND, _ALL_COVARIANCE))
        if any(n in group for n in present)
    }
    if len(kinds) > 1:
        raise InputError(
            f"{path}: columns {', '.join(present)} describe the precision twice: give per-axis sigmas "
            "(sigma_x, sigma_y[, sigma_z]), horizontal/vertical sigmas (sigma_h[, sigma_v]) or a covariance (cov_*)"
        )
    kind = kinds.pop()
    wanted = {
        AXES_KIND: _AXIS_NAMES[:d],
        HV_KIND: _HV_NAMES[: d - 1],
        COVARIANCE_KIND: _COVARIANCE_NAMES[d],
    }[kind]
    extra = [n for n in present if n not in wanted]
    if extra:
        raise InputError(f"{path}: column {extra[0]} does not apply to {d}-D pairs (expected {', '.join(wanted)})")
    missing = [n for n in wanted if n not in names]
    if missing:
        raise InputError(f"{path}: column {missing[0]} is missing (a {kind} precision needs {', '.join(wanted)})")
    return kind, [names.index(n) for n in wanted]


def read_precision(
    table: Table, numeric: np.ndarray, kind: str, indices: list[int], lines_known: bool
) -> PairPrecision:
    """The checked precision columns of the kept rows ``numeric`` (finite already: io.columns.finite_rows)."""
    values = np.ascontiguousarray(numeric[:, indices])
    names = tuple((table.names or [])[i].strip().lower() for i in indices)

    def refuse(row: int, column: int, what: str) -> None:
        line = table.line_of(row) if lines_known else None
        where = f"line {line}" if line is not None else f"pair {row + 1}"
        raise InputError(f"{table.path}: {where}, {table.column_label(column)}: {what}")

    if kind == COVARIANCE_KIND:
        diagonal = [k for k, (i, j) in enumerate(_ENTRIES[3 if len(indices) == 6 else 2]) if i == j]
    else:
        diagonal = list(range(len(indices)))
    for k in diagonal:
        bad = np.flatnonzero(~(values[:, k] > 0))
        if bad.size:
            row = int(bad[0])
            noun = "a variance" if kind == COVARIANCE_KIND else "a sigma"
            refuse(row, indices[k], f"{noun} must be > 0, found {values[row, k]!r}")
    precision = PairPrecision(kind, names, values)
    if kind == COVARIANCE_KIND:
        _require_positive_definite(precision, indices, refuse)
    return precision


def _require_positive_definite(precision: PairPrecision, indices: list[int], refuse) -> None:  # type: ignore[no-untyped-def]
    """Every covariance positive definite: its smallest eigenvalue above rounding (relative to the largest)."""
    cov = precision.covariances()
    d = cov.shape[1]
    eigen = np.linalg.eigvalsh(cov)  # ascending, per pair
    singular = eigen[:, 0] <= eigen[:, -1] * (d * 4 * np.finfo(float).eps)
    bad = np.flatnonzero(singular)
    if not bad.size:
        return
    row = int(bad[0])
    # name the off-diagonal entry that breaks it: the first 2x2 minor that is not positive, else cov_xy
    entries = _ENTRIES[d]
    culprit = next(
        (k for k, (i, j) in enumerate(entries) if i != j and cov[row, i, j] ** 2 >= cov[row, i, i] * cov[row, j, j]),
        1,
    )
    refuse(
        row,
        indices[culprit],
        f"the covariance ({', '.join(precision.columns)}) is not positive definite (smallest eigenvalue "
        f"{eigen[row, 0]:.3g})",
    )
