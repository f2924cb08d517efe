"""Arun, Huang & Blostein (1987), Table I, reproduced: points uniform in a 6x6x6 cube centred at (0, 0, 0),
rotation of 75 degrees about (0.6, 0.7, 0.39), translation (80, 60, 70), Gaussian noise sigma = 0.5 on the target.
Prints time and accuracy of the SVD and quaternion methods here next to the paper's VAX 11/780 times, and the
paper's iterative column (an iterative method pointalign does not implement: printed for comparison only).
"""

from __future__ import annotations

import math

import numpy as np
from common import median_time

import pointalign
from pointalign.core.geometry.transform import Transform, rotation_difference_deg

# Arun et al. (1987) Table I: milliseconds on a VAX 11/780 for the SVD method, the quaternion method
# (Faugeras & Hebert) and the iterative method, with the iterative method's number of iterations, as quoted in
# issue #10 from the paper: N -> (SVD, quaternion, iterative, iterations).
PAPER_VAX_MS = {
    3: (54.6, 26.6, 126.8, 25),
    7: (41.6, 32.4, 108.2, 12),
    11: (37.0, 41.0, 105.2, 8),
    16: (39.4, 45.6, 94.2, 5),
    20: (40.4, 45.2, 135.0, 6),
    30: (44.2, 48.3, 111.0, 6),
}
CUBE_HALF_SIDE = 3.0  # the paper's cube is 6 x 6 x 6, centred at the origin
TRIALS = 200


def cube_points(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` points uniform in the paper's cube: 6 x 6 x 6, centred at the origin."""
    return rng.uniform(-CUBE_HALF_SIDE, CUBE_HALF_SIDE, (n, 3))


def truth() -> Transform:
    axis = np.array([0.6, 0.7, 0.39])
    axis /= np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    angle = math.radians(75.0)
    rotation = np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k
    return Transform(rotation, np.array([80.0, 60.0, 70.0]))


def main() -> None:
    true = truth()
    rng = np.random.default_rng(1987)
    print("\n== Arun et al. (1987) Table I setting: 6x6x6 cube centred at 0, 75 deg about (0.6, 0.7, 0.39), sigma 0.5")
    print(f"   {TRIALS} random point sets per N; times are medians of one fit; errors are medians over the sets")
    header = f"  {'N':>3} | {'svd ms':>8} {'quat ms':>8} | "
    header += f"{'VAX svd':>8} {'VAX quat':>8} {'VAX iter':>8} {'(its)':>5} | "
    header += f"{'rot err deg':>11} {'trans err':>9} | {'max |svd-quat|':>14}"
    print(header)
    for n, (vax_svd, vax_quat, vax_iterative, iterations) in PAPER_VAX_MS.items():
        rot_errors, trans_errors, disagreement = [], [], 0.0
        sets = []
        for _ in range(TRIALS):
            source = cube_points(rng, n)
            target = true.apply(source) + rng.normal(0, 0.5, (n, 3))
            sets.append((source, target))
            a = pointalign.fit(source, target, method="svd")
            b = pointalign.fit(source, target, method="quaternion")
            disagreement = max(disagreement, float(np.abs(a.matrix - b.matrix).max()))
            rot_errors.append(rotation_difference_deg(a, true))
            trans_errors.append(float(np.linalg.norm(a.translation - true.translation)))
        source, target = sets[0]
        t_svd = median_time(lambda s=source, t=target: pointalign.fit(s, t, method="svd"), repeat=101)
        t_quat = median_time(lambda s=source, t=target: pointalign.fit(s, t, method="quaternion"), repeat=101)
        print(
            f"  {n:>3} | {t_svd * 1e3:8.3f} {t_quat * 1e3:8.3f} | {vax_svd:8.1f} {vax_quat:8.1f} "
            f"{vax_iterative:8.1f} {f'({iterations})':>5} | "
            f"{np.median(rot_errors):11.3f} {np.median(trans_errors):9.3f} | {disagreement:14.1e}"
        )


if __name__ == "__main__":
    main()
