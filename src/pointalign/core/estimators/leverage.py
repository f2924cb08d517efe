"""The redundancy numbers of an adjustment, computed only where they are asked for.

For a pair i with weight p_i and centred source point c_i, the diagonal of the hat matrix for coordinate j is
``h_ij = p_i [1, c_i]^T G_j [1, c_i]`` (core.estimators.uncertainty: the design rows are affine in the point) and the
redundancy number ``r_ij = 1 - h_ij`` (Foerstner 1987). Every row depends only on its own pair, so the numbers of
some rows are the same bits as those rows of all the numbers; a million pairs need a second of work for all of
them, and a result document that lists the worst thousand needs only a few thousand rows plus a bound:
``|h_ij| <= p_max z^T |G_j| z`` with z = (1, largest |c_k| per axis), which says that no pair is weakly
controlled (and how far each w can be from |v_ij| sqrt(p_i) / sigma) without computing any row.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.moments import _shifted
from ..geometry.transform import FloatArray

# Rows per block when every row is asked for: temporaries stay in the cache, peak memory stays flat.
_BLOCK = 1 << 16
# Relative slack on the bound: covers the rounding of the few products and sums that form one h_ij.
_ROUNDING = 1e-9


@dataclass(frozen=True)
class Leverage:
    """What the redundancy numbers of an adjustment are made of (no per-pair array of its own)."""

    source: FloatArray  # (N, d) every pair's source point
    used: np.ndarray  # (N,) pairs in the adjustment
    weights: FloatArray  # (N,) p_i (0 for unused)
    centre: FloatArray  # (d,) the centring point of the design
    forms: FloatArray  # (d, d+1, d+1) G_j
    unweighted: bool  # every used weight is 1
    reach: FloatArray  # (d,) the largest |source - centre| per axis over the used pairs (0 when none)

    def _hat(self, points: FloatArray, weights: FloatArray) -> FloatArray:
        """``1 - h`` clipped to [0, 1] for used pairs' source points: h_j = G_00 + 2 c . G_0k + c^T G_kl c."""
        forms = self.forms
        d = forms.shape[0]
        p = _shifted(points, self.centre)
        linear = p @ (2.0 * forms[:, 0, 1:]).T + forms[:, 0, 0]  # (M, d)
        quadratic = (p @ forms[:, 1:, 1:].transpose(1, 0, 2).reshape(d, d * d)).reshape(-1, d, d)  # (M, j, l)
        hat = linear + np.einsum("mjl,ml->mj", quadratic, p)
        if not self.unweighted:
            hat *= weights[:, None]
        np.subtract(1.0, hat, out=hat)
        np.clip(hat, 0.0, 1.0, out=hat)
        return hat

    def _rows_of_used(self, index: np.ndarray) -> FloatArray:
        """The numbers of used pairs ``index`` (ascending), in blocks of at least two rows: BLAS answers a
        one-row product by another kernel (gemv), whose rounding differs from the blocks'."""
        m = index.shape[0]
        d = self.source.shape[1]
        out = np.empty((m, d))
        if m == 1:  # one row: computed as the first of two equal rows
            out[:] = self._hat(self.source[np.repeat(index, 2)], self.weights[np.repeat(index, 2)])[:1]
            return out
        starts = list(range(0, m, _BLOCK))
        if len(starts) > 1 and m - starts[-1] < 2:
            starts.pop()
        ends = [*starts[1:], m]
        for start, end in zip(starts, ends, strict=True):
            rows = index[start:end]
            contiguous = rows[-1] - rows[0] == rows.shape[0] - 1
            points = self.source[rows[0] : rows[-1] + 1] if contiguous else self.source[rows]
            weights = self.weights[rows[0] : rows[-1] + 1] if contiguous else self.weights[rows]
            out[start:end] = self._hat(points, weights)
        return out

    def numbers(self, rows: np.ndarray | None = None) -> FloatArray:
        """(len(rows), d) redundancy numbers of pairs ``rows`` (all pairs when None); NaN for unused pairs."""
        n, d = self.source.shape
        index = np.arange(n) if rows is None else np.asarray(rows, dtype=np.int64)
        out = np.full((index.shape[0], d), np.nan)
        if index.shape[0] == 0:
            return out
        used = self.used[index]
        wanted = index[used]
        if wanted.shape[0]:
            order = np.argsort(wanted, kind="stable")
            values = self._rows_of_used(wanted[order])
            placed = np.empty_like(values)
            placed[order] = values
            out[used] = placed
        return out

    def hat_bound(self) -> float:
        """An upper bound on every used pair's computed h_ij (so every r_ij >= 1 - bound)."""
        if not self.used.any():
            return 0.0
        z = np.concatenate([[1.0], self.reach])
        forms = np.abs(self.forms)
        # the terms of h_j as _hat forms them: G_00, 2 G_0k c_k, G_kl c_k c_l
        quadratic = np.einsum("jkl,k,l->j", forms[:, 1:, 1:], z[1:], z[1:])
        terms = forms[:, 0, 0] + 2.0 * (forms[:, 0, 1:] @ z[1:]) + quadratic
        largest = 1.0 if self.unweighted else float(self.weights.max())
        return float(terms.max()) * largest * (1.0 + _ROUNDING)

    def smallest_number(self) -> float:
        """A lower bound on every used pair's redundancy numbers (0 when the bound says nothing)."""
        return max(0.0, (1.0 - self.hat_bound()) * (1.0 - _ROUNDING))


def reach(points: FloatArray) -> FloatArray:
    """The largest |value| per column of (M, d) points (zeros when there are none)."""
    if points.shape[0] == 0:
        return np.zeros(points.shape[1])
    return np.maximum(-points.min(axis=0), points.max(axis=0))
