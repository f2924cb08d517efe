"""Generated trajectories for the tests: a smooth ground truth and estimates with known faults."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pointalign.samples.trajectories import _quaternions

_quat_from_yaw_pitch_roll = _quaternions  # the sample generator's (w, x, y, z) from yaw, pitch, roll


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=1,
    )


def _rot(q: np.ndarray) -> np.ndarray:
    w, x, y, z = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1),
        ],
        axis=1,
    )


def ground_truth(n: int = 600, rate: float = 30.0, start: float = 1_311_868_000.0, seed: int = 1):
    """(stamps, positions, quaternions wxyz): a loop with height and attitude changes."""
    rng = np.random.default_rng(seed)
    t = start + np.arange(n) / rate
    s = np.linspace(0, 2 * np.pi, n)
    positions = np.stack([3 * np.cos(s), 2 * np.sin(s), 0.3 * np.sin(3 * s)], axis=1)
    yaw = s + np.pi / 2
    pitch = 0.1 * np.sin(2 * s) + 0.01 * rng.normal(size=n)
    roll = 0.05 * np.cos(5 * s)
    return t, positions, _quat_from_yaw_pitch_roll(yaw, pitch, roll)


def estimate_from(
    stamps: np.ndarray,
    positions: np.ndarray,
    quats: np.ndarray,
    *,
    noise: float = 0.0,
    drift: float = 0.0,
    scale: float = 1.0,
    clock: float = 0.0,
    keep: np.ndarray | None = None,
    seed: int = 2,
):
    """An estimate in its own frame: a rigid motion (and ``scale``) away, with noise and drift added,
    stamps shifted by ``clock`` (the estimate's clock runs ``clock`` seconds behind) and poses missing."""
    rng = np.random.default_rng(seed)
    angle = 0.7
    qa = np.array([[np.cos(angle / 2), 0.3 * np.sin(angle / 2), 0.2 * np.sin(angle / 2), 0.93 * np.sin(angle / 2)]])
    qa /= np.linalg.norm(qa)
    ra = _rot(qa)[0]
    t0 = np.array([4.0, -1.0, 0.5])
    drifted = positions + drift * np.cumsum(np.ones_like(positions) * [1.0, 0.5, -0.2], axis=0) / positions.shape[0]
    noisy = drifted + noise * rng.normal(size=positions.shape)
    est_pos = scale * noisy @ ra.T + t0
    wobble = _quat_from_yaw_pitch_roll(*(noise * rng.normal(size=(3, positions.shape[0]))))
    est_q = _quat_mul(np.repeat(qa, positions.shape[0], axis=0), _quat_mul(quats, wobble))
    est_t = stamps - clock + 0.002 * rng.uniform(-1, 1, size=stamps.shape)
    if keep is not None:
        est_t, est_pos, est_q = est_t[keep], est_pos[keep], est_q[keep]
    return est_t, est_pos, est_q


def write_tum(path: Path, stamps: np.ndarray, positions: np.ndarray, quats: np.ndarray) -> Path:
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    for t, p, q in zip(stamps, positions, quats, strict=True):
        lines.append(" ".join(repr(float(v)) for v in (t, *p, q[1], q[2], q[3], q[0])))
    path.write_text("\n".join(lines) + "\n")
    return path


def write_kitti(path: Path, positions: np.ndarray, quats: np.ndarray) -> Path:
    rot = _rot(quats)
    rows = np.concatenate([rot, positions[:, :, None]], axis=2).reshape(-1, 12)
    path.write_text("\n".join(" ".join(repr(float(v)) for v in row) for row in rows) + "\n")
    return path


def write_euroc(path: Path, stamps: np.ndarray, positions: np.ndarray, quats: np.ndarray, extra: bool = True) -> Path:
    header = "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []"
    if extra:
        header += ",v_RS_R_x [m s^-1],v_RS_R_y [m s^-1],v_RS_R_z [m s^-1],b_w_RS_S_x [rad s^-1]"
    lines = [header]
    ns = np.round(stamps * 1e9).astype(np.int64)
    velocity = np.gradient(positions, axis=0) * 30.0
    for k in range(stamps.shape[0]):
        cells = [str(int(ns[k])), *(repr(float(v)) for v in positions[k]), *(repr(float(v)) for v in quats[k])]
        if extra:
            cells += [repr(float(v)) for v in velocity[k]] + ["0.001"]
        lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n")
    return path
