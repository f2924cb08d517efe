"""Cloud formats: write, read back (points and attributes), damaged files refused with exit 2."""

import numpy as np
import pytest

from pointalign import InputError
from pointalign.io.clouds.cloud import Cloud
from pointalign.io.clouds.formats import cloud_bytes, read_cloud
from pointalign.io.clouds.point_formats.pcd import lzf_decompress
from tests.conftest import SAMPLE_DATA

SAMPLE_TRUTH = SAMPLE_DATA / "scan_b_from_a_truth.txt"


def _cloud(rng, n=500, normals=True):
    points = rng.uniform(-5, 5, (n, 3))
    attributes = {
        "intensity": rng.uniform(0, 1, n).astype(np.float32),
        "red": rng.integers(0, 255, n).astype(np.uint8),
        "green": rng.integers(0, 255, n).astype(np.uint8),
        "blue": rng.integers(0, 255, n).astype(np.uint8),
    }
    if normals:
        nrm = rng.normal(size=(n, 3))
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        attributes.update(nx=nrm[:, 0], ny=nrm[:, 1], nz=nrm[:, 2])
    return Cloud(points, attributes)


def _write(tmp_path, name, cloud):
    path = tmp_path / name
    path.write_bytes(cloud_bytes(str(path), cloud))
    return path


@pytest.mark.parametrize("ext", ["ply", "pcd", "csv", "npy", "las", "laz"])
def test_round_trip_keeps_points_and_attributes(tmp_path, rng, ext):
    pytest.importorskip("laspy") if ext in ("las", "laz") else None
    cloud = _cloud(rng, normals=ext not in ("las", "laz"))
    back = read_cloud(str(_write(tmp_path, f"c.{ext}", cloud)))
    tolerance = 1e-7 if ext in ("las", "laz") else 0.0  # LAS stores integer multiples of 1e-7 for a 10 m extent
    assert back.count == cloud.count
    assert np.abs(back.points - cloud.points).max() <= tolerance + 1e-12
    for name in ("red", "green", "blue"):
        key = name if name in back.attributes else name.capitalize()
        if ext == "npy":
            continue
        stretch = 257 if ext in ("las", "laz") else 1  # LAS colours are 16-bit: 8-bit channels are stretched
        assert np.array_equal(
            np.asarray(back.attributes[key], dtype=np.int64), cloud.attributes[name].astype(np.int64) * stretch
        )
    if ext in ("ply", "pcd", "csv"):
        assert np.array_equal(back.attributes["intensity"].astype(np.float32), cloud.attributes["intensity"])
        assert back.normal_names() is not None


def test_text_formats_round_trip(tmp_path, rng):
    cloud = _cloud(rng, normals=False)
    for ext in ("xyz", "txt", "pts"):
        back = read_cloud(str(_write(tmp_path, f"c.{ext}", cloud)))
        assert np.array_equal(back.points, cloud.points) and back.count == cloud.count
        assert np.array_equal(back.attributes["column5"].astype(np.uint8), cloud.attributes["red"])


@pytest.mark.parametrize("ext", ["obj", "off", "stl", "glb", "gltf"])
def test_meshes_keep_vertices_and_faces(tmp_path, ext):
    trimesh = pytest.importorskip("trimesh")
    box = trimesh.creation.icosphere(subdivisions=2)
    path = tmp_path / f"m.{ext}"
    exported = box.export(file_type=ext)
    if isinstance(exported, dict):  # a .gltf with its buffers in files beside it, as trimesh writes by default
        for name, payload in exported.items():
            (tmp_path / name).write_bytes(payload)
        path = tmp_path / "model.gltf"
    else:
        path.write_bytes(exported.encode() if isinstance(exported, str) else exported)
    cloud = read_cloud(str(path))
    assert cloud.faces is not None and cloud.faces.shape[1] == 3
    out = tmp_path / f"out.{ext}"
    out.write_bytes(cloud_bytes(str(out), cloud.moved(cloud.points + 1.0, np.eye(3))))
    again = read_cloud(str(out))
    assert again.faces is not None and again.faces.shape[0] == cloud.faces.shape[0]
    assert np.allclose(np.sort(again.points, axis=0), np.sort(cloud.points + 1.0, axis=0), atol=1e-6)


@pytest.mark.parametrize("ext", ["obj", "off", "glb", "gltf"])
def test_clouds_without_faces_round_trip_through_mesh_formats(cli, tmp_path, rng, ext):
    cloud = _cloud(rng, normals=False)
    source = _write(tmp_path, "c.ply", cloud)
    (tmp_path / "T.txt").write_text("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    done = cli("apply", tmp_path / "T.txt", source, "-o", tmp_path / f"c.{ext}")
    assert done.code == 0
    lost = "intensity" if ext != "off" else "intensity, red, green, blue"
    assert f"{ext.upper()} cannot hold {lost}: not written" in done.err
    back = read_cloud(str(tmp_path / f"c.{ext}"))
    assert back.count == cloud.count and back.faces is None
    float32 = ext in ("glb", "gltf")  # glTF stores float32 positions; OBJ 8 decimals
    assert np.abs(back.points - cloud.points).max() <= (5e-6 if float32 else 1e-8)
    if ext != "off":
        for name in ("red", "green", "blue"):
            assert np.array_equal(back.attributes[name], cloud.attributes[name])


def test_2d_clouds_write_to_text_and_npy_and_refuse_3d_formats(cli, tmp_path, rng):
    source = tmp_path / "flat.csv"
    np.savetxt(source, rng.uniform(0, 1, (50, 2)), delimiter=",", header="x,y", comments="")
    (tmp_path / "T.txt").write_text("1 0 0.5\n0 1 0\n0 0 1\n")
    for ext in ("csv", "xyz", "npy"):
        assert cli("apply", tmp_path / "T.txt", source, "-o", tmp_path / f"out.{ext}").code == 0
        assert read_cloud(str(tmp_path / f"out.{ext}")).dimension == 2
    for ext in ("ply", "pcd", "obj"):
        run = cli("apply", tmp_path / "T.txt", source, "-o", tmp_path / f"out.{ext}")
        assert run.code == 2 and "holds 3-D points and this cloud is 2-D" in run.err
        assert not (tmp_path / f"out.{ext}").exists()


def test_a_glb_scene_of_several_meshes_reads_as_one(tmp_path):
    trimesh = pytest.importorskip("trimesh")
    sphere, box = trimesh.creation.icosphere(subdivisions=1), trimesh.creation.box()
    box.apply_translation([3.0, 0.0, 0.0])
    path = tmp_path / "scene.glb"
    path.write_bytes(trimesh.Scene([sphere, box]).export(file_type="glb"))
    cloud = read_cloud(str(path))
    assert cloud.count == len(sphere.vertices) + len(box.vertices)
    assert cloud.faces.shape == (len(sphere.faces) + len(box.faces), 3)
    assert cloud.points[:, 0].max() == pytest.approx(3.5)


def test_ply_ascii_and_big_endian_with_extra_elements(tmp_path):
    header = "ply\nformat {fmt} 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
    header += "property uchar quality\nelement range_grid 4\nproperty list uchar int vertex_indices\nend_header\n"
    ascii = header.format(fmt="ascii") + "0 0 0 5\n1 0 0 6\n0 1 0 7\n1 0\n0\n1 1\n1 2\n"
    (tmp_path / "a.ply").write_text(ascii)
    cloud = read_cloud(str(tmp_path / "a.ply"))
    assert cloud.points.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0]] and cloud.attributes["quality"].tolist() == [
        5,
        6,
        7,
    ]
    record = np.array(
        [(0, 0, 0, 5), (1, 0, 0, 6), (0, 1, 0, 7)], dtype=[("x", ">f4"), ("y", ">f4"), ("z", ">f4"), ("q", "u1")]
    )
    grid = b"\x01" + np.array([0], ">i4").tobytes() + b"\x00" + b"\x01" + np.array([1], ">i4").tobytes() + b"\x00"
    (tmp_path / "b.ply").write_bytes(header.format(fmt="binary_big_endian").encode() + record.tobytes() + grid)
    cloud = read_cloud(str(tmp_path / "b.ply"))
    assert cloud.points.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1, 0]] and cloud.info.format == "ply (binary_big_endian)"


def test_pcd_binary_compressed_written_by_open3d(tmp_path, rng):
    o3d = pytest.importorskip("open3d")
    points = rng.uniform(-1, 1, (300, 3))
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    path = tmp_path / "c.pcd"
    assert o3d.io.write_point_cloud(str(path), pc, compressed=True)
    assert b"binary_compressed" in path.read_bytes()[:400]
    cloud = read_cloud(str(path))
    assert cloud.info.format == "pcd (binary_compressed)" and np.allclose(cloud.points, points, atol=1e-6)


@pytest.mark.parametrize("compressed", [False, True])
def test_pcd_packed_rgb_unpacks_to_channels_and_open3d_reads_ours(tmp_path, rng, compressed):
    o3d = pytest.importorskip("open3d")
    points = rng.uniform(-1, 1, (200, 3))
    colours = rng.integers(0, 256, (200, 3))
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pc.colors = o3d.utility.Vector3dVector(colours / 255.0)
    path = tmp_path / "c.pcd"
    assert o3d.io.write_point_cloud(str(path), pc, compressed=compressed)
    cloud = read_cloud(str(path))
    assert "rgb" not in cloud.attributes
    read = np.column_stack([cloud.attributes[c] for c in ("red", "green", "blue")])
    assert np.array_equal(read, colours)
    ours = _write(tmp_path, "ours.pcd", cloud)
    assert b"FIELDS x y z rgb\n" in ours.read_bytes()[:300]
    assert np.array_equal(np.round(np.asarray(o3d.io.read_point_cloud(str(ours)).colors) * 255), colours)


@pytest.mark.parametrize("ext", ["ply", "pcd"])
@pytest.mark.parametrize("ascii", [False, True])
def test_open3d_reads_ours_and_we_read_open3ds_points_normals_colours(tmp_path, rng, ext, ascii):
    o3d = pytest.importorskip("open3d")
    points = rng.uniform(-1, 1, (100, 3))
    normals = rng.normal(size=(100, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    colours = rng.integers(0, 256, (100, 3))
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pc.normals, pc.colors = o3d.utility.Vector3dVector(normals), o3d.utility.Vector3dVector(colours / 255.0)
    theirs = tmp_path / f"o3d.{ext}"
    assert o3d.io.write_point_cloud(str(theirs), pc, write_ascii=ascii)
    cloud = read_cloud(str(theirs))
    assert np.allclose(cloud.points, points, atol=1e-6) and cloud.normal_names() is not None
    assert np.array_equal(np.column_stack([cloud.attributes[c] for c in ("red", "green", "blue")]), colours)
    back = o3d.io.read_point_cloud(str(_write(tmp_path, f"ours.{ext}", cloud)))
    assert np.allclose(np.asarray(back.points), points, atol=1e-6)
    assert back.has_normals() and np.allclose(np.asarray(back.normals), normals, atol=1e-6)
    assert np.array_equal(np.round(np.asarray(back.colors) * 255), colours)


def test_lzf_round_trip_of_a_known_stream():
    # "aaaaaaaaaa" as liblzf encodes it: a literal 'a', then a back reference of length 9 at distance 1.
    assert lzf_decompress(bytes([0, 97, 0xE0, 0, 0]), 10) == b"a" * 10
    with pytest.raises(ValueError):
        lzf_decompress(bytes([0, 97, 0xE0, 0, 5]), 10)


def test_moved_rotates_normals(rng):
    cloud = _cloud(rng, n=10)
    rotation = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    moved = cloud.moved(cloud.points @ rotation.T, rotation)
    before = np.column_stack([cloud.attributes[k] for k in ("nx", "ny", "nz")])
    after = np.column_stack([moved.attributes[k] for k in ("nx", "ny", "nz")])
    assert np.allclose(after, before @ rotation.T)
    assert np.array_equal(moved.attributes["intensity"], cloud.attributes["intensity"])


DAMAGED = {
    "empty.ply": (b"", "the file is empty"),
    "truncated.ply": (
        b"ply\nformat binary_little_endian 1.0\nelement vertex 10\nproperty float x\nproperty float y\n"
        b"property float z\nend_header\n" + b"\0" * 50,
        "the header promises 10 vertex records, the file holds 4",
    ),
    "short.ply": (
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        b"end_header\n0 0 0\n1 1 1\n",
        "the header promises 3 vertex records, the file holds 2",
    ),
    "noxyz.ply": (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float a\nend_header\n1\n", "no x, y, z"),
    "notply.ply": (b"hello\n", "not a PLY file"),
    "nan.ply": (
        b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n"
        b"end_header\n0 0 0\n1 nan 1\n",
        "line 9, column 2: coordinates (1.0, nan, 1.0) are not finite",
    ),
    "nan.csv": (b"id,x,y,z\na,0,0,0\nb,1,2,inf\n", "line 3, column 4: coordinates (1.0, 2.0, inf) are not finite"),
    "word.pcd": (
        b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\n"
        b"DATA ascii\n0 0 0\n\n1 x 1\n",
        "line 12, column 2: expected a number, found 'x'",
    ),
    "nan.pcd": (
        b"VERSION 0.7\nFIELDS i x y z\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\n"
        b"DATA ascii\n5 0 0 0\n5 1 1 nan\n",
        "line 11, column 4: coordinates (1.0, 1.0, nan) are not finite",
    ),
    "zero.ply": (
        b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        "no vertices",
    ),
    "truncated.pcd": (
        b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 5\nHEIGHT 1\nPOINTS 5\n"
        b"DATA binary\n" + b"\0" * 24,
        "the header promises 5 points, the file holds 2",
    ),
    "noheader.pcd": (b"1 2 3\n", "PCD header"),
    "garbage.las": (b"LASF" + b"\0" * 20, "cannot read the LAS file"),
    "empty.xyz": (b"\n\n", "the file is empty"),
    "bad.obj": (b"v 1 2\nf 1 2 3\n", "OBJ"),
}


@pytest.mark.parametrize("name", sorted(DAMAGED))
def test_damaged_clouds_exit_2_without_output(cli, tmp_path, name):
    content, fragment = DAMAGED[name]
    if name.endswith(".las"):
        pytest.importorskip("laspy")
    bad = tmp_path / name
    bad.write_bytes(content)
    good = tmp_path / "good.xyz"
    good.write_text("\n".join(f"{i} {i * i % 7} {i % 3}" for i in range(200)))
    out = tmp_path / "moved.ply"
    run = cli("align", bad, good, "-o", out)
    assert run.code == 2, run.err
    assert str(bad) in run.err and fragment.lower() in run.err.lower(), run.err
    assert not out.exists()
    with pytest.raises(InputError):
        read_cloud(str(bad))


def test_info_names_the_cloud_problem_not_the_pairs_layout(cli, tmp_path):
    cloud = tmp_path / "scan.csv"
    cloud.write_text("x,y,z\n1,2,3\n4,nan,6\n")
    run = cli("info", cloud)
    assert run.code == 2 and "line 3, column 2: coordinates (4.0, nan, 6.0) are not finite" in run.err
    pairs = tmp_path / "pairs.csv"
    pairs.write_text("sx,sy,sz,tx,ty,tz\n1,2,3,4,5,6\n1,2,x,4,5,6\n")
    run = cli("info", pairs)
    assert run.code == 2 and "line 3, column 3 (sz): expected a number, found 'x'" in run.err


def _mixed_faces_ply(binary: bool, last=(1, 4, 2)) -> bytes:
    """Five vertices, a quad and a triangle."""
    header = (
        f"ply\nformat {'binary_little_endian' if binary else 'ascii'} 1.0\nelement vertex 5\nproperty float x\n"
        "property float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode()
    vertices = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]], dtype="<f4")
    if not binary:
        rows = "\n".join(" ".join(str(v) for v in row) for row in vertices.astype(int))
        return header + f"{rows}\n4 0 1 2 3\n3 {' '.join(map(str, last))}\n".encode()
    quad = bytes([4]) + np.array([0, 1, 2, 3], "<i4").tobytes()
    return header + vertices.tobytes() + quad + bytes([3]) + np.array(last, "<i4").tobytes()


@pytest.mark.parametrize("binary", [False, True])
def test_ply_polygons_become_triangle_fans_and_bad_indices_are_refused(cli, tmp_path, binary):
    path = tmp_path / "mixed.ply"
    path.write_bytes(_mixed_faces_ply(binary))
    assert read_cloud(str(path)).faces.tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 2]]
    moved = tmp_path / "moved.ply"
    assert cli("apply", SAMPLE_TRUTH, path, "-o", moved).code == 0
    assert read_cloud(str(moved)).faces.shape == (3, 3)
    path.write_bytes(_mixed_faces_ply(binary, last=(1, 9, 2)))
    run = cli("info", path)
    assert run.code == 2 and "a face names vertex 9, but the file has 5 vertices" in run.err


@pytest.mark.parametrize("ext", ["pcd", "glb", "obj"])
def test_16_bit_las_colours_become_8_bit_where_formats_hold_8(tmp_path, rng, ext):
    red = np.full(50, 65535, np.uint16)
    cloud = Cloud(rng.uniform(0, 1, (50, 3)), {"red": red, "green": red // 255 * 10, "blue": np.zeros(50, np.uint16)})
    back = read_cloud(str(_write(tmp_path, f"c.{ext}", cloud)))
    assert back.attributes["red"].tolist() == [255] * 50 and back.attributes["green"].tolist() == [10] * 50


def test_float_colours_are_reported_not_written_as_zeros_to_8_bit_formats(cli, tmp_path, rng):
    half = np.full(50, 0.5, np.float32)  # colours in 0..1, as some PLY writers store them
    source = _write(tmp_path, "c.ply", Cloud(rng.uniform(0, 1, (50, 3)), {"red": half, "green": half, "blue": half}))
    (tmp_path / "T.txt").write_text("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    run = cli("apply", tmp_path / "T.txt", source, "-o", tmp_path / "c.glb")
    assert run.code == 0 and "GLB cannot hold red, green, blue: not written" in run.err
    assert "red" not in read_cloud(str(tmp_path / "c.glb")).attributes
    pcd = read_cloud(str(_write(tmp_path, "c.pcd", read_cloud(str(source)))))
    assert np.array_equal(pcd.attributes["red"], half)  # PCD keeps them as a float field


@pytest.mark.parametrize(("ext", "kept"), [("ply", False), ("npy", False), ("csv", True)])
def test_a_text_id_is_reported_where_the_format_has_no_place_for_it(cli, tmp_path, ext, kept):
    source = tmp_path / "ids.csv"
    source.write_text("id,x,y,z,i\na,1,2,3,4\nb,4,5,6,7\nc,7,8,9,1\n")
    (tmp_path / "T.txt").write_text("1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    run = cli("apply", tmp_path / "T.txt", source, "-o", tmp_path / f"out.{ext}")
    assert run.code == 0
    assert ("cannot hold id" in run.err) is not kept
