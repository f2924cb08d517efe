"""The bundled sample data, generated deterministically (``scripts/make_sample_data.py`` writes them
into ``sample_data/``; ``pointalign demo`` regenerates them when that folder is absent)."""

from __future__ import annotations

import os

import numpy as np

from ..core.geometry.transform import Transform

SEED = 20261213
FILES = (
    "control_points_3d.csv",
    "control_points_3d_truth.txt",
    "control_points_2d.csv",
    "control_points_2d_truth.txt",
    "scan_a.ply",
    "scan_b.ply",
    "scan_b_from_a_truth.txt",
    "control_points_survey.csv",
    "control_points_survey_truth.txt",
    "floor_scan_a.csv",
    "floor_scan_b.csv",
    "floor_scan_b_from_a_truth.txt",
    "image_a.png",
    "image_b.png",
    "image_b_from_a_truth.txt",
    "manifest.csv",
)


def _rotation(axis: list[float], degrees: float) -> np.ndarray:
    a = np.asarray(axis, dtype=float)
    a /= np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    theta = np.radians(degrees)
    return np.eye(3) + np.sin(theta) * k + (1 - np.cos(theta)) * (k @ k)


def control_points_3d(rng: np.random.Generator) -> tuple[str, Transform]:
    """40 surveyed control points: a local site frame (metres) to UTM-like coordinates, 5 mm noise,
    4 gross blunders (a mis-identified or mistyped point)."""
    n = 40
    local = np.column_stack([rng.uniform(0, 400, n), rng.uniform(0, 250, n), rng.uniform(-5, 25, n)])
    truth = Transform(_rotation([0.02, -0.01, 1.0], 37.5), np.array([512_345.678, 4_101_234.567, 112.34]))
    utm = truth.apply(local) + rng.normal(0, 0.005, (n, 3))
    blunders = [5, 17, 26, 33]
    utm[blunders] += np.array([[1.8, -0.6, 0.1], [0.0, 0.0, 2.5], [-3.1, 2.2, 0.0], [0.4, 0.9, -0.2]])
    lines = [
        "# survey control points: site frame (sx, sy, sz) -> UTM zone 33N (tx, ty, tz), metres",
        "# rows CP006, CP018, CP027 and CP034 carry gross errors on purpose",
        "id,sx,sy,sz,tx,ty,tz",
    ]
    for i in range(n):
        s, t = local[i], utm[i]
        lines.append(f"CP{i + 1:03d},{s[0]:.4f},{s[1]:.4f},{s[2]:.4f},{t[0]:.4f},{t[1]:.4f},{t[2]:.4f}")
    return "\n".join(lines) + "\n", truth


def control_points_2d(rng: np.random.Generator) -> tuple[str, Transform]:
    """25 points digitised on a scanned map (pixels) against their map coordinates (metres): a 2-D
    similarity, 0.3 m noise, 2 blunders."""
    n = 25
    pixels = rng.uniform(0, 4000, (n, 2))
    angle = np.radians(-3.2)
    rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    truth = Transform(rotation, np.array([350_120.0, 5_820_440.0]), 0.254)
    world = truth.apply(pixels) + rng.normal(0, 0.3, (n, 2))
    world[[4, 19]] += np.array([[25.0, -8.0], [-6.0, 30.0]])
    lines = ["# map digitising: pixel (sx, sy) -> metres (tx, ty); rows 5 and 20 are blunders", "sx,sy,tx,ty"]
    lines += [f"{p[0]:.2f},{p[1]:.2f},{w[0]:.3f},{w[1]:.3f}" for p, w in zip(pixels, world, strict=True)]
    return "\n".join(lines) + "\n", truth


def _ecef(lat_deg: np.ndarray, lon_deg: np.ndarray, height: np.ndarray) -> np.ndarray:
    """Geocentric (ECEF) coordinates on the GRS80 ellipsoid, metres."""
    a, f = 6378137.0, 1 / 298.257222101
    e2 = f * (2 - f)
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    n = a / np.sqrt(1 - e2 * np.sin(lat) ** 2)
    return np.column_stack(
        [
            (n + height) * np.cos(lat) * np.cos(lon),
            (n + height) * np.cos(lat) * np.sin(lon),
            (n * (1 - e2) + height) * np.sin(lat),
        ]
    )


def control_points_survey(rng: np.random.Generator) -> tuple[str, Transform]:
    """18 GNSS control points of a datum transformation (old geocentric frame -> new, a rigid Helmert: three
    shifts, three small rotations, no scale), ECEF metres, each with its own a-priori sigma (3-8 mm), and one
    blunder (a mistyped height: +0.12 m in Z on CP011)."""
    from ..core.estimators.helmert import ARCSEC

    n = 18
    lat = 52.4 + rng.uniform(-0.15, 0.15, n)
    lon = 13.1 + rng.uniform(-0.25, 0.25, n)
    old = _ecef(lat, lon, rng.uniform(30, 120, n))
    angles = np.array([0.81, -1.23, 2.37]) * ARCSEC  # position-vector rotations, arc-seconds
    ca, sa, cb, sb, cc, sc = (
        np.cos(angles[0]),
        np.sin(angles[0]),
        np.cos(angles[1]),
        np.sin(angles[1]),
        np.cos(angles[2]),
        np.sin(angles[2]),
    )
    rotation = (
        np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
        @ np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
        @ np.array([[cc, -sc, 0], [sc, cc, 0], [0, 0, 1]])
    )
    truth = Transform(rotation, np.array([-87.312, 12.904, 104.215]))  # rigid: the frames share their scale
    sigma = rng.choice([0.003, 0.005, 0.008], n)
    new = truth.apply(old) + rng.normal(0, 1, (n, 3)) * sigma[:, None]
    new[10, 2] += 0.12
    lines = [
        "# GNSS control points: old datum (sx, sy, sz) -> new datum (tx, ty, tz), geocentric metres;",
        "# sigma: a-priori standard deviation of each coordinate (m); CP011 carries a blunder on purpose",
        "id,sx,sy,sz,tx,ty,tz,sigma",
    ]
    for i in range(n):
        o, t = old[i], new[i]
        lines.append(f"CP{i + 1:03d},{o[0]:.4f},{o[1]:.4f},{o[2]:.4f},{t[0]:.4f},{t[1]:.4f},{t[2]:.4f},{sigma[i]:.3f}")
    return "\n".join(lines) + "\n", truth


def _surface(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Points and normals on an asymmetric, scan-like object: a bumpy ellipsoid with a flat base and a
    lug on one side (no symmetry, so a registration is unique). Units: metres, about 0.3 m across."""
    u = rng.uniform(0, 2 * np.pi, n)
    v = np.arccos(rng.uniform(-1, 1, n))
    bump = 1 + 0.08 * np.sin(3 * u) * np.sin(2 * v) + 0.05 * np.cos(5 * u + 1.0)
    radii = np.array([0.16, 0.11, 0.09])
    dirs = np.column_stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)])
    points = dirs * radii * bump[:, None]
    lug = rng.random(n) < 0.12
    centre = np.array([0.14, 0.05, 0.02])
    points[lug] = centre + 0.035 * dirs[lug]
    points[:, 2] = np.maximum(points[:, 2], -0.06)  # the flat base it stands on
    normals = dirs / radii  # the ellipsoid's normals: good enough for a synthetic scan
    normals[lug] = dirs[lug]
    normals[points[:, 2] <= -0.06] = [0.0, 0.0, -1.0]
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return points, normals


def _scan(points: np.ndarray, normals: np.ndarray, viewpoint: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The part of the surface a scanner at ``viewpoint`` sees (facing it), with 0.5 mm range noise."""
    to_view = viewpoint - points
    facing = np.einsum("ij,ij->i", normals, to_view) > 0.2 * np.linalg.norm(to_view, axis=1)
    seen = points[facing]
    return seen + rng.normal(0, 0.0005, seen.shape)


def _ply(points: np.ndarray, intensity: np.ndarray) -> bytes:
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment pointalign sample scan (synthetic)\n"
        f"element vertex {points.shape[0]}\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar intensity\nend_header\n"
    )
    record = np.zeros(points.shape[0], dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "u1")])
    record["x"], record["y"], record["z"] = points.T
    record["intensity"] = intensity
    return header.encode() + record.tobytes()


def scans(rng: np.random.Generator) -> tuple[bytes, bytes, Transform]:
    """Two partial, overlapping scans of the object from viewpoints 80 degrees apart; B is moved."""
    points, normals = _surface(rng, 60_000)
    a = _scan(points, normals, np.array([1.0, -0.4, 0.5]), rng)
    b_local = _scan(points, normals, np.array([-0.2, -1.0, 0.6]), rng)
    truth = Transform(_rotation([0.3, 0.2, 1.0], 48.0), np.array([0.21, -0.08, 0.05]))
    b = truth.apply(b_local)
    shade_a = np.clip(128 + 400 * a[:, 2], 0, 255).astype(np.uint8)
    shade_b = np.clip(128 + 400 * b_local[:, 2], 0, 255).astype(np.uint8)
    return _ply(a, shade_a), _ply(b, shade_b), truth


def _phase_samples() -> dict[str, bytes]:
    """Two 2-D laser scans of an apartment (the source turned 137 degrees from the target) and a grey
    image with its rotated, shifted copy: phase correlation's examples. Their own generator, so that the
    other samples keep their bytes."""
    import io

    from PIL import Image

    from ..io.transforms import format_matrix
    from .scenes import moved_image, sample_image, scan_pair

    rng = np.random.default_rng(SEED + 16)
    source, target, truth = scan_pair("rooms", 137.0, rng)
    image = sample_image(rng)
    moved, image_truth = moved_image(image, 28.0, (14.5, -9.25))

    def csv(points: np.ndarray) -> bytes:
        return ("x,y\n" + "".join(f"{x:.4f},{y:.4f}\n" for x, y in points)).encode()

    def png(pixels: np.ndarray) -> bytes:
        buffer = io.BytesIO()
        Image.fromarray(np.round(pixels * 255).astype(np.uint8)).save(buffer, format="PNG")
        return buffer.getvalue()

    return {
        "floor_scan_a.csv": csv(source),
        "floor_scan_b.csv": csv(target),
        "floor_scan_b_from_a_truth.txt": format_matrix(truth.matrix).encode(),
        "image_a.png": png(image),
        "image_b.png": png(moved),
        "image_b_from_a_truth.txt": format_matrix(image_truth.matrix).encode(),
    }


def write_sample_data(folder: str) -> list[str]:
    """Write every sample file into ``folder`` (created if needed); the same bytes on every run."""
    from ..io.transforms import format_matrix

    os.makedirs(folder, exist_ok=True)
    rng = np.random.default_rng(SEED)
    c3, t3 = control_points_3d(rng)
    c2, t2 = control_points_2d(rng)
    scan_a, scan_b, t_scan = scans(rng)
    contents = {
        "control_points_3d.csv": c3.encode(),
        "control_points_3d_truth.txt": format_matrix(t3.matrix).encode(),
        "control_points_2d.csv": c2.encode(),
        "control_points_2d_truth.txt": format_matrix(t2.matrix).encode(),
        "scan_a.ply": scan_a,
        "scan_b.ply": scan_b,
        # scan_b = T(scan_a's frame): aligning A onto B must recover this matrix.
        "scan_b_from_a_truth.txt": format_matrix(t_scan.matrix).encode(),
    }
    # its own generator, so that adding it left the other files' bytes unchanged
    survey, t_survey = control_points_survey(np.random.default_rng(SEED + 13))
    contents["control_points_survey.csv"] = survey.encode()
    contents["control_points_survey_truth.txt"] = format_matrix(t_survey.matrix).encode()
    contents.update(_phase_samples())
    # the README's batch example: outputs into the repository's out/ folder (paths are relative to the manifest)
    contents["manifest.csv"] = (
        b"name,source,target,pairs,transform_out,max_rmse,ransac,threshold\n"
        b"control points,,,control_points_3d.csv,../out/T_control.txt,0.02,true,0.05\n"
        b"sample scans,scan_a.ply,scan_b.ply,,../out/T_scans.txt,0.002,,\n"
    )
    written = []
    for name in FILES:
        path = os.path.join(folder, name)
        with open(path, "wb") as handle:
            handle.write(contents[name])
        written.append(path)
    from .trajectories import write_sample_trajectories

    written += write_sample_trajectories(folder)
    return written
