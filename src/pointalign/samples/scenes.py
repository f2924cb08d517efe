"""Synthetic 2-D laser scans of floor plans and a grey test image, for phase correlation's sample data
and tests (deterministic for a given generator)."""

from __future__ import annotations

import itertools

import numpy as np

from ..core.geometry.transform import Transform
from ..core.registration.phase import rotation_2d

Segments = np.ndarray  # (S, 2, 2): wall segments, each from [0] to [1], metres


def _polyline(*corners: tuple[float, float], closed: bool = False) -> list[tuple[tuple[float, float], ...]]:
    points = [*corners, corners[0]] if closed else list(corners)
    return list(itertools.pairwise(points))


def _post(x: float, y: float, radius: float, sides: int = 8) -> list[tuple[tuple[float, float], ...]]:
    angles = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False) + 0.3
    corners = [(x + radius * float(np.cos(a)), y + radius * float(np.sin(a))) for a in angles]
    return _polyline(*corners, closed=True)


def floor_plan(kind: str) -> Segments:
    """Walls of a ``rooms`` apartment (doors, a column, furniture), a ``corridor`` with doors and
    recesses, an open area of scattered ``posts``, or a plain ``square`` room (four-fold symmetric)."""
    walls: list[tuple[tuple[float, float], ...]] = []
    if kind == "rooms":
        walls += _polyline((0, 0), (12, 0), (12, 5), (8, 5), (8, 9), (0, 9), closed=True)
        walls += _polyline((5, 0), (5, 2.5)) + _polyline((5, 3.4), (5, 6)) + _polyline((0, 6), (3.5, 6))
        walls += _polyline((8.8, 1.2), (10.6, 1.2), (10.6, 2.0), (8.8, 2.0), closed=True)  # a table
        walls += _post(2.4, 3.0, 0.25) + _post(6.5, 7.2, 0.2)
    elif kind == "corridor":
        walls += _polyline((0, 0), (3, 0), (3, -0.6), (4, -0.6), (4, 0), (11, 0), (11, -1.5), (12.2, -1.5))
        walls += _polyline((12.2, -1.5), (12.2, 0), (20, 0), (20, 2.2), (15.5, 2.2), (15.5, 2.9), (14.6, 2.9))
        walls += _polyline((14.6, 2.9), (14.6, 2.2), (6.5, 2.2), (6.5, 3.4), (5.6, 3.4), (5.6, 2.2), (0, 2.2))
        walls += _polyline((0, 2.2), (0, 0))
    elif kind == "posts":
        rng = np.random.default_rng(7)
        for x, y in rng.uniform([0, 0], [14, 10], (18, 2)):
            walls += _post(float(x), float(y), float(rng.uniform(0.1, 0.3)))
        walls += _polyline((-1, -1), (15, -1), (15, 11))
    elif kind == "square":
        walls += _polyline((0, 0), (8, 0), (8, 8), (0, 8), closed=True)
    else:
        raise ValueError(f"unknown floor plan {kind!r}")
    return np.array(walls, dtype=np.float64)


def laser_scan(
    walls: Segments, position: np.ndarray, heading: float, rng: np.random.Generator, beams: int = 1440,
    noise: float = 0.01, max_range: float = 30.0,
) -> np.ndarray:
    """A 2-D scan from ``position``: each beam's nearest wall hit with ``noise`` range error, in the
    scanner's own frame (x ahead at ``heading``)."""
    angles = heading + np.linspace(0.0, 2.0 * np.pi, beams, endpoint=False)
    d = np.column_stack([np.cos(angles), np.sin(angles)])  # (B, 2)
    a, e = walls[:, 0], walls[:, 1] - walls[:, 0]  # (S, 2)
    # position + t d = a + u e  ->  solve [d, -e] [t, u] = a - position for every beam and wall
    denom = d[:, None, 0] * (-e[None, :, 1]) - d[:, None, 1] * (-e[None, :, 0])
    rhs = a[None, :, :] - position
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (rhs[..., 0] * (-e[None, :, 1]) - rhs[..., 1] * (-e[None, :, 0])) / denom
        u = (d[:, None, 0] * rhs[..., 1] - d[:, None, 1] * rhs[..., 0]) / denom
    hit = (np.abs(denom) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1) & (t < max_range)
    t = np.where(hit, t, np.inf).min(axis=1)
    seen = np.isfinite(t)
    ranges = t[seen] + rng.normal(0.0, noise, int(seen.sum()))
    local_angles = angles[seen] - heading
    return np.column_stack([ranges * np.cos(local_angles), ranges * np.sin(local_angles)])


def scan_pair(
    kind: str, turn_deg: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, Transform]:
    """Two scans of one floor plan from nearby positions: (source, target, T_target_source), the
    source's heading ``turn_deg`` from the target's."""
    walls = floor_plan(kind)
    lo, hi = walls.reshape(-1, 2).min(axis=0), walls.reshape(-1, 2).max(axis=0)
    middle = (lo + hi) / 2.0
    positions = {"rooms": ((2.5, 4.5), (3.2, 7.5)), "corridor": ((7.0, 1.1), (9.5, 1.1)),
                 "posts": ((5.5, 3.8), (6.0, 6.8)), "square": ((4.0, 4.0), (4.0, 4.0))}
    pa, pb = (np.array(p, dtype=np.float64) for p in positions.get(kind, (middle, middle)))
    target_heading = float(rng.uniform(0, 2 * np.pi))
    source_heading = target_heading + np.radians(turn_deg)
    source = laser_scan(walls, pa, source_heading, rng, beams=1440)
    target = laser_scan(walls, pb, target_heading, rng, beams=1080)  # another scanner: equal counts are chance
    world_source = Transform(rotation_2d(source_heading), pa)
    world_target = Transform(rotation_2d(target_heading), pb)
    return source, target, world_target.inverse().compose(world_source)


def sample_image(rng: np.random.Generator, size: int = 256) -> np.ndarray:
    """A grey image in 0..1 with texture and a few shapes (no symmetry)."""
    from scipy import ndimage

    texture = ndimage.gaussian_filter(rng.random((size, size)), size / 64.0)
    rows, cols = np.mgrid[0:size, 0:size] / size
    image = texture.copy()
    image += 0.5 * (((cols - 0.31) ** 2 + (rows - 0.35) ** 2) < 0.12**2)
    image += 0.4 * ((np.abs(cols - 0.66) < 0.1) & (np.abs(rows - 0.62) < 0.06))
    image += 0.3 * ((rows > 0.8) & (cols < 0.5 * rows))
    return (image - image.min()) / (image.max() - image.min())


def moved_image(image: np.ndarray, angle_deg: float, shift: tuple[float, float]) -> tuple[np.ndarray, Transform]:
    """``image`` turned by ``angle_deg`` about its centre and shifted by ``shift`` (x = column, y = row,
    pixels), and the transform in pixel coordinates that maps the original onto the result."""
    from scipy import ndimage

    rotation = rotation_2d(np.radians(angle_deg))
    centre = (np.array(image.shape[::-1], dtype=np.float64) - 1.0) / 2.0
    s = np.asarray(shift, dtype=np.float64)
    swap = np.array([[0.0, 1.0], [1.0, 0.0]])
    inverse = rotation.T  # out(x) = in(R^-1 (x - c - s) + c)
    matrix = swap @ inverse @ swap
    offset = swap @ (centre - inverse @ (centre + s))
    moved = ndimage.affine_transform(image, matrix, offset=offset, order=1, cval=0.0)
    return moved, Transform(rotation, centre + s - rotation @ centre)
