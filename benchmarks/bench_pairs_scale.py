"""Matched pairs at scale: 1M and 10M pairs as ``.npy`` and as CSV, ``pointalign align PAIRS -q`` as a whole
process against a Python process that reads the same file and makes one closed-form fit:

- ``.npy``: ``np.load`` + the Kabsch/Umeyama fit in numpy (centroids, cross-covariance, SVD), matrix printed;
- CSV: ``polars.read_csv`` (+ ``to_numpy``) + the same fit.

Issue targets (#12, #26): within 1.3x of the first and 1.5x of the second (medians, same run). Each process runs
one at a time, from a fresh wrapper (wall, CPU = user + system, peak resident memory); the rotations found are
compared. pointalign does more than the peers: the per-pair residuals and their statistics, the conditioning,
the survey block (sigma0, covariance, redundancy, the worst pairs), the input's SHA-256. pointalign and the peer
take turns (A B A B ...).
``python benchmarks/bench_pairs_scale.py [--sizes 1000000,10000000] [--repeat 3] [--folder DIR]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
from bench_scale import measure
from common import pointalign_command, report

_FIT = """
def fit(x, y):
    cx, cy = x.mean(axis=0), y.mean(axis=0)
    h = (x - cx).T @ (y - cy)
    u, s, vh = np.linalg.svd(h)
    d = np.eye(3)
    d[2, 2] = np.sign(np.linalg.det(vh.T @ u.T))
    r = vh.T @ d @ u.T
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, cy - r @ cx
    np.savetxt(sys.stdout, m)
"""
NUMPY = "import sys, numpy as np\n" + _FIT + "a = np.load(sys.argv[1])\nfit(a[:, :3], a[:, 3:6])\n"
POLARS = "import sys, numpy as np, polars as pl\n" + _FIT
POLARS += "a = pl.read_csv(sys.argv[1]).to_numpy()\nfit(a[:, :3], a[:, 3:6])\n"


def write_pairs(folder: Path, count: int) -> tuple[Path, Path]:
    """``count`` pairs (uniform in a 500 m box, turned 30 degrees and moved, 5 mm noise) as .npy and CSV
    (six decimals, a header), written once per folder."""
    npy, csv = folder / f"pairs_{count}.npy", folder / f"pairs_{count}.csv"
    if npy.exists() and csv.exists():
        return npy, csv
    import polars as pl

    rng = np.random.default_rng(count)
    source = rng.uniform(0, 500, (count, 3))
    a = np.radians(30.0)
    rotation = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    target = source @ rotation.T + np.array([100.0, -50.0, 20.0]) + rng.normal(0, 0.005, (count, 3))
    pairs = np.hstack([source, target])
    del source, target
    np.save(npy, pairs)
    pl.DataFrame(pairs, schema=["sx", "sy", "sz", "tx", "ty", "tz"]).write_csv(csv, float_precision=6)
    return npy, csv


def _median(samples: list[tuple[float, float, float]]) -> tuple[float, float, float]:
    return tuple(float(np.median([s[i] for s in samples])) for i in range(3))  # type: ignore[return-value]


def _matrix(stdout: str) -> np.ndarray:
    return np.array([[float(v) for v in line.split()] for line in stdout.strip().splitlines()[-4:]])


def run(commands: list[list[str]], repeat: int) -> list[tuple[tuple[float, float, float], np.ndarray]]:
    """Medians of ``repeat`` runs of each command, taking turns (A B A B ...: a change of the machine's load
    falls on both), after one warm-up each (the page cache holds the file, the bytecode cache the modules)."""
    samples: list[list[tuple[float, float, float]]] = [[] for _ in commands]
    outs = [""] * len(commands)
    for args in commands:
        measure(args)
    for _ in range(repeat):
        for i, args in enumerate(commands):
            wall, cpu, peak, outs[i] = measure(args)
            samples[i].append((wall, cpu, peak))
    return [(_median(s), _matrix(out)) for s, out in zip(samples, outs, strict=True)]


def compare(path: Path, peer: str, name: str, repeat: int, target: float) -> list[tuple[str, str]]:
    (ours, ours_matrix), (theirs, their_matrix) = run(
        [[*pointalign_command(), "align", str(path), "-q"], [sys.executable, "-c", peer, str(path)]], repeat
    )
    agreement = float(np.abs(ours_matrix - their_matrix).max())
    line = "{:6.2f} s wall {:6.2f} s CPU {:6.0f} MB"
    return [
        ("pointalign align FILE -q", line.format(*ours)),
        (name, line.format(*theirs)),
        (f"ratio wall / CPU (target <= {target})", f"{ours[0] / theirs[0]:6.2f}x / {ours[1] / theirs[1]:6.2f}x"),
        ("max |matrix difference|", f"{agreement:8.1e}"),
    ]


def main(sizes: tuple[int, ...] = (1_000_000, 10_000_000), repeat: int = 3, folder: str | None = None) -> None:
    with tempfile.TemporaryDirectory() as scratch:
        where = Path(folder or scratch)
        # Installed, pointalign's modules are compiled once (.pyc), as numpy's are: let the processes keep
        # bytecode (outside the source tree), whatever PYTHONDONTWRITEBYTECODE the shell sets.
        os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
        os.environ["PYTHONPYCACHEPREFIX"] = str(Path(scratch) / "pycache")
        print("load average at the start: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
        for count in sizes:
            npy, csv = write_pairs(where, count)
            title = f"{count:,} pairs, whole processes, medians of {repeat}"
            npy_title = f"{title}: .npy ({npy.stat().st_size / 1e6:.0f} MB)"
            report(npy_title, compare(npy, NUMPY, "np.load + fit", repeat, 1.3))
            report(
                f"{title}: CSV ({csv.stat().st_size / 1e6:.0f} MB)",
                compare(csv, POLARS, "polars.read_csv + fit", repeat, 1.5),
            )
        print("\nload average at the end: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000000,10000000")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--folder", help="keep the generated pairs here (reused when present)")
    options = parser.parse_args()
    main(tuple(int(s) for s in options.sizes.split(",")), options.repeat, options.folder)
