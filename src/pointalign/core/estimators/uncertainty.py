"""Uncertainty of a correspondence fit: the Gauss-Markov model linearised at the least-squares solution.

The target coordinates are the observations, the source coordinates fixed (the classic
"transformation with observations in the target system"), each pair weighted by ``w_i``:

    l = y_i (d per pair),   l + v = f(x_i; p),   P = diag(w_i ⊗ 1_d)

The closed form is the exact least-squares estimate, so at the solution the normal equations
``A^T P v = 0`` hold and the linearised model gives (Niemeier 2008, ch. 4; Koch 1999, ch. 3):

- redundancy ``r = d N - u`` (N pairs with w > 0, u unknowns of the model);
- ``sigma0^2 = v^T P v / r``, the a-posteriori variance of unit weight;
- ``Q_xx = (A^T P A)^-1`` and ``C_xx = sigma^2 Q_xx`` with sigma the a-priori sigma of unit weight
  when given, else sigma0;
- ``Q_vv = P^-1 - A Q_xx A^T`` (its diagonal only), the redundancy numbers ``r_j = (Q_vv P)_jj``
  (``sum r_j = r``), which data snooping uses (core.robust.snooping).

Parameters: the rotation as a small-angle vector ``omega`` about the target axes at the estimate
(``R' = exp([omega]x) R``; one angle about up for the yaw models and in 2-D), the translation, and the
scale (similarity models). A is formed about the source centroid c for numerical range (ECEF data),
and the covariance mapped to the document's translation ``t`` by ``t = t_c - s R c``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..geometry.moments import _shifted, ones, rowwise
from ..geometry.transform import FloatArray, Transform
from ..statistics.passes import column_reach, populated, residuals_and_squares, row_strided, row_sums
from .constrained import CONSTRAINED_MODELS, axes, planar_equivalent
from .leverage import Leverage, reach


@dataclass(frozen=True)
class Adjustment:
    """The Gauss-Markov quantities of one fit (pairs with weight > 0 only; ``used`` marks them)."""

    parameters: tuple[str, ...]
    observations: int
    unknowns: int
    redundancy: int
    vtpv: float  # v^T P v
    sigma0: float | None  # null when r = 0
    sigma_apriori: float | None
    cofactor: FloatArray  # Q_xx (u, u), document parameters (omega, t, s)
    residuals: FloatArray  # (N, d) target - T(source), every pair
    used: np.ndarray  # (N,) pairs in the adjustment
    weights: FloatArray  # (N,) p_i (0 for unused)
    leverage: Leverage  # the redundancy numbers, row by row on demand
    squares: FloatArray  # (N,) |v_i|^2 of every pair
    # (N, d, d) weight matrix of each pair when the pairs carry per-axis sigmas or a covariance
    # (core.estimators.whitened);
    # None when one weight per pair (``weights``) is the whole stochastic model
    information: FloatArray | None = None

    @cached_property
    def redundancy_numbers(self) -> FloatArray:
        """(N, d): (Q_vv P)_jj, NaN for unused pairs (computed on first use)."""
        return self.leverage.numbers()

    def numbers_at(self, rows: np.ndarray) -> FloatArray:
        """The rows ``rows`` of ``redundancy_numbers`` (the same bits), without computing the others."""
        if "redundancy_numbers" in self.__dict__:
            return self.redundancy_numbers[rows]
        return self.leverage.numbers(rows)

    def weakly_controlled(self, limit: float) -> np.ndarray:
        """Indices of used pairs with a redundancy number below ``limit``; the bound answers for most fits."""
        if self.leverage.smallest_number() >= limit:
            return np.zeros(0, dtype=np.int64)
        numbers = self.redundancy_numbers
        return np.flatnonzero(self.used & (np.min(np.where(self.used[:, None], numbers, 1.0), axis=1) < limit))

    @property
    def sigma(self) -> float | None:
        """The sigma of unit weight that scales the covariance: a-priori when given, else sigma0."""
        return self.sigma_apriori if self.sigma_apriori is not None else self.sigma0

    @property
    def covariance(self) -> FloatArray | None:
        s = self.sigma
        return None if s is None else s * s * self.cofactor

    @property
    def std(self) -> FloatArray | None:
        c = self.covariance
        return None if c is None else np.sqrt(np.clip(np.diag(c), 0.0, None))

    def standardized(self, sigma: float) -> FloatArray:
        """Baarda's w (N, d): ``v_j / (sigma sqrt(q_vv,jj))``; NaN where the redundancy number is ~0 or unused."""
        return self.standardized_rows(None, sigma)

    def standardized_rows(self, rows: np.ndarray | None, sigma: float) -> FloatArray:
        """Baarda's w of the pairs ``rows`` (every pair when None), each from its own variance."""
        numbers = self.redundancy_numbers if rows is None else self.numbers_at(rows)
        residuals = self.residuals if rows is None else self.residuals[rows]
        if self.information is not None:
            blocks = self.information if rows is None else self.information[rows]
            return standardized_blocks(residuals, numbers, blocks, sigma)
        return standardized(residuals, numbers, self.weights if rows is None else self.weights[rows], sigma)

    def tested_weights(self, rows: np.ndarray | None = None) -> FloatArray:
        """(M, d): the weight of each coordinate's w-test, P_jj (p_i on every axis for one weight per pair)."""
        if self.information is not None:
            blocks = self.information if rows is None else self.information[rows]
            return np.einsum("nii->ni", blocks)
        weights = self.weights if rows is None else self.weights[rows]
        return np.broadcast_to(weights[:, None], (weights.shape[0], self.residuals.shape[1]))


def standardized(residuals: FloatArray, numbers: FloatArray, weights: FloatArray, sigma: float) -> FloatArray:
    """Baarda's w of some rows, from their residuals, redundancy numbers and weights (each row on its own)."""
    qvv = numbers / np.where(weights > 0, weights, np.nan)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        w = residuals / (sigma * np.sqrt(qvv))
    return np.where(numbers > _CONTROLLED, w, np.nan)


def standardized_blocks(residuals: FloatArray, numbers: FloatArray, blocks: FloatArray, sigma: float) -> FloatArray:
    """w (M, d) with a weight matrix per pair: ``(P v)_j / (sigma sqrt(P_jj r_j))`` (core.estimators.whitened's r_j);
    NaN where r_j is ~0 or the pair unused."""
    pv = np.einsum("nij,nj->ni", blocks, residuals)
    diagonal = np.einsum("nii->ni", blocks)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = pv / (sigma * np.sqrt(diagonal * numbers))
    return np.where(numbers > _CONTROLLED, w, np.nan)


# Redundancy numbers below this are treated as 0: the observation is not controlled by the others
# and its residual says nothing (Foerstner 1987 calls r < 0.1 badly controlled; this is the numeric floor).
_CONTROLLED = 1e-9


def parameter_names(model: str, dimension: int, up: str = "z") -> tuple[str, ...]:
    """Unknowns of ``model``, in the order of the covariance: rotation, translation, scale."""
    solved = planar_equivalent(model, dimension, up)
    axis_names = "xyz"[:dimension]
    if solved == "translation":
        return tuple(f"t{a}" for a in axis_names)
    if dimension == 2:
        rotation: tuple[str, ...] = ("r",)
    elif solved in CONSTRAINED_MODELS:
        rotation = (f"r{up}",)
    else:
        rotation = ("rx", "ry", "rz")
    translation = tuple(f"t{a}" for a in axis_names)
    if solved == "planar":
        h1, h2, _ = axes(up)
        translation = (f"t{'xyz'[h1]}", f"t{'xyz'[h2]}")
    scale = ("s",) if solved in ("similarity", "yaw-similarity") else ()
    return rotation + translation + scale


def _skew_columns(points: FloatArray) -> FloatArray:
    """(N, 3, 3): for each p, the matrix M with M @ omega = omega x p = -[p]x omega."""
    out = np.zeros((points.shape[0], 3, 3))
    px, py, pz = points[:, 0], points[:, 1], points[:, 2]
    out[:, 0, 1], out[:, 0, 2] = pz, -py
    out[:, 1, 0], out[:, 1, 2] = -pz, px
    out[:, 2, 0], out[:, 2, 1] = py, -px
    return out


def design(transform: Transform, points: FloatArray, model: str, up: str = "z") -> FloatArray:
    """(N, d, u) derivatives of ``T(points)`` with respect to the parameters (omega, t, s) of
    :func:`parameter_names`, at ``transform``. With ``points`` already centred and ``t`` read as the
    centred translation ``t_c``, the same formula is the centred design matrix."""
    n, d = points.shape
    solved = planar_equivalent(model, d, up)
    rotated = points @ transform.rotation.T  # R p
    s = transform.scale
    blocks: list[FloatArray] = []
    if solved != "translation":
        if d == 2:
            perp = np.column_stack([-rotated[:, 1], rotated[:, 0]])  # d(R(a) p)/da
            blocks.append(s * perp[:, :, None])
        elif solved in CONSTRAINED_MODELS:
            v = axes(up)[2]
            blocks.append(s * _skew_columns(rotated)[:, :, v : v + 1])
        else:
            blocks.append(s * _skew_columns(rotated))
    eye = np.broadcast_to(np.eye(d), (n, d, d))
    if solved == "planar":
        h1, h2, _ = axes(up)
        blocks.append(eye[:, :, [h1, h2]])
    else:
        blocks.append(eye)
    if solved in ("similarity", "yaw-similarity"):
        blocks.append(rotated[:, :, None])
    return np.concatenate(blocks, axis=2)


def affine_design(transform: Transform, dimension: int, model: str, up: str = "z") -> FloatArray:
    """(d+1, d, u): B_0 = A(0) and B_k = A(e_k) - A(0), so that ``design(p) = B_0 + sum_k p_k B_k``."""
    probe = np.vstack([np.zeros((1, dimension)), np.eye(dimension)])
    a = design(transform, probe, model, up)
    a[1:] -= a[0]
    return a


def cofactors(
    normal: FloatArray, transform: Transform, centre: FloatArray, names: tuple[str, ...]
) -> tuple[FloatArray, FloatArray]:
    """(Q of the centred parameters, Q of the document's parameters) from the normal matrix N = A^T P A:
    Q = N^-1 (a pseudo-inverse when N is singular), propagated by the centred-to-document Jacobian J as
    J Q J^T. Shared by the scalar-weight and the block-weight adjustments."""
    try:
        q_centred = np.linalg.inv(normal)
    except np.linalg.LinAlgError:
        q_centred = np.linalg.pinv(normal)
    q_centred = 0.5 * (q_centred + q_centred.T)  # symmetric up to rounding
    jac = _centred_to_document(transform, centre, names)
    return q_centred, jac @ q_centred @ jac.T


def _centred_to_document(transform: Transform, centre: FloatArray, names: tuple[str, ...]) -> FloatArray:
    """Jacobian of the document parameters (omega, t, s) w.r.t. the centred ones (omega, t_c, s),
    from ``t = t_c - s R c``: dt/domega_k = -s e_k x (R c), dt/dt_c = I, dt/ds = -R c."""
    u = len(names)
    jac = np.eye(u)
    t_cols = [i for i, name in enumerate(names) if name.startswith("t")]
    if not t_cols:
        return jac
    axis_of = {f"t{a}": k for k, a in enumerate("xyz")}
    rc = transform.rotation @ centre
    # derivatives of -s R c with respect to the rotation and scale columns
    d = centre.shape[0]
    for j, name in enumerate(names):
        if name.startswith("t"):
            continue
        if name == "s":
            deriv = rc
        elif d == 2:
            deriv = transform.scale * np.array([-rc[1], rc[0]])
        else:
            k = "xyz".index(name[1])
            e = np.zeros(3)
            e[k] = 1.0
            deriv = transform.scale * np.cross(e, rc)
        for i in t_cols:
            jac[i, j] = -deriv[axis_of[names[i]]]
    return jac


def adjust(
    transform: Transform,
    source: FloatArray,
    target: FloatArray,
    model: str,
    weights: FloatArray | None = None,
    up: str = "z",
    sigma_apriori: float | None = None,
    used: np.ndarray | None = None,
) -> Adjustment:
    """The Gauss-Markov quantities of ``transform`` (the least-squares fit of ``used`` pairs)."""
    n, d = source.shape
    if weights is None:  # unit weights: one shared read-only vector (core.geometry.moments.ones), never written
        w = ones(n)
        mask = np.ones(n, dtype=bool) if used is None else np.array(used, dtype=bool)
    else:
        w = np.asarray(weights, dtype=np.float64).copy()
        mask = w > 0 if used is None else (np.asarray(used, dtype=bool) & (w > 0))
    everything = bool(mask.all())
    if not everything:
        w = np.where(mask, w, 0.0)
    names = parameter_names(model, d, up)
    u = len(names)
    blocked = _blockable(source, target)
    buffer = populated((n, d)) if blocked else None  # p, then the residuals (core.statistics.passes)
    x = source if everything else source[mask]
    pw = w if everything else w[mask]
    unweighted = weights is None or bool(np.all(pw == 1.0))  # unit weights: pw is ones (w zeroed outside)
    # the squares' buffer holds running sums until the residual pass fills it (core.statistics.passes.row_sums)
    squares = populated(n) if buffer is not None and everything else None
    if x.shape[0] == 0:
        centre = np.zeros(d)
    elif unweighted:  # x.mean(axis=0), the same additions
        centre = row_sums(x, squares) / x.shape[0] if squares is not None else x.mean(axis=0)
    else:
        centre = (pw @ x) / pw.sum()
    # The design rows are affine in the (centred) point: A(p) = B_0 + sum_k p_k B_k. So the normal matrix
    # needs only the weighted moments of [1, p], and each redundancy number a quadratic form in [1, p]:
    # O(N d^2) work and memory, never the (N, d, u) design matrix itself (core.estimators.leverage, on demand).
    basis = affine_design(transform, d, model, up)  # (d+1, d, u)
    # p is formed in the residuals' buffer when every pair is used: the residuals overwrite it below
    p = rowwise(np.subtract, x, centre, out=buffer) if buffer is not None and everything else _shifted(x, centre)
    wp = p if unweighted else p * pw[:, None]
    moments = np.empty((d + 1, d + 1))  # sum w [1, p]^T [1, p]
    moments[0, 0] = pw.sum()
    moments[0, 1:] = moments[1:, 0] = row_sums(wp, squares) if squares is not None else wp.sum(axis=0)
    moments[1:, 1:] = wp.T @ p
    extent = column_reach(p) if p.shape[0] and p.flags.c_contiguous else reach(p)
    del p, wp
    if buffer is not None:
        residuals, squares = buffer, populated(n) if squares is None else squares
        residuals_and_squares(transform, source, target, residuals, squares)
    else:
        # target - T(source) as Transform.apply forms T(source), without its temporaries
        residuals = np.asarray(source, dtype=np.float64) @ (transform.scale * transform.rotation).T
        residuals += transform.translation
        np.subtract(target, residuals, out=residuals)
        squares = np.einsum("ij,ij->i", residuals, residuals)
    normal = np.einsum("mn,mji,njk->ik", moments, basis, basis)
    observations = int(mask.sum()) * d
    redundancy = observations - u
    q_centred, cofactor = cofactors(normal, transform, centre, names)
    # redundancy numbers r_j = 1 - p_j a_j Q a_j^T (diagonal of Q_vv P): quadratic forms in [1, p]
    forms = np.einsum("mji,ik,njk->jmn", basis, q_centred, basis)  # (d, d+1, d+1)
    leverage = Leverage(np.asarray(source, dtype=np.float64), mask, w, centre, forms, unweighted, extent)
    vtpv = float(w @ squares)
    sigma0 = math.sqrt(vtpv / redundancy) if redundancy > 0 else None
    return Adjustment(
        parameters=names,
        observations=observations,
        unknowns=u,
        redundancy=redundancy,
        vtpv=vtpv,
        sigma0=sigma0,
        sigma_apriori=sigma_apriori,
        cofactor=cofactor,
        residuals=residuals,
        used=mask,
        weights=w,
        leverage=leverage,
        squares=squares,
    )


def _blockable(source: FloatArray, target: FloatArray) -> bool:
    """The residuals can be formed block by block (core.statistics.passes) with the same bits: float64 with contiguous
    rows, C-ordered or the two sides of one C-ordered table of pairs (gemm forms each row alike)."""
    return row_strided(source) and row_strided(target)


@dataclass(frozen=True)
class GlobalTest:
    """The chi-square test of the variance factor: ``T = v^T P v / sigma^2 ~ chi2(r)`` under H0,
    rejected (one-sided, sigma too optimistic) when ``T > chi2_{1-alpha}(r)``."""

    statistic: float
    dof: int
    alpha: float
    critical: float
    variance_factor: float  # sigma0^2 / sigma^2
    passed: bool


def global_test(adjustment: Adjustment, sigma: float, alpha: float) -> GlobalTest | None:
    """None when there is no redundancy (nothing to test)."""
    from scipy.special import chdtri  # inverse survival function of chi2 (scipy.stats costs seconds to import)

    r = adjustment.redundancy
    if r <= 0:
        return None
    statistic = adjustment.vtpv / (sigma * sigma)
    critical = float(chdtri(r, alpha))
    return GlobalTest(statistic, r, alpha, critical, statistic / r, statistic <= critical)


def point_covariance(
    covariance: FloatArray, transform: Transform, points: FloatArray, model: str, up: str = "z"
) -> FloatArray:
    """(N, d, d) covariance of ``T(points)`` from the parameters' covariance (document parameters)."""
    a = design(transform, points, model, up)
    return np.einsum("ndi,ij,nej->nde", a, covariance, a)
