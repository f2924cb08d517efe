"""``pointalign align EST GT`` on a 100k-pose TUM pair, whole process, against evo's ``evo_ape`` on the same files
(``evo_ape tum GT EST -a``: timestamp association, SE(3) Umeyama alignment, APE of the translation part).
Both print the same APE statistics; the ratio is pointalign's time over evo's (target: below 1).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np
from common import REPO, median_time, report


def write_pair(folder: str, n: int) -> tuple[str, str]:
    rng = np.random.default_rng(7)
    stamps = 1_600_000_000.0 + np.arange(n) / 100.0
    s = np.linspace(0, 40 * np.pi, n)
    positions = np.stack([30 * np.cos(s / 7), 20 * np.sin(s / 5), np.sin(s)], axis=1)
    half = s / 2
    quats = np.stack([np.cos(half), 0.1 * np.sin(half), 0.2 * np.sin(half), np.sin(half)], axis=1)
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)

    def write(path: str, t: np.ndarray, p: np.ndarray, q: np.ndarray) -> None:
        table = np.column_stack([t, p, q[:, 1], q[:, 2], q[:, 3], q[:, 0]])
        np.savetxt(path, table, fmt=["%.6f"] + ["%.9f"] * 7, delimiter=" ")

    angle = 0.4
    r = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    est_p = (positions + rng.normal(0, 0.02, positions.shape)) @ r.T + [3.0, -1.0, 0.5]
    est_t = stamps + rng.uniform(-0.003, 0.003, n)
    gt, est = os.path.join(folder, "gt.txt"), os.path.join(folder, "est.txt")
    write(gt, stamps, positions, quats)
    write(est, est_t, est_p, quats)
    return est, gt


def _process(args: list[str], env: dict[str, str]) -> None:
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)


def main(n: int = 100_000, repeat: int = 5) -> dict[str, float]:
    evo_ape = shutil.which("evo_ape") or os.path.join(os.path.dirname(sys.executable), "evo_ape")
    env = dict(os.environ, PYTHONPATH=str(REPO / "src"))
    with tempfile.TemporaryDirectory() as folder:
        est, gt = write_pair(folder, n)
        ours = [sys.executable, "-m", "pointalign", "align", est, gt, "-q"]
        theirs = [evo_ape, "tum", gt, est, "-a"]
        t_ours = median_time(lambda: _process(ours, env), repeat=repeat)
        t_evo = median_time(lambda: _process(theirs, env), repeat=repeat)
        check = subprocess.run([*ours[:-1], "--json", "-q"], capture_output=True, text=True, env=env, check=True)
        import json

        rmse = json.loads(check.stdout)["trajectory"]["ape"]["rmse"]
        evo_out = subprocess.run(theirs, capture_output=True, text=True, env=env, check=True).stdout
        evo_rmse = next(line.split()[-1] for line in evo_out.splitlines() if line.strip().startswith("rmse"))
    report(
        f"trajectory APE on a {n:,}-pose TUM pair, whole process (medians of {repeat})",
        [
            ("pointalign align EST GT -q", f"{t_ours:6.3f} s   (rmse {rmse:.6f})"),
            ("evo_ape tum GT EST -a", f"{t_evo:6.3f} s   (rmse {evo_rmse})"),
            ("ratio pointalign / evo (target < 1)", f"{t_ours / t_evo:6.3f}"),
        ],
    )
    return {"pointalign_over_evo_ape": t_ours / t_evo}


if __name__ == "__main__":
    main()
