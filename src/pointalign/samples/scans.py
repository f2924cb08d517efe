"""The bundled multi-scan sample (``sample_data/scans/``): five partial scans of the sample object from
viewpoints around it, each in its own frame, and the truth (``sample_data/scans_truth/``), generated
deterministically by ``scripts/make_sample_data.py``."""

from __future__ import annotations

import os

import numpy as np

from ..core.geometry.transform import Transform
from .data import SEED, _ply, _rotation, _scan, _surface

SCAN_COUNT = 5


def scan_set(rng: np.random.Generator) -> list[tuple[str, bytes, Transform]]:
    """(name, PLY bytes, T_scan0_scan) for scans from azimuths 72 degrees apart, 30 degrees up; each scan is
    stored in a frame of its own (a scanner's: turned and shifted), as real scans are."""
    points, normals = _surface(rng, 40_000)
    out = []
    poses = []
    for k in range(SCAN_COUNT):
        azimuth = np.radians(72.0 * k + 10.0)
        viewpoint = np.array([np.cos(azimuth), np.sin(azimuth), 0.6]) * 1.1
        seen = _scan(points, normals, viewpoint, rng)
        pose = Transform(_rotation(list(rng.normal(size=3)), float(rng.uniform(20, 70))), rng.uniform(-0.3, 0.3, 3))
        poses.append(pose)
        local = pose.inverse().apply(seen)  # the scan in its own frame: world = pose(local)
        shade = np.clip(128 + 400 * seen[:, 2], 0, 255).astype(np.uint8)
        out.append((f"scan_{k}", _ply(local, shade), poses[0].inverse().compose(pose)))
    return out


def write_scan_set(folder: str) -> list[str]:
    """Write ``scans/scan_K.ply`` and ``scans_truth/scan_K.txt`` (T_scan_0_scan_K) under ``folder``."""
    from ..io.transforms import format_matrix

    rng = np.random.default_rng(SEED + 15)
    written = []
    for sub in ("scans", "scans_truth"):
        os.makedirs(os.path.join(folder, sub), exist_ok=True)
    for name, data, truth in scan_set(rng):
        for path, content in (
            (os.path.join(folder, "scans", f"{name}.ply"), data),
            (os.path.join(folder, "scans_truth", f"{name}.txt"), format_matrix(truth.matrix).encode()),
        ):
            with open(path, "wb") as handle:
                handle.write(content)
            written.append(path)
    return written
