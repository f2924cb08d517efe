"""The interoperability matrix: every cloud format pointalign writes, written through the CLI (``apply`` with an
identity or a move into UTM), read back by every reader a user has here (Open3D's legacy ``io`` and tensor ``t.io``,
trimesh, plyfile, laspy, pye57, numpy, and pointalign itself). Each reader gets the points pointalign wrote, to the
precision of the layout written (float32, float64, LAS integers at their scale, OBJ's eight decimals); where a
layout cannot hold the moved points (STL, GLB: float32 only), pointalign says so on stderr."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform
from pointalign.io.clouds.formats import read_cloud

UTM = np.array([512345.678, 4101234.567, 123.456])
N = 120


def _source_points() -> np.ndarray:
    rng = np.random.default_rng(24)
    return rng.uniform(-5.0, 5.0, (N, 3))


def _faces() -> np.ndarray:
    return np.array([[i, i + 1, i + 2] for i in range(0, N - 2, 3)], dtype=np.int32)


def _write_ply32(path: Path, points: np.ndarray, faces: np.ndarray | None = None) -> Path:
    """A float32 binary PLY scan, as scanners and Open3D write them."""
    header = f"ply\nformat binary_little_endian 1.0\nelement vertex {len(points)}\n"
    header += "property float x\nproperty float y\nproperty float z\n"
    body = points.astype("<f4").tobytes()
    if faces is not None:
        header += f"element face {len(faces)}\nproperty list uchar int vertex_indices\n"
        record = np.empty(len(faces), dtype=[("n", "u1"), ("v", "<i4", (3,))])
        record["n"], record["v"] = 3, faces
        body += record.tobytes()
    path.write_bytes((header + "end_header\n").encode() + body)
    return path


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    folder = tmp_path_factory.mktemp("interop")
    points = _source_points()
    csv = folder / "scan64.csv"
    csv.write_text("x,y,z\n" + "".join(f"{x!r},{y!r},{z!r}\n" for x, y, z in points.tolist()))
    transforms = {}
    for name, translation in (("unit", np.zeros(3)), ("utm", UTM)):
        path = folder / f"{name}.txt"
        matrix = np.eye(4)
        matrix[:3, 3] = translation
        np.savetxt(path, matrix, fmt="%.17g")
        transforms[name] = path
    return {
        "float32": _write_ply32(folder / "scan32.ply", points),
        "float64": csv,
        "mesh": _write_ply32(folder / "mesh32.ply", points, _faces()),
        "transforms": transforms,
    }


# --- the readers: each returns (N, 3) float64 of what it read -------------------------------------------


def _open3d_legacy(path: Path) -> np.ndarray:
    import open3d as o3d

    if path.suffix in (".obj", ".glb", ".stl"):
        return np.asarray(o3d.io.read_triangle_mesh(str(path)).vertices, dtype=np.float64)
    return np.asarray(o3d.io.read_point_cloud(str(path)).points, dtype=np.float64)


def _open3d_tensor(path: Path) -> np.ndarray:
    import open3d as o3d

    return o3d.t.io.read_point_cloud(str(path)).point.positions.numpy().astype(np.float64)


def _trimesh(path: Path) -> np.ndarray:
    import trimesh

    loaded = trimesh.load(str(path), process=False)
    if isinstance(loaded, trimesh.Scene):
        return np.vstack([g.vertices for g in loaded.dump()]).astype(np.float64)
    return np.asarray(loaded.vertices, dtype=np.float64)


def _plyfile(path: Path) -> np.ndarray | None:
    try:
        import plyfile
    except ImportError:  # the test extra installs it; without it this one reader is left out
        return None
    vertex = plyfile.PlyData.read(str(path))["vertex"]
    return np.column_stack([vertex[a] for a in "xyz"]).astype(np.float64)


def _laspy(path: Path) -> np.ndarray:
    import laspy

    las = laspy.read(str(path))
    return np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)])


def _pye57(path: Path) -> np.ndarray:
    import pye57

    data = pye57.E57(str(path)).read_scan(0, ignore_missing_fields=True)
    return np.column_stack([data["cartesianX"], data["cartesianY"], data["cartesianZ"]])


def _numpy(path: Path) -> np.ndarray:
    if path.suffix == ".npy":
        return np.load(path, allow_pickle=False)[:, :3].astype(np.float64)
    if path.suffix == ".csv":
        return np.loadtxt(path, delimiter=",", skiprows=1, usecols=(0, 1, 2))
    return np.loadtxt(path, usecols=(0, 1, 2))


def _pointalign(path: Path) -> np.ndarray:
    return read_cloud(str(path)).points


READERS = {
    "ply": (_open3d_legacy, _open3d_tensor, _trimesh, _plyfile, _pointalign),
    "pcd": (_open3d_legacy, _open3d_tensor, _pointalign),
    "xyz": (_open3d_legacy, _open3d_tensor, _numpy, _pointalign),
    "csv": (_numpy, _pointalign),
    "npy": (_numpy, _pointalign),
    "las": (_laspy, _pointalign),
    "laz": (_laspy, _pointalign),
    "e57": (_pye57, _pointalign),
    "obj": (_open3d_legacy, _trimesh, _pointalign),
    "glb": (_trimesh, _pointalign),
    "stl": (_open3d_legacy, _trimesh, _pointalign),
}
MESH_ONLY = ("stl",)  # written only with faces
FLOAT32_ONLY = ("glb", "stl")  # the format's vertices are float32
# Readers that hold coordinates in float32 whatever the file holds: at UTM pointalign's note names them
FLOAT32_READERS = {("xyz", "_open3d_tensor"): "open3d.t.io", ("obj", "_open3d_legacy"): "read_triangle_mesh"}


def _precision(path: Path, expected: np.ndarray) -> float:
    """The most a reader may differ from the float64 points pointalign moved, for the layout it wrote."""
    ext = path.suffix[1:]
    largest = float(np.abs(expected).max())
    if ext in ("las", "laz"):
        import laspy

        return float(np.max(laspy.read(str(path)).header.scales)) / 2 + np.spacing(largest)
    if ext == "obj":
        return 0.5e-8 + np.spacing(largest)  # trimesh writes eight decimals
    if ext == "e57":
        # pye57 writes float32 cartesian values about the scan's pose (pointalign: the rounded centre)
        local = float(np.abs(expected - np.round((expected.min(0) + expected.max(0)) / 2)).max())
        return float(np.spacing(np.float32(local))) + 2 * float(np.spacing(largest))
    if ext in FLOAT32_ONLY or (ext in ("ply", "pcd") and read_cloud(str(path)).coordinate_dtype.itemsize == 4):
        return float(np.spacing(np.float32(largest)))  # rounded to float32 (one step: pointalign's own rounding)
    return 2 * float(np.spacing(largest))  # float64: binary, or text in the shortest round-trip form


def _cases():
    for scale in ("unit", "utm"):
        for ext in READERS:
            # the source's coordinate type decides the layout of PLY and PCD only
            kinds = ("float32", "float64") if ext in ("ply", "pcd") else ("float32",)
            kinds = {"obj": ("float32", "mesh"), "stl": ("mesh",)}.get(ext, kinds)
            for kind in kinds:
                yield pytest.param(scale, kind, ext, id=f"{scale}-{kind}-{ext}")


@pytest.mark.parametrize(("scale", "kind", "ext"), list(_cases()))
def test_every_reader_reads_the_points_written(cli, sources, tmp_path, scale, kind, ext):
    source, transform = sources[kind], sources["transforms"][scale]
    out = tmp_path / f"moved.{ext}"
    run = cli("apply", transform, source, "-o", out)
    assert run.code == 0, run.err
    moved = Transform.from_matrix(np.loadtxt(transform)).apply(read_cloud(str(source)).points)
    tolerance = _precision(out, moved)
    for reader in READERS[ext]:
        read, limit = reader(out), tolerance
        if read is None:
            continue
        if ext == "obj" and kind != "mesh" and reader is _open3d_legacy:
            # Open3D reads no vertices from a face-less OBJ: pointalign says so
            assert read.shape[0] == 0 and "no vertices" in run.err
            continue
        assert read.shape == moved.shape, (reader.__name__, read.shape)
        if (ext, reader.__name__) in FLOAT32_READERS:
            limit = max(tolerance, float(np.spacing(np.float32(np.abs(moved).max()))))
            if scale == "utm":
                assert FLOAT32_READERS[ext, reader.__name__] in run.err and ".ply or .las" in run.err
        error = float(np.abs(read - moved).max())
        assert error <= limit, (reader.__name__, error, limit)
    if scale == "utm" and ext in FLOAT32_ONLY:
        # float32 rounds UTM coordinates to 0.25-0.5 m: pointalign says so and names the formats that keep them
        assert "stores float32 coordinates" in run.err and "write .ply or .pcd" in run.err
        assert tolerance > 0.1


@pytest.mark.parametrize("kind", ["float32", "float64"])
def test_pcd_at_utm_is_read_by_open3d_legacy_not_as_zeros(cli, sources, tmp_path, kind):
    """Issue #24: a float64 PCD used to be written binary, which open3d.io.read_point_cloud returns as zeros.
    float64 PCD is now ascii (both Open3D readers read it exactly), and a note says why."""
    import open3d as o3d

    out = tmp_path / "moved.pcd"
    run = cli("apply", sources["transforms"]["utm"], sources[kind], "-o", out)
    assert run.code == 0, run.err
    head = out.read_bytes()[:400]
    assert b"SIZE 8 8 8" in head and b"\nDATA ascii\n" in head
    assert "written as ascii PCD" in run.err and "read_point_cloud" in run.err and ".ply or .las" in run.err
    points = np.asarray(o3d.io.read_point_cloud(str(out)).points)
    expected = read_cloud(str(sources[kind])).points + UTM
    np.testing.assert_array_equal(points, expected)


def test_float32_pcd_stays_binary_without_a_note(cli, sources, tmp_path):
    out = tmp_path / "same.pcd"
    run = cli("apply", sources["transforms"]["unit"], sources["float32"], "-o", out)
    assert run.code == 0, run.err
    assert b"\nDATA binary\n" in out.read_bytes()[:400] and b"SIZE 4 4 4" in out.read_bytes()[:400]
    assert "ascii PCD" not in run.err


def test_pcd_ascii_keeps_every_attribute_and_reads_back(tmp_path):
    """The ascii layout holds the attributes the binary one held: scalars, vectors (COUNT 3), packed colour."""
    from pointalign.io.clouds.cloud import Cloud
    from pointalign.io.clouds.formats import cloud_bytes

    rng = np.random.default_rng(1)
    points = rng.uniform(-1, 1, (50, 3)) + UTM
    attributes = {
        "intensity": rng.integers(0, 65535, 50).astype(np.uint16),
        "normal": rng.normal(size=(50, 3)).astype(np.float32),
        "red": rng.integers(0, 256, 50).astype(np.uint8),
        "green": rng.integers(0, 256, 50).astype(np.uint8),
        "blue": rng.integers(0, 256, 50).astype(np.uint8),
    }
    path = tmp_path / "a.pcd"
    path.write_bytes(cloud_bytes(str(path), Cloud(points, attributes)))
    assert b"\nDATA ascii\n" in path.read_bytes()[:400]
    back = read_cloud(str(path))
    np.testing.assert_array_equal(back.points, points)
    for name, values in attributes.items():
        np.testing.assert_array_equal(back.attributes[name], values)
    assert io.BytesIO(path.read_bytes()).read().count(b"\n") == 11 + 50
