"""Negative controls (pairs where the only right answer is a refusal) and low-overlap crops, generated
from ../shared/realdata at test time: nothing here is a copy of those files.

Each control is a ``Control``: two point arrays written to PLY files by ``write``; the tests and
benchmarks/bench_registration.py run the CLI on them. ``python -m tests.negative_controls OUT_DIR``
writes them all (scripts/make_negative_controls.py calls the same).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"


@dataclass(frozen=True)
class Control:
    name: str
    kind: str  # disjoint, different_scenes, flat, mirror, low_overlap, symmetric
    source: np.ndarray
    target: np.ndarray
    truth: np.ndarray | None = None  # T_target_source where one exists (low-overlap crops)
    overlap: float | None = None  # the crop's overlap at the true pose
    refuse: bool = True  # the right answer is a refusal

    def write(self, folder: Path) -> tuple[Path, Path]:
        """Binary PLY files (a cloud format: never paired by index, whatever the point counts)."""
        from pointalign.io.clouds.cloud import Cloud
        from pointalign.io.clouds.formats import cloud_bytes

        folder.mkdir(parents=True, exist_ok=True)
        # One point fewer when the counts are equal: written when `--pairing auto` still paired equal counts by
        # row; kept so that the controls, and the benchmark's figures, stay those measured before.
        target_points = self.target if len(self.target) != len(self.source) else self.target[:-1]
        source, target = folder / f"{self.name}_source.ply", folder / f"{self.name}_target.ply"
        source.write_bytes(cloud_bytes(str(source), Cloud(np.ascontiguousarray(self.source))))
        target.write_bytes(cloud_bytes(str(target), Cloud(np.ascontiguousarray(target_points))))
        return source, target


def _points(relative: str) -> np.ndarray:
    from pointalign.io.clouds.formats import read_cloud

    return read_cloud(str(REALDATA / relative), "error").points


def bunny_truth(source: str, target: str) -> np.ndarray:
    poses = next(iter(json.loads((REALDATA / "stanford_bunny_scans/bun_conf_as_matrices.json").read_text()).values()))
    return np.linalg.inv(np.array(poses[f"{target}.ply"])) @ np.array(poses[f"{source}.ply"])


def _moved(points: np.ndarray, degrees: float, shift: np.ndarray) -> np.ndarray:
    a = np.radians(degrees)
    rotation = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    return points @ rotation.T + shift


def disjoint_halves() -> Control:
    """One bunny scan cut in two at its median x: left half against right half (no common surface)."""
    scan = _points("stanford_bunny_scans/bun000.ply")
    cut = np.median(scan[:, 0])
    return Control("disjoint_bun000_halves", "disjoint", scan[scan[:, 0] < cut], scan[scan[:, 0] >= cut])


def different_scenes() -> list[Control]:
    return [
        Control(
            "scenes_carpark_vs_apartment",
            "different_scenes",
            _points("libpointmatcher/cloud.00000.ply"),
            _points("libpointmatcher/apartment_cloud_0.ply"),
        ),
        Control(
            "scenes_bunny_vs_dragon",
            "different_scenes",
            _points("stanford_bunny_scans/bun000.ply"),
            _points("dragon_stand/dragonStandRight_0.ply"),
        ),
        Control(
            "scenes_lidar_vs_office",
            "different_scenes",
            _points("fast_gicp/251371071.pcd"),
            _points("pcl_test/office1_keypoints.pcd"),
        ),
    ]


def flat_terrain() -> Control:
    """The ground of a Velodyne scan (within 15 cm of its best plane, 20 m around the sensor), pressed
    onto that plane: every other point against the rest, turned by 30 degrees and shifted by 2 m. Two
    samplings of one plane: any slide within it fits as well, the shape does not fix the pose."""
    scan = _points("fast_gicp/251370668.pcd")
    near = scan[(np.linalg.norm(scan[:, :2], axis=1) < 20.0) & (scan[:, 2] < np.percentile(scan[:, 2], 30))]
    centre = near.mean(axis=0)
    normal = np.linalg.svd(near - centre, full_matrices=False)[2][2]
    height = (near - centre) @ normal
    ground = near[np.abs(height) < 0.15]
    plane = ground - np.outer((ground - centre) @ normal, normal)
    return Control("flat_lidar_ground", "flat", plane[::2], _moved(plane[1::2], 30.0, np.array([2.0, 1.0, 0.0])))


def mirror_image() -> Control:
    """A bunny scan against its mirror image (x negated): no rigid motion maps one onto the other."""
    scan = _points("stanford_bunny_scans/bun000.ply")
    mirrored = scan * np.array([-1.0, 1.0, 1.0])
    return Control("mirror_bun000", "mirror", scan, mirrored)


def _turned(points: np.ndarray, axis: int, degrees: float) -> np.ndarray:
    """``points`` turned by ``degrees`` about the coordinate axis ``axis`` (0 x, 1 y, 2 z) through the origin."""
    from scipy.spatial.transform import Rotation

    return points @ Rotation.from_rotvec(np.radians(degrees) * np.eye(3)[axis]).as_matrix().T


def _street_crop(radius: float = 15.0) -> np.ndarray:
    """The small_gicp target sweep (a Velodyne street scan, sensor at the origin) within ``radius`` metres of the
    sensor, horizontally: its dense part, ground, facades and cars."""
    scan = _points("small_gicp/target.ply")
    return scan[np.linalg.norm(scan[:, :2], axis=1) < radius]


def _street_axis(points: np.ndarray) -> np.ndarray:
    """The street's direction: the longest principal axis of the points' horizontal extent (a unit 2-vector)."""
    return np.linalg.svd(points[:, :2] - points[:, :2].mean(axis=0), full_matrices=False)[2][0]


def street_mirror_upside_down() -> Control:
    """One side of a street scan against a mirrored, half-turned copy of itself (issue #22's walk: a tile matched
    to its mirror copy upside down): the crop is what lies on one side of the street's axis through the sensor
    (half the ground, one row of facades and cars), every other point of it against the others mirrored across
    the vertical plane y = 0 and turned half about x, then moved. The mirror and the half turn make a mirror in
    height: a shift lays the copy's ground on the scan's ground with the whole street below it. (The whole street
    is nearly symmetric about its axis, and its mirror image fits upright: that is a symmetry of the scene, not
    this defect.) No rigid motion maps a mirror image: the only right answer is a refusal."""
    crop = _street_crop()
    axis = _street_axis(crop)
    crop = crop[crop[:, :2] @ np.array([-axis[1], axis[0]]) > 0.0]
    copy = _turned(crop[1::2] * np.array([1.0, -1.0, 1.0]), 0, 180.0)
    return Control("street_mirror_upside_down", "mirror", crop[::2], _moved(copy, 30.0, np.array([4.0, -2.0, 0.5])))


def street_mirror_whole() -> Control:
    """The whole street (both sides of its axis) against its mirrored, half-turned copy, built as
    ``street_mirror_upside_down`` builds one side. The street is nearly symmetric about its axis, so the search
    lays the copy upright (a mirror about that axis) and its half turn about the overlap's axis fits as well
    (fitness ratio 1.07): a mirror image has no rigid answer, a refusal (issue #22, docs/verification.md)."""
    crop = _street_crop()
    copy = _turned(crop[1::2] * np.array([1.0, -1.0, 1.0]), 0, 180.0)
    return Control("street_mirror_whole", "mirror", crop[::2], _moved(copy, 30.0, np.array([4.0, -2.0, 0.5])))


def street_halves_at_a_seam() -> Control:
    """A street scan cut in two by a straight vertical cut through the sensor, across the street (its longest
    horizontal axis): the half behind against the half ahead, moved. They meet at the seam and share no surface
    (issue #22's walk: straight tile seams matched half-turned, ground and facades on each other): a refusal."""
    crop = _street_crop(25.0)
    along = crop[:, :2] @ _street_axis(crop)
    return Control(
        "street_halves_at_a_seam",
        "disjoint",
        crop[along < 0.0],
        _moved(crop[along >= 0.0], 30.0, np.array([4.0, -2.0, 0.5])),
    )


def _share_within(points: np.ndarray, other: np.ndarray, distance: float) -> float:
    from scipy.spatial import cKDTree

    return float(np.mean(cKDTree(other).query(points, k=1, distance_upper_bound=distance)[0] <= distance))


def overlap_crop(
    source: np.ndarray,
    target: np.ndarray,
    truth: np.ndarray,
    wanted: float,
    name: str,
    axis: np.ndarray | None = None,
    middle: float | None = None,
) -> Control:
    """Both scans of a pair cut by half-spaces across ``axis`` (default: the target's longest axis), the
    band they share narrowed until ``wanted`` of the cropped source (at the true pose) lies within 3 point
    spacings of the cropped target: the source keeps the side beyond ``middle - half``, the target the side
    before ``middle + half`` (``middle``: the target's median along the axis by default), so each crop is
    what a scanner sees of one side. The source stays in its own frame: ``truth`` still maps it."""
    from scipy.spatial import cKDTree

    moved = source @ truth[:3, :3].T + truth[:3, 3]
    if axis is None:
        axis = np.linalg.svd(target - target.mean(axis=0), full_matrices=False)[2][0]
    spacing = float(np.median(cKDTree(target).query(target[::20], k=2)[0][:, 1]))
    s, t = moved @ axis, target @ axis
    middle = float(np.median(t)) if middle is None else middle
    low, high = 0.0, float(t.max() - t.min())
    for _ in range(30):  # bisection on the half-width of the shared band
        half = 0.5 * (low + high)
        keep_s, keep_t = s >= middle - half, t <= middle + half
        share = _share_within(moved[keep_s][::4], target[keep_t], 3.0 * spacing)
        low, high = (half, high) if share < wanted else (low, half)
    keep_s, keep_t = s >= middle - high, t <= middle + high
    share = _share_within(moved[keep_s], target[keep_t], 3.0 * spacing)
    return Control(
        f"{name}_overlap{round(100 * wanted):02d}",
        "low_overlap",
        source[keep_s],
        target[keep_t],
        truth=truth,
        overlap=share,
        refuse=wanted < 0.15,
    )


def low_overlap_series(fractions: tuple[float, ...] = (0.5, 0.3, 0.2, 0.1, 0.05)) -> list[Control]:
    source = _points("stanford_bunny_scans/bun045.ply")
    target = _points("stanford_bunny_scans/bun000.ply")
    truth = bunny_truth("bun045", "bun000")
    return [overlap_crop(source, target, truth, f, "bun045_bun000") for f in fractions]


def _surface(kind: str, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` points sampled on a symmetric surface (metres), with 5 mm of noise: a 10 x 8 m plane (and a
    rough one, swelling and noisy as a real floor, whose basin curvature a flatness test may pass); a
    corridor (floor and two 2.5 m walls, 2 m apart, 16 m long); an open cylinder (radius 1 m, 6 m long);
    a room (floor and four 3 m walls of a 6 x 4 m box, no ceiling: symmetric under a half turn about its
    vertical axis)."""
    u, v = rng.uniform(0, 1, count), rng.uniform(0, 1, count)
    if kind == "plane":
        points = np.column_stack([10 * u, 8 * v, np.zeros(count)])
    elif kind == "rough_plane":  # a real floor: 3 cm swells of about 3 m, 1 cm of noise on top of the 5 mm
        swell = 0.03 * np.sin(2.1 * 10 * u) * np.cos(1.7 * 8 * v)
        points = np.column_stack([10 * u, 8 * v, swell + rng.normal(0, 0.01, count)])
    elif kind == "corridor":
        face = rng.integers(0, 3, count)  # 0 floor, 1 and 2 the walls
        x = 16 * u
        y = np.where(face == 0, 2 * v, np.where(face == 1, 0.0, 2.0))
        z = np.where(face == 0, 0.0, 2.5 * v)
        points = np.column_stack([x, y, z])
    elif kind == "cylinder":
        a = 2 * np.pi * u
        points = np.column_stack([np.cos(a), np.sin(a), 6 * v])
    elif kind == "room":
        sizes = np.array([6.0, 4.0, 3.0])
        areas = np.array([24.0, 18.0, 18.0, 12.0, 12.0])  # floor, walls y=0 and y=4, walls x=0 and x=6
        face = rng.choice(5, count, p=areas / areas.sum())
        x, y, z = 6 * u, 4 * u, 3 * v
        points = np.column_stack([x, 4 * v, np.zeros(count)])
        walls_y = (face == 1) | (face == 2)
        points[walls_y] = np.column_stack([x, np.where(face == 2, sizes[1], 0.0), z])[walls_y]
        walls_x = (face == 3) | (face == 4)
        points[walls_x] = np.column_stack([np.where(face == 4, sizes[0], 0.0), y, z])[walls_x]
    else:
        raise ValueError(kind)
    return points + rng.normal(0, 0.005, points.shape)


def _room_with_furniture(
    sizes: tuple[float, float, float], furniture: list[tuple[tuple[float, ...], tuple[float, ...]]], count: int, rng
) -> np.ndarray:
    """``count`` points on a floor and four walls of a box room with its corner at the origin (x, y >= 0, no
    ceiling), and on the five visible faces of each piece of furniture (an axis-aligned box ``(low, high)``),
    sampled by area with 5 mm of noise."""
    faces = [((0, 0, 0), (sizes[0], sizes[1], 0))]  # (low, high) corners of axis-aligned rectangles
    faces += [((0, 0, 0), (sizes[0], 0, sizes[2])), ((0, sizes[1], 0), (sizes[0], sizes[1], sizes[2]))]
    faces += [((0, 0, 0), (0, sizes[1], sizes[2])), ((sizes[0], 0, 0), (sizes[0], sizes[1], sizes[2]))]
    for low, high in furniture:
        faces += box_faces(low, high)
    return sample_faces(faces, count, rng, 0.005)


def box_faces(low, high) -> list[tuple[tuple, tuple]]:
    """The five faces of an axis-aligned box standing on the floor that a scanner can see (all but its base)."""
    (x0, y0, z0), (x1, y1, z1) = low, high
    return [((x0, y0, z1), (x1, y1, z1)), ((x0, y0, z0), (x1, y0, z1)), ((x0, y1, z0), (x1, y1, z1)),
            ((x0, y0, z0), (x0, y1, z1)), ((x1, y0, z0), (x1, y1, z1))]  # fmt: skip


def sample_faces(faces: list, count: int, rng: np.random.Generator, noise: float) -> np.ndarray:
    """``count`` points on axis-aligned rectangles (``(low, high)`` corners, one span zero), by area, with
    ``noise`` (m) of Gaussian noise."""
    lows, highs = np.array([f[0] for f in faces], float), np.array([f[1] for f in faces], float)
    spans = highs - lows
    areas = np.prod(np.where(spans > 0, spans, 1.0), axis=1)
    face = rng.choice(len(faces), count, p=areas / areas.sum())
    points = lows[face] + rng.uniform(0, 1, (count, 3)) * spans[face]
    return points + rng.normal(0, noise, points.shape)


def shared_corner_rooms(count: int = 12_000) -> Control:
    """Two different rooms (6 x 4 x 3 m with a table and a cupboard; 3.5 x 7 x 2.5 m with a bed and a
    desk) whose floor-and-walls corner coincides, the target turned 20 degrees and shifted: the corner
    fixes a pose, and that pose puts each room's far walls and furniture where the other room has nothing.
    Two scenes, no right pose (issue #22: accepted at every voxel)."""
    rng = np.random.default_rng(29)
    first = _room_with_furniture(
        (6.0, 4.0, 3.0), [((3.5, 1.0, 0.0), (4.7, 1.8, 0.75)), ((0.0, 3.4, 0.0), (1.2, 4.0, 2.0))], count, rng
    )
    second = _room_with_furniture(
        (3.5, 7.0, 2.5), [((1.5, 4.5, 0.0), (3.5, 6.2, 0.5)), ((2.7, 0.0, 0.0), (3.5, 1.4, 0.8))], count, rng
    )
    return Control(
        "scenes_shared_corner_rooms", "different_scenes", first, _moved(second, 20.0, np.array([0.5, -0.3, 0.2]))
    )


SYMMETRIC = ("plane", "rough_plane", "corridor", "cylinder", "room")


def symmetric_scene(kind: str, overlap: float = 1.0, count: int = 20_000) -> Control:
    """Two independent samplings of one symmetric surface (``_surface``), the target turned 20 degrees about
    z and shifted, each cut to ``overlap`` of the surface's longest extent (the source from one end, the
    target from the other): its own half-turned copy fits as well, so the only right answer is a refusal."""
    rng = np.random.default_rng(SYMMETRIC.index(kind) + 11)
    source, target = _surface(kind, count, rng), _surface(kind, count, rng)
    if overlap < 1.0:
        axis = int(np.argmax(np.ptp(source, axis=0)))
        low, high = source[:, axis].min(), source[:, axis].max()
        share = (1.0 + overlap) / 2.0  # each keeps this share: they overlap by ``overlap``
        source = source[source[:, axis] <= low + share * (high - low)]
        target = target[target[:, axis] >= high - share * (high - low)]
    name = f"symmetric_{kind}" + ("" if overlap >= 1.0 else f"_overlap{round(100 * overlap):02d}")
    return Control(name, "symmetric", source, _moved(target, 20.0, np.array([0.5, -0.3, 0.2])))


def symmetric_scenes(count: int = 8000) -> list[Control]:
    return [symmetric_scene(kind, overlap, count) for kind in SYMMETRIC for overlap in (1.0, 0.5)]


BUILDERS: dict[str, Callable[[], Control | list[Control]]] = {
    "disjoint": disjoint_halves,
    "different_scenes": different_scenes,
    "shared_corner": shared_corner_rooms,
    "flat": flat_terrain,
    "mirror": mirror_image,
    "street_mirror": street_mirror_upside_down,
    "street_mirror_whole": street_mirror_whole,
    "street_seam": street_halves_at_a_seam,
    "low_overlap": low_overlap_series,
    "symmetric": symmetric_scenes,
}


def all_controls() -> list[Control]:
    controls: list[Control] = []
    for build in BUILDERS.values():
        made = build()
        controls.extend(made if isinstance(made, list) else [made])
    return controls


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m tests.negative_controls OUT_DIR", file=sys.stderr)
        return 2
    for control in all_controls():
        source, target = control.write(Path(argv[0]))
        overlap = "" if control.overlap is None else f" overlap {control.overlap:.2f}"
        print(f"{control.name} ({control.kind}{overlap}): {source} {target}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
