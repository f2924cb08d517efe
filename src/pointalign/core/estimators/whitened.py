"""The Gauss-Markov adjustment with a full weight matrix per pair: per-axis sigmas or a 3x3 covariance of the
target coordinates (core.estimators.uncertainty holds the one-weight-per-pair case, which this reduces to).

Pair i has the covariance ``C_i`` of its target coordinates (the source held fixed) and the weight matrix
``P_i = sigma_u^2 C_i^-1`` (sigma_u the a-priori sigma of unit weight, so that sigma0 stays in data units).
With the Cholesky factor ``P_i = L_i L_i^T`` the residuals and design rows of pair i are whitened,
``v~_i = L_i^T v_i``, ``A~_i = L_i^T A_i``, and the model is ordinary least squares in them (Koch 1999, 3.2;
Niemeier 2008, 4.3): ``v^T P v = sum |v~_i|^2``, ``Q_xx = (sum A~_i^T A~_i)^-1``.

The rotation no longer has a closed form: Gauss-Newton from the closed-form fit with scalar weights, on the
same small-angle parameters as the covariance (``R' = exp([omega]x) R``), until the step is at rounding.

Baarda's w-test of coordinate j of pair i uses that coordinate's own variance (Baarda 1968; Teunissen 2000):
``w_ij = (P_i v_i)_j / (sigma sqrt((P_i Q_vv,i P_i)_jj))`` with ``Q_vv,i = P_i^-1 - A_i Q_xx A_i^T``; the
redundancy number reported is ``r_ij = (P Q_vv P)_jj / P_jj`` in [0, 1] (equal to ``(Q_vv P)_jj`` when the
components are uncorrelated, so that the MDB is ``sigma sqrt(lambda0 / (P_jj r_ij))`` as before).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...errors import NotConvergedError
from ..geometry.transform import FloatArray, Transform
from .closed_form import estimate
from .constrained import axes, planar_equivalent
from .uncertainty import Adjustment, cofactors, design, parameter_names

_MAX_STEPS = 50
# A step below this (radians, and relative to the network's size for lengths) is rounding: converged.
_STEP = 1e-13
_ROUNDING = 64 * np.finfo(float).eps


def weight_blocks(covariances: FloatArray, unit: float) -> FloatArray:
    """(N, d, d) weight matrices ``P_i = unit^2 C_i^-1`` (symmetrised)."""
    p = np.linalg.inv(covariances) * (unit * unit)
    return 0.5 * (p + np.transpose(p, (0, 2, 1)))


def scalar_weights(blocks: FloatArray) -> FloatArray:
    """One weight per pair for the closed-form start and RANSAC: the mean of P_i's diagonal."""
    return np.einsum("nii->n", blocks) / blocks.shape[1]


def _rotate(transform: Transform, step: FloatArray, names: tuple[str, ...], up: str) -> FloatArray:
    """The rotation exp([omega]x) R (or R(a) R in 2-D) for the rotation entries of ``step``."""
    d = transform.dimension
    rotation = transform.rotation
    if names[0].startswith("t"):
        return rotation
    if d == 2:
        c, s = math.cos(step[0]), math.sin(step[0])
        return np.array([[c, -s], [s, c]]) @ rotation
    omega = np.zeros(3)
    if names[0] == "rx":
        omega[:] = step[:3]
    else:
        omega[axes(up)[2]] = step[0]
    angle = float(np.linalg.norm(omega))
    if angle == 0.0:
        return rotation
    k = omega / angle
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    exp = np.eye(3) + math.sin(angle) * skew + (1.0 - math.cos(angle)) * (skew @ skew)  # Rodrigues
    return exp @ rotation


def _stepped(centred: Transform, step: FloatArray, names: tuple[str, ...], up: str) -> Transform:
    """The centred transform after one Gauss-Newton step on (omega, t_c, s)."""
    d = centred.dimension
    translation = centred.translation.copy()
    for k, name in enumerate(names):
        if name.startswith("t"):
            translation["xyz".index(name[1])] += step[k]
    scale = centred.scale + (step[names.index("s")] if "s" in names else 0.0)
    rotation = _rotate(centred, step, names, up)
    if d == 3:  # re-orthonormalise: the step is exact only to rounding
        u, _, vh = np.linalg.svd(rotation)
        rotation = u @ vh
    return Transform(rotation, translation, scale)


def _centred(transform: Transform, centre: FloatArray) -> Transform:
    """The same map for points given relative to ``centre``: t_c = t + s R c."""
    shift = transform.scale * transform.rotation @ centre
    return Transform(transform.rotation, transform.translation + shift, transform.scale)


def _whitened_system(
    centred: Transform, points: FloatArray, target: FloatArray, factors: FloatArray, model: str, up: str
) -> tuple[FloatArray, FloatArray]:
    """(A~, v~): design rows and residuals of the used pairs, whitened by ``factors`` (L_i^T)."""
    a = design(centred, points, model, up)  # (M, d, u) at the centred points
    v = target - centred.apply(points)
    return np.einsum("nij,nju->niu", factors, a), np.einsum("nij,nj->ni", factors, v)


def fit_generalised(
    source: FloatArray,
    target: FloatArray,
    model: str,
    blocks: FloatArray,
    up: str = "z",
    used: np.ndarray | None = None,
    start: Transform | None = None,
    method: str = "svd",
) -> Transform:
    """The least-squares fit minimising ``sum v_i^T P_i v_i`` over the ``used`` pairs (Gauss-Newton)."""
    mask = np.ones(source.shape[0], dtype=bool) if used is None else np.asarray(used, dtype=bool)
    x, y, p = source[mask], target[mask], blocks[mask]
    d = x.shape[1]
    if start is None:
        start = estimate(x, y, model, scalar_weights(p), method, up).transform
    names = parameter_names(model, d, up)
    centre = x.mean(axis=0)
    points = x - centre
    size = max(float(np.abs(points).max()), 1e-300)
    # the target's rounding (ECEF: 1e-9 m at 6e6 m) moves the step by about eps |y| / size: converged there too
    tolerance = max(_STEP, _ROUNDING * float(np.abs(y).max()) / size)
    factors = np.transpose(np.linalg.cholesky(p), (0, 2, 1))  # L_i^T
    centred = _centred(start, centre)
    for _ in range(_MAX_STEPS):
        a, v = _whitened_system(centred, points, y, factors, model, up)
        a2 = a.reshape(-1, a.shape[2])
        step = np.linalg.lstsq(a2, v.reshape(-1), rcond=None)[0]
        centred = _stepped(centred, step, names, up)
        rotation_step = max((abs(step[k]) for k, n in enumerate(names) if n.startswith("r")), default=0.0)
        length_step = max((abs(step[k]) for k, n in enumerate(names) if n.startswith("t")), default=0.0) / size
        scale_step = abs(step[names.index("s")]) if "s" in names else 0.0
        if max(rotation_step, length_step, scale_step) <= tolerance:
            break
    else:
        raise NotConvergedError(
            f"the adjustment with per-pair covariances did not converge in {_MAX_STEPS} Gauss-Newton steps"
        )
    s, r = centred.scale, centred.rotation
    translation = centred.translation - s * r @ centre
    if planar_equivalent(model, d, up) == "planar":
        translation[axes(up)[2]] = 0.0  # held at 0 by the model: exactly, not to rounding
    return Transform(r, translation, s)


@dataclass(frozen=True)
class BlockLeverage:
    """The redundancy numbers of a block-weighted adjustment (computed for every pair at once)."""

    numbers_all: FloatArray  # (N, d), NaN for unused pairs
    unweighted: bool = False

    def numbers(self, rows: np.ndarray | None = None) -> FloatArray:
        return self.numbers_all.copy() if rows is None else self.numbers_all[np.asarray(rows, dtype=np.int64)]

    def smallest_number(self) -> float:
        values = self.numbers_all[np.isfinite(self.numbers_all)]
        return float(values.min()) if values.size else 1.0


def adjust_blocks(
    transform: Transform,
    source: FloatArray,
    target: FloatArray,
    model: str,
    blocks: FloatArray,
    up: str = "z",
    sigma_apriori: float | None = None,
    used: np.ndarray | None = None,
) -> Adjustment:
    """The Gauss-Markov quantities of ``transform`` (the fit_generalised of the ``used`` pairs)."""
    n, d = source.shape
    mask = np.ones(n, dtype=bool) if used is None else np.asarray(used, dtype=bool).copy()
    names = parameter_names(model, d, up)
    x = source[mask]
    centre = x.mean(axis=0) if x.shape[0] else np.zeros(d)
    centred = _centred(transform, centre)
    points = np.asarray(source, dtype=np.float64) - centre
    residuals = np.ascontiguousarray(target - transform.apply(source))
    squares = np.einsum("ij,ij->i", residuals, residuals)
    a = design(centred, points, model, up)  # (N, d, u)
    pa = np.einsum("nij,nju->niu", blocks, a)  # P_i A_i
    normal = np.einsum("niu,niv->uv", a[mask], pa[mask])
    q_centred, cofactor = cofactors(normal, transform, centre, names)
    # diag(P Q_vv P)_i = diag(P_i) - diag(P_i A_i Q A_i^T P_i): the variance of each coordinate's w-test
    diagonal = np.einsum("nii->ni", blocks)
    tested = diagonal - np.einsum("niu,uv,niv->ni", pa, q_centred, pa)
    numbers = np.clip(tested / diagonal, 0.0, 1.0)
    numbers[~mask] = np.nan
    pv = np.einsum("nij,nj->ni", blocks, residuals)
    vtpv = float(np.einsum("ni,ni->", residuals[mask], pv[mask]))
    observations = int(mask.sum()) * d
    redundancy = observations - len(names)
    weights = np.where(mask, scalar_weights(blocks), 0.0)
    return Adjustment(
        parameters=names,
        observations=observations,
        unknowns=len(names),
        redundancy=redundancy,
        vtpv=vtpv,
        sigma0=math.sqrt(vtpv / redundancy) if redundancy > 0 else None,
        sigma_apriori=sigma_apriori,
        cofactor=cofactor,
        residuals=residuals,
        used=mask,
        weights=weights,
        leverage=BlockLeverage(numbers),  # type: ignore[arg-type]
        squares=squares,
        information=np.where(mask[:, None, None], blocks, 0.0),
    )
