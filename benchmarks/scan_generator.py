"""N overlapping scans cut out of one real cloud, each seen from its own viewpoint, with known poses.

The cloud: the small_gicp outdoor LiDAR pair (../shared/realdata/small_gicp), both sweeps merged in the
target's frame at their reference pose (about 140,000 points, 40 x 70 x 12 m). Scan k is seen from a
viewpoint on a loop round the scene, 1.7 m above the ground (a walk with a scanner): of the points within
``radius`` of it (horizontally), those visible from there by hidden-point removal (Katz, Tal & Basri 2007,
"Direct visibility of point sets": spherical flipping about the viewpoint, then the convex hull; numpy and
scipy's Qhull only), so neighbouring scans differ as real ones do (what one sees, the other's walls hide).
Each gets 1 cm of Gaussian noise and a frame of its own (a random heading, a tilt of up to 5 degrees, a
shift of up to 20 m): ``world = pose(local)``.

Two scenes. ``cut_scans``: the loop (viewpoints evenly round one ellipse in the LiDAR neighbourhood): the more
scans, the closer their viewpoints, so the pairs that truly overlap grow as N^2. ``cut_walk``: a straight walk
at a fixed ``STEP`` through a row of tiles of that neighbourhood (``walk_scene``), as long as N needs, so each
scan overlaps a bounded number of others whatever N. The tiles cannot be confused with each other by a rigid
pose: consecutive ones alternate a mirror image (across the walk), and tiles of the same handedness differ in
scale by at least ``TILE_SCALE`` (a tenth: 1 m over a 10 m scan, far past any ICP distance); the scales go
1, 1.1, 0.9, 1.2, 0.8, ... (a pair of tiles each) so that the density stays within a factor of about 2.

A third, ``cut_tour``, cannot be confused at all: a straight walk through several DIFFERENT real scenes in a
row (``tour_scene``: the small_gicp neighbourhood, then the libpointmatcher car park; each one's dense
core once, no copy, mirror or rescale of either), so a wrong edge is a registration's mistake, not the
scene's. The real data holds no more distinct outdoor scenes than these (the fast_gicp pair is the
small_gicp data again, ``cloud.0000x`` the car park again; the apartment's core is 3 m across): about 54 m
of walk, so the step shrinks (from ``STEP``) to fit N scans, and N past what fits is refused.

Used by benchmarks/bench_register_many.py and tests/test_register_generator.py.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SMALL_GICP = REPO.parent / "shared" / "realdata" / "small_gicp"
CAR_PARK = REPO.parent / "shared" / "realdata" / "libpointmatcher" / "car_cloud400.csv"
EYE_HEIGHT = 1.7  # metres above the ground (the scene's 5th percentile of height)
NOISE = 0.01  # metres of Gaussian noise on every coordinate
FLIP_RADIUS = 100.0  # Katz et al.'s sphere, in multiples of the farthest point: the larger, the more is kept
# The sweeps' density falls as 1/r^2 from their sensors (half the points within 3.5 m of them): one point per
# 5 cm cell evens it, so a scan from another viewpoint is not mostly the sweeps' own near field.
SCENE_CELL = 0.05
LOOP = 0.8  # the viewpoints' ellipse, in half-extents of the scene's 10th-90th percentile box
STEP = 2.0  # metres between the walk's viewpoints
TILE_BOX = 5  # a tile: the scene's 5th-95th percentile box (horizontally): its dense core, about 24 x 20 m
TILE_SCALE = 0.1  # tile k is scaled by tile_scale(k) (and mirrored when k is odd)


def tile_scale(k: int) -> float:
    """1, 1, 1.1, 1.1, 0.9, 0.9, 1.2, 1.2, 0.8, 0.8, ... (``TILE_SCALE`` steps, alternately up and down)."""
    step = (k // 2 + 1) // 2
    return 1.0 + TILE_SCALE * (step if (k // 2) % 2 else -step)


@dataclass(frozen=True)
class GeneratedScan:
    points: np.ndarray  # (n, 3) in the scan's own frame
    pose: np.ndarray  # 4x4: world = pose @ local
    eye: np.ndarray  # the viewpoint in the world frame
    loop_index: int  # its place round the loop


def scene() -> np.ndarray:
    """Both small_gicp sweeps in the target's frame, one point per ``SCENE_CELL`` (the first)."""
    import sys

    sys.path.insert(0, str(REPO / "src"))
    from pointalign.io.clouds.formats import read_cloud

    target = read_cloud(str(SMALL_GICP / "target.ply")).points
    source = read_cloud(str(SMALL_GICP / "source.ply")).points
    pose = np.loadtxt(SMALL_GICP / "T_target_source.txt")
    points = np.vstack([target, source @ pose[:3, :3].T + pose[:3, 3]])
    _, first = np.unique(np.floor(points / SCENE_CELL).astype(np.int64), axis=0, return_index=True)
    return points[np.sort(first)]


def hidden_point_removal(points: np.ndarray, eye: np.ndarray, flip_radius: float = FLIP_RADIUS) -> np.ndarray:
    """Indices (sorted) of the points visible from ``eye``: Katz, Tal & Basri (2007), eq. (1)-(2). Each
    point p (relative to the eye) is flipped to p + 2 (R - |p|) p / |p| on a sphere of radius R; the points
    whose flips are vertices of the convex hull of the flips and the eye are the visible ones."""
    from scipy.spatial import ConvexHull

    relative = points - eye
    norm = np.linalg.norm(relative, axis=1)
    keep = norm > 0
    relative, index = relative[keep], np.flatnonzero(keep)
    norm = norm[keep, None]
    radius = float(norm.max()) * flip_radius
    flipped = relative + 2.0 * (radius - norm) * relative / norm
    hull = ConvexHull(np.vstack([flipped, np.zeros((1, 3))]))
    vertices = hull.vertices[hull.vertices < relative.shape[0]]
    return np.sort(index[vertices])


def _random_pose(rng: np.random.Generator) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    angles = [rng.uniform(0, 360), rng.uniform(-5, 5), rng.uniform(-5, 5)]
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("zyx", angles, degrees=True).as_matrix()
    pose[:3, 3] = rng.uniform(-20, 20, 3)
    return pose


def viewpoints(points: np.ndarray, n: int) -> np.ndarray:
    """N viewpoints evenly spaced (by angle) on an ellipse inside the scene's horizontal extent (``LOOP`` of
    its 10th-90th percentile box), ``EYE_HEIGHT`` above the ground."""
    low, high = np.percentile(points[:, :2], 10, axis=0), np.percentile(points[:, :2], 90, axis=0)
    centre, half = (low + high) / 2, (high - low) / 2 * LOOP
    ground = float(np.percentile(points[:, 2], 5))
    angle = 2 * np.pi * np.arange(n) / n
    ring = centre + half * np.column_stack([np.cos(angle), np.sin(angle)])
    return np.column_stack([ring, np.full(n, ground + EYE_HEIGHT)])


def cut_scans(points: np.ndarray, n: int, radius: float, seed: int = 0) -> list[GeneratedScan]:
    """The N scans, in the order round the loop; deterministic for a seed."""
    rng = np.random.default_rng(seed)
    out = []
    for k, eye in enumerate(viewpoints(points, n)):
        near = points[np.linalg.norm(points[:, :2] - eye[:2], axis=1) < radius]
        seen = near[hidden_point_removal(near, eye)]
        seen = seen + rng.normal(0, NOISE, seen.shape)
        pose = _random_pose(rng)
        local = (seen - pose[:3, 3]) @ pose[:3, :3]  # inverse of world = R local + t
        out.append(GeneratedScan(local, pose, eye, k))
    return out


def walk_scene(points: np.ndarray, tiles: int) -> tuple[np.ndarray, float]:
    """``tiles`` copies of the scene's core box in a row along x (tile k mirrored across the row's axis when
    k is odd, scaled by ``tile_scale(k)``), the walk's line y = 0; (the points, the line's height
    above which the ground lies: its 5th percentile of height)."""
    low = np.percentile(points[:, :2], TILE_BOX, axis=0)
    high = np.percentile(points[:, :2], 100 - TILE_BOX, axis=0)
    core = points[np.all((points[:, :2] >= low) & (points[:, :2] < high), axis=1)]
    core = core - np.array([low[0], (low[1] + high[1]) / 2, 0.0])  # x from 0, the walk's line at y = 0
    out, start = [], 0.0
    for k in range(tiles):
        tile = core * tile_scale(k)
        if k % 2:
            tile = tile * np.array([1.0, -1.0, 1.0])
        out.append(tile + np.array([start, 0.0, 0.0]))
        start += (high[0] - low[0]) * tile_scale(k)
    merged = np.vstack(out)
    return merged, float(np.percentile(merged[:, 2], 5))


def walk_length(n: int) -> float:
    return (n - 1) * STEP


def cut_walk(points: np.ndarray, n: int, radius: float, seed: int = 0) -> list[GeneratedScan]:
    """N scans on a straight walk, ``STEP`` apart from x = ``radius`` along the tiles of ``walk_scene``
    (as many as the walk needs); deterministic for a seed. ``loop_index``: the place along the walk."""
    width = float(np.ptp(np.percentile(points[:, 0], [TILE_BOX, 100 - TILE_BOX])))
    tiles, reach = 1, width
    while reach < walk_length(n) + 2 * radius:
        reach += width * tile_scale(tiles)
        tiles += 1
    world, _ = walk_scene(points, tiles)
    return _scans_along(world, [radius + k * STEP for k in range(n)], radius, seed)


def _scans_along(world: np.ndarray, places: list[float], radius: float, seed: int) -> list[GeneratedScan]:
    """A scan at each place x along the line y = 0 (the walk's and the tour's): what an eye ``EYE_HEIGHT``
    above the local ground sees within ``radius`` (hidden-point removal), with noise and a random pose."""
    rng = np.random.default_rng(seed)
    out = []
    for k, x in enumerate(places):
        near = world[np.linalg.norm(world[:, :2] - np.array([x, 0.0]), axis=1) < radius]
        eye = np.array([x, 0.0, float(np.percentile(near[:, 2], 5)) + EYE_HEIGHT])  # above the local ground
        seen = near[hidden_point_removal(near, eye)]
        seen = seen + rng.normal(0, NOISE, seen.shape)
        pose = _random_pose(rng)
        out.append(GeneratedScan((seen - pose[:3, 3]) @ pose[:3, :3], pose, eye, k))
    return out


def _thinned(points: np.ndarray) -> np.ndarray:
    _, first = np.unique(np.floor(points / SCENE_CELL).astype(np.int64), axis=0, return_index=True)
    return points[np.sort(first)]


def tour_scene() -> tuple[np.ndarray, list[tuple[str, float, float]]]:
    """The tour's scenes in a row along x, each its own dense core (``TILE_BOX``, as the walk's tiles) once,
    thinned to ``SCENE_CELL``, its ground (5th percentile of height) at z = 0, the walk's line y = 0
    through the middle of each; (the points, each scene's (name, first x, last x))."""
    import sys

    sys.path.insert(0, str(REPO / "src"))
    from pointalign.io.clouds.formats import read_cloud

    pieces = [("small_gicp", scene()), ("car_park", _thinned(read_cloud(str(CAR_PARK)).points))]
    out, spans, start = [], [], 0.0
    for name, points in pieces:
        low = np.percentile(points[:, :2], TILE_BOX, axis=0)
        high = np.percentile(points[:, :2], 100 - TILE_BOX, axis=0)
        core = points[np.all((points[:, :2] >= low) & (points[:, :2] < high), axis=1)]
        core = core - np.array([low[0] - start, (low[1] + high[1]) / 2, np.percentile(core[:, 2], 5)])
        out.append(core)
        spans.append((name, start, start + float(high[0] - low[0])))
        start = spans[-1][2]
    return np.vstack(out), spans


def tour_step(n: int, radius: float, length: float) -> float:
    """The step that fits N viewpoints from x = radius to length - radius: ``STEP`` when it fits, else less;
    ValueError when even a tenth of ``STEP`` does not (a scan every 20 cm adds nothing real)."""
    step = STEP if n < 2 else min(STEP, (length - 2 * radius) / (n - 1))
    if step < STEP / 10:
        raise ValueError(f"{n} scans of radius {radius:g} m do not fit the tour's {length:.1f} m "
                         f"at {STEP / 10:g} m or more apart")  # fmt: skip
    return step


def cut_tour(points: np.ndarray, n: int, radius: float, seed: int = 0) -> list[GeneratedScan]:
    """N scans on a straight walk along ``tour_scene`` (``points``: its first value), ``tour_step`` apart
    from x = ``radius``; deterministic for a seed. ``loop_index``: the place along the walk."""
    step = tour_step(n, radius, float(points[:, 0].max()))
    return _scans_along(points, [radius + k * step for k in range(n)], radius, seed)


def stranger_scan(radius: float, seed: int = 0) -> np.ndarray:
    """A scan of another scene (a negative control): the libpointmatcher car park, what its middle sees
    within ``radius`` by hidden-point removal, ``EYE_HEIGHT`` above its ground, with the same noise and a
    random frame."""
    import sys

    sys.path.insert(0, str(REPO / "src"))
    from pointalign.io.clouds.formats import read_cloud

    points = read_cloud(str(CAR_PARK)).points
    middle = np.median(points[:, :2], axis=0)
    near = points[np.linalg.norm(points[:, :2] - middle, axis=1) < radius]
    eye = np.array([*middle, float(np.percentile(near[:, 2], 5)) + EYE_HEIGHT])
    rng = np.random.default_rng(seed)
    seen = near[hidden_point_removal(near, eye)]
    seen = seen + rng.normal(0, NOISE, seen.shape)
    pose = _random_pose(rng)
    return (seen - pose[:3, 3]) @ pose[:3, :3]


def shuffled(scans: list[GeneratedScan], seed: int = 0) -> list[GeneratedScan]:
    """The scans in a random order (file k is scan ``order[k]`` of the loop)."""
    order = np.random.default_rng(seed + 1).permutation(len(scans))
    return [scans[k] for k in order]


def write_scans(scans: list[GeneratedScan], folder: Path) -> dict[str, GeneratedScan]:
    """``scan_000.ply`` ... in the given order; the scans by file stem."""
    import sys

    sys.path.insert(0, str(REPO / "src"))
    from pointalign.io.clouds.cloud import Cloud
    from pointalign.io.clouds.formats import cloud_bytes

    folder.mkdir(parents=True, exist_ok=True)
    named = {}
    for k, scan in enumerate(scans):
        path = folder / f"scan_{k:03d}.ply"
        path.write_bytes(cloud_bytes(str(path), Cloud(scan.points, {})))
        named[path.stem] = scan
    return named


def pose_errors(document: dict, named: dict[str, GeneratedScan]) -> dict[str, tuple[float, float]]:
    """Each posed scan's (rotation error in degrees, translation error in % of the scan's extent) of its
    pose ``T_reference_scan`` in a ``register`` document against the truth."""
    reference = named[document["reference"]].pose
    out = {}
    for scan in document["scans"]:
        if scan["pose"] is None:
            continue
        truth = np.linalg.inv(reference) @ named[scan["name"]].pose
        found = np.array(scan["pose"])
        turn = found[:3, :3] @ truth[:3, :3].T
        degrees = float(np.degrees(np.arccos(np.clip((np.trace(turn) - 1) / 2, -1.0, 1.0))))
        extent = float(np.linalg.norm(np.ptp(named[scan["name"]].points, axis=0)))
        out[scan["name"]] = (degrees, 100 * float(np.linalg.norm(found[:3, 3] - truth[:3, 3])) / extent)
    return out
