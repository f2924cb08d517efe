"""A SYNTHETIC airborne LiDAR tile (the project has no airborne data): terrain, buildings and trees at UTM-like
coordinates, about 1 point per square metre, scanned as two overlapping strips from two flight lines with
different sampling, the second strip moved by a known pose. Deterministic (fixed seeds).

The scene is a height field (what a nadir-looking scanner sees first): rolling ground (a few metres over
hundreds), flat- and gable-roofed buildings (12-40 m footprints, 4-18 m high) and tree crowns (3-6 m radius,
returns anywhere inside the crown's upper half, some reaching the ground beneath, as first and last returns
do). Each strip samples it on its own scan pattern (line spacing, along-line step, zig-zag, jitter), so no
point of one strip is a point of the other. ``python -m tests.airborne_tile OUT_DIR`` writes the pair as
binary PLY with the pose as ``T_target_source.txt``.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ORIGIN = np.array([500_000.0, 5_000_000.0, 200.0])  # UTM-like easting, northing, and a terrain height


@dataclass(frozen=True)
class Scene:
    buildings: np.ndarray  # (k, 6): centre x, y, half sizes a, b, height, gable (0 flat, 1 gable along a)
    trees: np.ndarray  # (m, 4): centre x, y, crown radius, top height


def scene(size: tuple[float, float], seed: int = 7) -> Scene:
    rng = np.random.default_rng(seed)
    area = size[0] * size[1]
    k, m = int(area / 2500), int(area / 400)  # a building per 50 x 50 m, a tree per 20 x 20 m
    buildings = np.column_stack(
        [
            rng.uniform(20, size[0] - 20, k),
            rng.uniform(20, size[1] - 20, k),
            rng.uniform(6, 20, k),
            rng.uniform(6, 14, k),
            rng.uniform(4, 18, k),
            rng.integers(0, 2, k),
        ]
    )
    trees = np.column_stack(
        [rng.uniform(0, size[0], m), rng.uniform(0, size[1], m), rng.uniform(3, 6, m), rng.uniform(8, 22, m)]
    )
    return Scene(buildings, trees)


def ground(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return 6.0 * np.sin(x / 90.0) * np.cos(y / 130.0) + 3.0 * np.sin((x + 2 * y) / 55.0) + 0.01 * x


def heights(x: np.ndarray, y: np.ndarray, world: Scene, rng: np.random.Generator) -> np.ndarray:
    """The first surface above each (x, y): ground, a roof, or a return inside a crown."""
    z = ground(x, y)
    for cx, cy, a, b, h, gable in world.buildings:
        u, v = x - cx, y - cy
        inside = (np.abs(u) <= a) & (np.abs(v) <= b)
        roof = ground(cx, cy) + h + (gable * 0.5 * (b - np.abs(v)) if gable else 0.0)
        z = np.where(inside, np.maximum(z, roof), z)
    for cx, cy, r, top in world.trees:
        d2 = (x - cx) ** 2 + (y - cy) ** 2
        inside = d2 < r * r
        if not inside.any():
            continue
        crown = ground(cx, cy) + top - (top * 0.4) * d2[inside] / (r * r)  # a dome
        depth = rng.uniform(0.0, 1.0, inside.sum())
        reach = np.where(depth < 0.2, z[inside], crown - depth * 0.5 * (crown - z[inside]))  # 20 %: to the ground
        z[inside] = np.maximum(z[inside], reach)
    return z


def strip(
    world: Scene, xs: tuple[float, float], length: float, line: float, step: float, angle: float, seed: int
) -> np.ndarray:
    """A strip between ``xs`` scanned along lines ``line`` apart, ``step`` between shots along a line, the
    lines turned ``angle`` degrees off the across-track axis (a zig-zag scanner), jittered by a tenth."""
    rng = np.random.default_rng(seed)
    a = np.radians(angle)
    along = np.arange(-20.0, length + 20.0, line)
    across = np.arange(xs[0], xs[1], step)
    u, v = np.meshgrid(across, along)
    x = u
    y = v + (u - xs[0]) * np.tan(a)
    x = x + rng.normal(0, 0.1 * step, x.shape)
    y = y + rng.normal(0, 0.1 * line, y.shape)
    keep = (y >= 0) & (y <= length)
    x, y = x[keep], y[keep]
    z = heights(x, y, world, rng) + rng.normal(0, 0.05, x.shape)  # 5 cm ranging noise
    return np.column_stack([x, y, z])


def pose() -> np.ndarray:
    """T_target_source of the pair: 12 degrees of yaw, a small tilt, metres of shift (a strip off by its GNSS/INS)."""
    yaw, tilt = np.radians(12.0), np.radians(0.8)
    rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    matrix = np.eye(4)
    matrix[:3, :3] = rz @ rx
    return matrix


def tile(width: float = 500.0, length: float = 500.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(source, target, T_target_source): two strips sharing the middle third of the tile's width. The target is
    the first flight line (1.0 m lines, 0.9 m steps); the source the second (1.15 m lines, 0.8 m steps, another
    zig-zag), moved off the truth by the inverse of ``pose()`` about the tile's centre."""
    world = scene((width, length))
    target = strip(world, (0.0, 2 * width / 3), length, 1.0, 0.9, 3.0, seed=1)
    source = strip(world, (width / 3, width), length, 1.15, 0.8, -4.0, seed=2)
    truth = pose()
    centre = np.array([width / 2, length / 2, 0.0])
    truth[:3, 3] = centre - truth[:3, :3] @ centre + np.array([14.0, -9.0, 1.5])
    # the source as its flight line recorded it: truth maps it into the target's (world) frame
    source = (source - truth[:3, 3]) @ truth[:3, :3]
    shift = ORIGIN - truth[:3, :3] @ ORIGIN  # both in UTM-like coordinates, truth still maps source to target
    world_truth = truth.copy()
    world_truth[:3, 3] = truth[:3, 3] + shift
    return source + ORIGIN, target + ORIGIN, world_truth


def write(folder: Path, width: float = 500.0, length: float = 500.0) -> tuple[Path, Path, np.ndarray]:
    from pointalign.io.clouds.cloud import Cloud
    from pointalign.io.clouds.formats import cloud_bytes

    source, target, truth = tile(width, length)
    folder.mkdir(parents=True, exist_ok=True)
    paths = folder / "airborne_strip2.ply", folder / "airborne_strip1.ply"
    for path, points in zip(paths, (source, target), strict=True):
        path.write_bytes(cloud_bytes(str(path), Cloud(np.ascontiguousarray(points))))
    np.savetxt(folder / "T_target_source.txt", truth, fmt="%.12f")
    return paths[0], paths[1], truth


if __name__ == "__main__":
    made = write(Path(sys.argv[1]))
    print(made[0], made[1])
