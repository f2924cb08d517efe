"""The bundled trajectory pair (TUM): a ground truth at 100 Hz and an odometry estimate at 30 Hz, in its own frame.

Deterministic (its own seed, so the other sample files do not change): the estimate is the ground truth seen
from another frame (a 40° rotation and an offset), with 1 cm noise, a slow drift, stamps jittered by up to
2 ms and a gap of 1 s where tracking was lost: ``pointalign align`` matches 270 of its 300 poses.
"""

from __future__ import annotations

import os

import numpy as np

SEED = 20240914
FILES = ("trajectory_groundtruth.txt", "trajectory_estimate.txt")


def _quaternions(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    cy, sy, cp, sp = np.cos(yaw / 2), np.sin(yaw / 2), np.cos(pitch / 2), np.sin(pitch / 2)
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=1,
    )  # w, x, y, z


def _path(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = 2 * np.pi * (times - times[0]) / 10.0
    positions = np.stack([2.0 * np.sin(s), 1.2 * np.sin(2 * s), 0.15 * np.sin(3 * s) + 1.0], axis=1)
    velocity = np.stack([2.0 * np.cos(s), 2.4 * np.cos(2 * s), 0.45 * np.cos(3 * s)], axis=1)
    yaw = np.arctan2(velocity[:, 1], velocity[:, 0])
    return positions, _quaternions(yaw, 0.05 * np.sin(s), 0.03 * np.cos(2 * s))


def _tum(stamps: np.ndarray, positions: np.ndarray, quaternions: np.ndarray) -> bytes:
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    for t, p, q in zip(stamps, positions, quaternions, strict=True):
        q = q / np.linalg.norm(q)
        lines.append(f"{t:.6f} " + " ".join(f"{v:.9f}" for v in (*p, q[1], q[2], q[3], q[0])))
    return ("\n".join(lines) + "\n").encode()


def trajectory_pair() -> tuple[bytes, bytes]:
    rng = np.random.default_rng(SEED)
    start = 1_700_000_000.0
    gt_t = start + np.arange(1000) / 100.0
    gt_p, gt_q = _path(gt_t)
    est_t = start + np.arange(300) / 30.0 + rng.uniform(-0.002, 0.002, 300)
    true_p, true_q = _path(est_t)
    angle = np.deg2rad(40.0)
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0.0], [np.sin(angle), np.cos(angle), 0.0], [0.0, 0.0, 1.0]])
    q_frame = np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])
    drift = np.linspace(0.0, 1.0, 300)[:, None] * np.array([0.04, -0.03, 0.01])
    seen = (true_p + drift + rng.normal(0, 0.01, true_p.shape)) @ rotation.T + np.array([0.5, -0.2, -1.0])
    w1, _x1, _y1, z1 = q_frame
    w2, x2, y2, z2 = true_q.T
    est_q = np.stack(
        [w1 * w2 - z1 * z2, w1 * x2 - z1 * y2, w1 * y2 + z1 * x2, w1 * z2 + z1 * w2], axis=1
    )  # q_frame ⊗ q (q_frame about z only)
    keep = np.ones(300, dtype=bool)
    keep[150:180] = False  # tracking lost for one second
    return _tum(gt_t, gt_p, gt_q), _tum(est_t[keep], seen[keep], est_q[keep])


def write_sample_trajectories(folder: str) -> list[str]:
    groundtruth, estimate = trajectory_pair()
    written = []
    for name, data in zip(FILES, (groundtruth, estimate), strict=True):
        path = os.path.join(folder, name)
        with open(path, "wb") as handle:
            handle.write(data)
        written.append(path)
    return written
