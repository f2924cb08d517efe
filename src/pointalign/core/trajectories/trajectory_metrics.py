"""Trajectory error metrics with evo's definitions (evo.core.metrics), vectorised over poses.

APE (absolute pose error; Kümmerle et al. 2009, evo's ``ape_base``): E_i = P_i⁻¹ Q_i for the estimated pose
P_i and the reference pose Q_i, after alignment. RPE (relative pose error; Sturm et al. 2012, the TUM RGB-D
benchmark, evo's ``rpe_base``): E_ij = (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j) over pairs (i, j) a delta apart.
Parts (evo's PoseRelation): ``translation`` |t(E)| (APE: |p_i − q_i|), ``rotation`` the angle of R(E) in
degrees (evo's angle_deg), ``rotation-chordal`` |R(E) − I|_F (evo's rot_part), ``full`` |E − I|_F.
Statistics (evo's PE.get_statistic): rmse √mean(e²), mean, median, std (population), min, max, sse Σe²;
p95 (numpy's linear percentile) is pointalign's addition for the --max-p95 gate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry.transform import FloatArray

APE_PARTS = ("translation", "rotation", "rotation-chordal", "full")
UNITS = {"translation": "m", "rotation": "deg", "rotation-chordal": "", "full": ""}
RPE_UNITS = ("frames", "m")


@dataclass(frozen=True)
class ErrorStats:
    """evo's statistics of one error array; every field None over no errors."""

    count: int
    rmse: float | None
    mean: float | None
    median: float | None
    std: float | None
    min: float | None
    max: float | None
    sse: float | None
    p95: float | None

    def to_dict(self) -> dict[str, float | int | None]:
        return {
            "count": self.count,
            "rmse": self.rmse,
            "mean": self.mean,
            "median": self.median,
            "std": self.std,
            "min": self.min,
            "max": self.max,
            "sse": self.sse,
            "p95": self.p95,
        }


def error_stats(errors: FloatArray) -> ErrorStats:
    e = np.asarray(errors, dtype=np.float64)
    if e.size == 0:
        return ErrorStats(0, None, None, None, None, None, None, None, None)
    squared = np.power(e, 2)
    return ErrorStats(
        count=int(e.size),
        rmse=math.sqrt(float(np.mean(squared))),
        mean=float(np.mean(e)),
        median=float(np.median(e)),
        std=float(np.std(e)),
        min=float(np.min(e)),
        max=float(np.max(e)),
        sse=float(np.sum(squared)),
        p95=float(np.percentile(e, 95.0)),
    )


def rotation_angles_deg(rotations: FloatArray) -> FloatArray:
    """Angles of (N, 3, 3) rotations as evo's so3_log_angle computes them (|rotvec| of scipy's
    Rotation.from_matrix), without importing scipy.spatial (0.6 s): a matrix whose Gram matrix is not
    within scipy's isclose (atol 1e-12, rtol 1e-5) of I is replaced by its polar factor U Vᵀ, then the
    quaternion comes from Markley's (2008) branch on the largest of the diagonal and the trace."""
    m = np.array(rotations, dtype=np.float64).reshape(-1, 3, 3)
    if m.shape[0] == 0:
        return np.zeros(0)
    gram = m @ np.transpose(m, (0, 2, 1))
    eye = np.eye(3)
    orthogonal = np.all(np.abs(gram - eye) <= 1e-12 + 1e-5 * eye, axis=(1, 2))
    if not orthogonal.all():
        u, _, vh = np.linalg.svd(m[~orthogonal])
        m[~orthogonal] = u @ vh
    trace = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    decision = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2], trace], axis=1)
    choice = np.argmax(decision, axis=1)
    quat = np.empty((m.shape[0], 4))  # x, y, z, w
    rows = np.arange(m.shape[0])
    on_trace = choice == 3
    t = rows[on_trace]
    quat[t, 0] = m[t, 2, 1] - m[t, 1, 2]
    quat[t, 1] = m[t, 0, 2] - m[t, 2, 0]
    quat[t, 2] = m[t, 1, 0] - m[t, 0, 1]
    quat[t, 3] = 1.0 + trace[t]
    for i in range(3):
        sel = rows[choice == i]
        j, k = (i + 1) % 3, (i + 2) % 3
        quat[sel, i] = 1.0 - trace[sel] + 2.0 * m[sel, i, i]
        quat[sel, j] = m[sel, j, i] + m[sel, i, j]
        quat[sel, k] = m[sel, k, i] + m[sel, i, k]
        quat[sel, 3] = m[sel, k, j] - m[sel, j, k]
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    angle = 2.0 * np.arctan2(np.linalg.norm(quat[:, :3], axis=1), np.abs(quat[:, 3]))
    return np.rad2deg(angle)


def _error_of_part(rotation_error: FloatArray, translation_error: FloatArray, part: str) -> FloatArray:
    if part == "translation":
        return np.linalg.norm(translation_error, axis=1)
    if part == "rotation":
        return rotation_angles_deg(rotation_error)
    if part == "rotation-chordal":
        return np.linalg.norm((rotation_error - np.eye(3)).reshape(-1, 9), axis=1)
    if part == "full":
        r = (rotation_error - np.eye(3)).reshape(-1, 9)
        return np.sqrt(np.einsum("ij,ij->i", r, r) + np.einsum("ij,ij->i", translation_error, translation_error))
    raise ValueError(f"unknown pose error part {part!r}: expected one of {', '.join(APE_PARTS)}")


def relative_poses(
    rot_a: FloatArray, pos_a: FloatArray, rot_b: FloatArray, pos_b: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """A_i⁻¹ B_i for SE(3) poses given as rotations (N, 3, 3) and positions (N, 3): (rotations, translations)."""
    a_t = np.transpose(rot_a, (0, 2, 1))
    rotation = a_t @ rot_b
    translation = (a_t @ (pos_b - pos_a)[:, :, None])[:, :, 0]
    return rotation, translation


def ape_errors(
    ref_rot: FloatArray, ref_pos: FloatArray, est_rot: FloatArray, est_pos: FloatArray, part: str = "translation"
) -> FloatArray:
    """Per-pose APE of ``part`` (evo's APE.process_data): E_i = P_i⁻¹ Q_i (translation part: |p_i − q_i|)."""
    if part == "translation":
        return np.linalg.norm(est_pos - ref_pos, axis=1)
    rotation, translation = relative_poses(est_rot, est_pos, ref_rot, ref_pos)
    return _error_of_part(rotation, translation, part)


def rpe_pairs(est_pos: FloatArray, delta: float, unit: str) -> np.ndarray:
    """(K, 2) index pairs, evo's ``id_pairs_from_delta`` on the estimate's poses (consecutive pairs):
    ``frames``: 0, δ, 2δ, …; ``m``: the next pose once the path travelled since the last reaches δ."""
    n = est_pos.shape[0]
    if unit == "frames":
        step = int(delta)
        ids = np.arange(0, n, step, dtype=np.int64)
        return np.stack([ids[:-1], ids[1:]], axis=1) if ids.size > 1 else np.zeros((0, 2), dtype=np.int64)
    if unit != "m":
        raise ValueError(f"unknown RPE unit {unit!r}: expected frames or m")
    segments = np.linalg.norm(np.diff(est_pos, axis=0), axis=1).tolist()
    kept = [0]
    travelled = 0.0
    for i, length in enumerate(segments, start=1):  # evo's filter_pairs_by_path: a sum that restarts
        travelled += length
        if travelled >= delta:
            kept.append(i)
            travelled = 0.0
    a = np.asarray(kept, dtype=np.int64)
    return np.stack([a[:-1], a[1:]], axis=1) if a.size > 1 else np.zeros((0, 2), dtype=np.int64)


def rpe_errors(
    ref_rot: FloatArray,
    ref_pos: FloatArray,
    est_rot: FloatArray,
    est_pos: FloatArray,
    pairs: np.ndarray,
    part: str = "translation",
) -> FloatArray:
    """Per-pair RPE of ``part`` (evo's RPE.process_data): E = (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j)."""
    return rpe_part_errors(ref_rot, ref_pos, est_rot, est_pos, pairs, (part,))[part]


def rpe_part_errors(
    ref_rot: FloatArray,
    ref_pos: FloatArray,
    est_rot: FloatArray,
    est_pos: FloatArray,
    pairs: np.ndarray,
    parts: tuple[str, ...] = ("translation", "rotation"),
) -> dict[str, FloatArray]:
    """Per-pair RPE of several parts from one computation of the relative error poses."""
    i, j = pairs[:, 0], pairs[:, 1]
    q_rot, q_pos = relative_poses(ref_rot[i], ref_pos[i], ref_rot[j], ref_pos[j])
    p_rot, p_pos = relative_poses(est_rot[i], est_pos[i], est_rot[j], est_pos[j])
    rotation, translation = relative_poses(q_rot, q_pos, p_rot, p_pos)
    return {part: _error_of_part(rotation, translation, part) for part in parts}
