"""Hostile input II (issue #25), the readers: E57, trajectories, FIFOs, images, meshes and PTS, the library's
arrays. Every case is exit 2 naming the file (and the line, column or scan), within bounded time and memory."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from .conftest import REPO, SAMPLE_DATA

GROUNDTRUTH = SAMPLE_DATA / "trajectory_groundtruth.txt"
ESTIMATE = SAMPLE_DATA / "trajectory_estimate.txt"


def _process(*args: object, timeout: float = 60, limit_bytes: int | None = None) -> subprocess.CompletedProcess:
    """``python -m pointalign`` in its own process, killed after ``timeout`` s (a regression that hangs fails
    the test instead of hanging it), optionally under an address-space limit."""

    def limit() -> None:
        if limit_bytes is not None:
            import resource

            resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))

    return subprocess.run(
        [sys.executable, "-m", "pointalign", *[str(a) for a in args]],
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=limit,
    )


# -- FIFOs: one check where every reader opens a file -----------------------------------------------------------


_FIFO_NAMES = {"trajectory": "est.txt", "trajectory-second": "gt.tum", "cloud": "c.csv", "info": "f.txt"}


@pytest.mark.parametrize("use", [*_FIFO_NAMES, "init-poses"])
def test_a_fifo_is_refused_not_waited_on(tmp_path, use):
    fifo = tmp_path / _FIFO_NAMES.get(use, "poses.json")
    os.mkfifo(fifo)  # no writer: a plain open() blocks for ever
    scans = sorted((SAMPLE_DATA / "scans").glob("*.ply"))[:2]
    args = {
        "trajectory": ("align", fifo, GROUNDTRUTH),
        "trajectory-second": ("align", ESTIMATE, fifo),
        "cloud": ("align", fifo, SAMPLE_DATA / "scan_a.ply"),
        "info": ("info", fifo),
        "init-poses": ("register", *scans, "--init-poses", fifo, "-o", tmp_path / "merged.ply"),
    }[use]
    run = _process(*args, timeout=30)
    assert run.returncode == 2, run.stderr
    assert f"{fifo}: not a regular file (FIFO)" in run.stderr, run.stderr


def test_no_reader_opens_an_input_with_plain_open():
    """Inputs are opened by io.files.open_regular (through read_bytes, read_head): a builtin ``open`` for reading
    elsewhere would block on a FIFO. Writers open their own temporary files, and /proc is the kernel's."""
    offenders = []
    for path in (REPO / "src" / "pointalign").rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "open"):
                continue
            mode = (
                node.args[1] if len(node.args) > 1 else next((k.value for k in node.keywords if k.arg == "mode"), None)
            )
            writes = isinstance(mode, ast.Constant) and any(c in str(mode.value) for c in "wax+")
            first = node.args[0]
            own_temporary = isinstance(first, ast.Name) and first.id == "temporary"
            kernel = isinstance(first, ast.Constant) and str(first.value).startswith("/proc/")
            if not writes and not own_temporary and not kernel:
                offenders.append(f"{path.relative_to(REPO)}:{node.lineno}")
    assert offenders == []


# -- trajectories ----------------------------------------------------------------------------------------------


def _edited(tmp_path: Path, name: str, row: int, column: int, value: str, source: Path = ESTIMATE) -> Path:
    """``source`` with the cell at data row ``row`` (0-based), ``column`` (0-based) replaced by ``value``."""
    lines = source.read_text().splitlines()
    data = [k for k, line in enumerate(lines) if line.strip() and not line.startswith("#")]
    cells = lines[data[row]].split()
    cells[column] = value
    lines[data[row]] = " ".join(cells)
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_100_mb_line_is_refused_before_it_is_split(tmp_path):
    path = tmp_path / "long.txt"
    first = GROUNDTRUTH.read_text().splitlines()[1]
    with open(path, "w") as handle:
        handle.write(first + "\n" + "1 " * 50_000_000 + "\n")
    run = _process("align", path, GROUNDTRUTH, limit_bytes=1 << 30)  # today: 2 GB of cells
    assert run.returncode == 2, run.stderr[-2000:]
    assert f"{path}: line 2: longer than 1048576 bytes" in run.stderr, run.stderr[-2000:]


@pytest.mark.parametrize(("column", "value", "label"), [(1, "1e308", "tx"), (3, "1e200", "tz"), (2, "-1e200", "ty")])
def test_huge_positions_name_file_line_and_column(cli, tmp_path, column, value, label):
    path = _edited(tmp_path, "est.txt", 4, column, value)
    run = cli("align", path, GROUNDTRUTH)
    assert run.code == 2, run.err
    assert f"{path}: line 6, column {column + 1} ({label}): '{value}' is beyond" in run.err, run.err


def test_huge_kitti_translation_names_file_line_and_column(cli, tmp_path):
    rows = [[1, 0, 0, float(i), 0, 1, 0, 0.5 * i, 0, 0, 1, 0] for i in range(40)]
    good = tmp_path / "gt.kitti"
    good.write_text("\n".join(" ".join(repr(float(v)) for v in row) for row in rows) + "\n")
    rows[25][7] = "1e308"  # type: ignore[call-overload]
    bad = tmp_path / "est.kitti"
    bad.write_text("\n".join(" ".join(str(v) for v in row) for row in rows) + "\n")
    run = cli("align", bad, good)
    assert run.code == 2, run.err
    assert f"{bad}: line 26, column 8 (t1): '1e308' is beyond" in run.err, run.err


def test_huge_quaternions_are_refused_without_overflow_warnings(tmp_path):
    """Decided: a quaternion component beyond ±1e50 (the coordinates' limit) is damage, refused with its place,
    rather than normalised into an orientation nobody wrote."""
    path = _edited(tmp_path, "est.txt", 30, 5, "1e200")  # after the sniffed lines: the reader must catch it
    for extra in ((), ("--format", "tum")):
        run = _process("align", path, GROUNDTRUTH, "--ape-part", "rotation", *extra)
        assert run.returncode == 2, run.stderr
        assert f"{path}: line 32, column 6 (qy): '1e200' is beyond" in run.stderr, run.stderr
        assert "Warning" not in run.stderr and "overflow" not in run.stderr, run.stderr


def test_large_but_sane_values_still_read(cli, tmp_path):
    path = _edited(tmp_path, "est.txt", 4, 1, "1e49")  # within the limit: read (and a poor fit, exit 0 or 3)
    run = cli("info", path, "--json")
    assert run.code == 0, run.err


# -- meshes and PTS --------------------------------------------------------------------------------------------

_FOUR = b"0 0 0\n1 0 0\n0 1 0\n5 5 5\n"


@pytest.mark.parametrize(
    ("name", "content", "fragment"),
    [
        ("zero.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "line 4: an OBJ index of 0"),
        ("zero_uv.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/0 2/1 3/1\n", "line 5: an OBJ index of 0"),
        ("many.off", b"OFF\n4 9 0\n" + _FOUR + b"3 0 1 2\n", "declare 4 vertices and 9 faces, the file holds 5"),
        ("short.off", b"OFF\n4 1 0\n" + _FOUR + b"3 0 1\n", "line 7: an OFF face of 3 indices (found 2)"),
        ("two.off", b"OFF\n4 1 0\n" + _FOUR + b"2 0 1\n", "line 7: an OFF face of 2 indices"),
        ("word.off", b"OFF\n4 1 0\n" + _FOUR + b"x 0 1 2\n", "line 7: an OFF face starts with its count"),
    ],
)
def test_damaged_meshes_exit_2(cli, tmp_path, name, content, fragment):
    path = tmp_path / name
    path.write_bytes(content)
    run = cli("info", path)
    assert run.code == 2, (run.code, run.out, run.err)
    assert f"{path}: " in run.err and fragment in run.err, run.err


@pytest.mark.parametrize("ext", ["obj", "off"])
def test_loose_vertices_are_points_with_a_note(cli, tmp_path, rng, ext):
    vertices = rng.uniform(-1, 1, size=(400, 3))
    faces = np.arange(300).reshape(100, 3)
    path = tmp_path / f"m.{ext}"
    rows = [" ".join(repr(float(v)) for v in row) for row in vertices]
    if ext == "obj":
        text = "".join(f"v {r}\n" for r in rows) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces)
    else:
        text = "OFF\n400 100 0\n" + "".join(f"{r}\n" for r in rows) + "".join(f"3 {a} {b} {c}\n" for a, b, c in faces)
    path.write_text(text)
    info = cli("info", path, "--json")
    assert info.code == 0, info.err
    document = json.loads(info.out)
    assert document["points"] == 400 and document["loose_vertices"] == 100  # OBJ: trimesh dropped them before
    run = cli("align", path, path, "--pairing", "nearest", "--json")
    assert run.code == 0, run.err
    note = f"{path}: 100 of 400 vertices belong to no face: taken as points too"
    assert note in json.loads(run.out)["warnings"]
    moved = cli("apply", SAMPLE_DATA / "scan_b_from_a_truth.txt", path, "-o", tmp_path / "out.ply")
    assert moved.code == 0 and note in moved.err, moved.err


def _pts(*scans: tuple[int, int]) -> bytes:
    """A PTS file of scans, each (the count its line says, the rows it holds)."""
    out, k = [], 0
    for said, rows in scans:
        out.append(f"{said}")
        for _ in range(rows):
            out.append(f"{k} {k % 3} {k % 5} 7 10 20 30")
            k += 1
    return ("\n".join(out) + "\n").encode()


@pytest.mark.parametrize(
    ("scans", "fragment"),
    [
        (((3, 2), (2, 3)), "line 1: the PTS count of scan 1 of 2 says 3 points, found 2 rows before the next"),
        (((2, 2), (3, 2), (1, 2)), "line 4: the PTS count of scan 2 of 3 says 3 points, found 2 rows before the next"),
        (((5, 2),), "line 1: the PTS point count says 5 points, found 2 rows"),
    ],
)
def test_pts_counts_that_lie_exit_2(cli, tmp_path, scans, fragment):
    path = tmp_path / "lie.pts"
    path.write_bytes(_pts(*scans))
    run = cli("info", path)
    assert run.code == 2, (run.code, run.out, run.err)
    assert f"{path}: {fragment}" in run.err, run.err


@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_pts_with_a_byte_order_mark_is_read(cli, tmp_path, newline):
    path = tmp_path / "bom.pts"
    path.write_bytes(b"\xef\xbb\xbf" + _pts((2, 2), (3, 3)).replace(b"\n", newline.encode()))
    run = cli("info", path, "--json")
    assert run.code == 0, run.err
    document = json.loads(run.out)
    assert document["points"] == 5
    assert {a["name"] for a in document["attributes"]} == {"intensity", "red", "green", "blue"}


# -- the library's arrays --------------------------------------------------------------------------------------


def _pair(rng):
    x = rng.normal(size=(30, 3))
    return x, x + 1.0


@pytest.mark.parametrize("which", ["source", "target", "weights"])
@pytest.mark.parametrize("function", ["fit", "ransac"])
def test_complex_arrays_are_refused_naming_the_argument(rng, which, function):
    import pointalign

    x, y = _pair(rng)
    arguments = {"source": x, "target": y, "weights": np.ones(30)}
    arguments[which] = arguments[which] + 1e-3j
    extra = {"threshold": 0.1} if function == "ransac" else {}
    with pytest.raises(pointalign.InputError, match=rf"^{which}: complex numbers"):
        getattr(pointalign, function)(arguments["source"], arguments["target"], weights=arguments["weights"], **extra)


@pytest.mark.parametrize("pairs", [False, True])
def test_align_refuses_complex_arrays(rng, pairs):
    import pointalign

    x, y = _pair(rng)
    with pytest.raises(pointalign.InputError, match=r"^source: complex numbers"):
        if pairs:
            pointalign.align(np.hstack([x, y]) * (1 + 0j))
        else:
            pointalign.align(x * (1 + 0j), y, pairing="index")


@pytest.mark.parametrize("function", ["fit", "ransac"])
def test_huge_weights_are_refused_as_weights(rng, function):
    import pointalign

    x, y = _pair(rng)
    weights = np.ones(30)
    weights[3] = 1e308
    extra = {"threshold": 0.1} if function == "ransac" else {}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an overflow warning on the way is a failure too
        with pytest.raises(pointalign.InputError, match=r"^weight of pair 3 is 1e\+308: weights are relative"):
            getattr(pointalign, function)(x, y, weights=weights, **extra)


def test_huge_weights_in_a_file_name_line_and_column(cli, tmp_path, rng):
    x, y = _pair(rng)
    weights = np.ones(30)
    weights[3] = 1e308
    path = tmp_path / "pairs.csv"
    np.savetxt(path, np.hstack([x, y, weights[:, None]]), delimiter=",", header="sx,sy,sz,tx,ty,tz,weight", comments="")
    run = cli("align", path)
    assert run.code == 2, run.err
    assert f"{path}: line 5, column 7 (weight): weights must be >= 0 and at most 1e+100" in run.err, run.err


# -- images (--pairing phase) ----------------------------------------------------------------------------------


@pytest.mark.parametrize("shift", [(0, 0), (7, -4)])
def test_an_image_against_itself_or_shifted_is_found_with_a_sharp_pulse(cli, tmp_path, shift):
    from PIL import Image

    pixels = np.asarray(Image.open(SAMPLE_DATA / "image_a.png"))
    target = tmp_path / "moved.png"
    Image.fromarray(np.roll(pixels, (shift[1], shift[0]), axis=(0, 1))).save(target)  # x = column, y = row
    run = cli("align", SAMPLE_DATA / "image_a.png", target, "--pairing", "phase", "--json")
    assert run.code == 0, run.err
    document = json.loads(run.out)
    assert document["pairing_detail"]["phase_peak"] > 0.99
    np.testing.assert_allclose(document["transform"]["rotation"], np.eye(2), atol=1e-12)
    np.testing.assert_allclose(document["transform"]["translation"], shift, atol=1e-3)


def _truth(path: Path) -> np.ndarray:
    return np.loadtxt(path)


@pytest.mark.long
def test_two_8000_pixel_images_register_on_a_reduced_copy_in_bounded_memory(tmp_path):
    from PIL import Image

    size = 7999
    scale = size / 256  # the sample images, enlarged: the truth scales with them (pixel centres at 0, 1, ...)
    paths = []
    for name in ("image_a", "image_b"):
        path = tmp_path / f"big_{name}.png"
        Image.open(SAMPLE_DATA / f"{name}.png").resize((size, size), Image.BILINEAR).save(path)
        paths.append(path)
    run = _process("align", *paths, "--pairing", "phase", "--json", timeout=300, limit_bytes=2 << 30)
    assert run.returncode == 0, run.stderr[-2000:]
    document = json.loads(run.stdout)
    assert document["pairing_detail"]["phase_reduced_by"] == 16
    assert any("reduced 16 times" in w and "262,144" in w for w in document["warnings"]), document["warnings"]
    truth = _truth(SAMPLE_DATA / "image_b_from_a_truth.txt")
    rotation, translation = truth[:2, :2], truth[:2, 2]
    centre = np.full(2, (scale - 1) / 2)  # x_big = s (x + 1/2) - 1/2
    expected = scale * translation + centre - rotation @ centre
    found = np.array(document["transform"]["matrix"])
    angle = np.degrees(np.arctan2(found[1, 0], found[0, 0]) - np.arctan2(rotation[1, 0], rotation[0, 0]))
    assert abs(angle) < 0.5
    assert np.linalg.norm(found[:2, 2] - expected) < 16, (found[:2, 2], expected)


# -- E57 -------------------------------------------------------------------------------------------------------

_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


@pytest.fixture
def e57_base(tmp_path, rng) -> bytes:
    pytest.importorskip("pye57")
    from .e57_files import write_e57

    points = rng.uniform(-1, 1, size=(200, 3))
    return write_e57(tmp_path / "base.e57", [("north", points, _IDENTITY, np.array([1.0, 2.0, 3.0]))]).read_bytes()


def _hostile(tmp_path: Path, base: bytes, name: str, old: str, new: str) -> Path:
    from .e57_files import with_xml

    def edit(xml: str) -> str:
        assert old in xml, old
        return xml.replace(old, new, 1)

    path = tmp_path / name
    path.write_bytes(with_xml(base, edit))
    return path


def test_a_rewritten_but_honest_e57_still_reads(cli, tmp_path, e57_base):
    path = _hostile(tmp_path, e57_base, "same.e57", 'recordCount="200"', 'recordCount="200"')
    run = cli("info", path, "--json")
    assert run.code == 0, run.err
    assert json.loads(run.out)["points"] == 200


@pytest.mark.parametrize("declared", [201, 10**6, 10**7, 3 * 10**8, 10**9])
def test_e57_point_counts_beyond_the_binary_section_exit_2(tmp_path, e57_base, declared):
    path = _hostile(tmp_path, e57_base, "lie.e57", 'recordCount="200"', f'recordCount="{declared}"')
    run = _process("info", path, limit_bytes=3 << 29)  # 1.5 GB: today 1e9 declared points take 7.5 GB
    assert run.returncode == 2, run.stderr
    assert f"{path}: scan 1 ('north')" in run.stderr, run.stderr
    assert f"declares {declared} points" in run.stderr, run.stderr


def test_e57_count_lie_of_a_second_scan_names_it(cli, tmp_path, rng):
    pytest.importorskip("pye57")
    from .e57_files import with_xml, write_e57

    scans = [(n, rng.uniform(-1, 1, size=(150, 3)), _IDENTITY, np.zeros(3)) for n in ("north", "south")]
    base = write_e57(tmp_path / "two.e57", scans).read_bytes()

    def edit(xml: str) -> str:
        first = xml.index('recordCount="150"')
        second = xml.index('recordCount="150"', first + 1)
        return xml[:second] + 'recordCount="151"' + xml[second + len('recordCount="150"') :]

    path = tmp_path / "lie.e57"
    path.write_bytes(with_xml(base, edit))
    run = cli("info", path)
    assert run.code == 2, run.err
    assert f"{path}: scan 2 ('south'): the XML declares 151 points, its binary section holds 150" in run.err


@pytest.mark.parametrize("value", ["inf", "INF", "-Infinity", "nan", "abc", "1e400"])
def test_e57_pose_translations_that_are_not_finite_exit_2(cli, tmp_path, e57_base, value):
    path = _hostile(tmp_path, e57_base, "pose.e57", '<x type="Float">1</x>', f'<x type="Float">{value}</x>')
    run = cli("info", path)
    assert run.code == 2, run.err
    assert f"{path}: scan 1 ('north'): the pose's translation x is {value!r}, not a finite number" in run.err


def test_e57_zero_quaternion_exit_2_and_nothing_written(cli, tmp_path, e57_base):
    path = _hostile(tmp_path, e57_base, "zero.e57", '<w type="Float">1</w>', '<w type="Float"/>')
    out = tmp_path / "out.e57"
    run = cli("apply", SAMPLE_DATA / "scan_b_from_a_truth.txt", path, "-o", out)  # today: exit 70, LinAlgError
    assert run.code == 2, run.err
    assert f"{path}: scan 1 ('north'): the pose's rotation quaternion is zero" in run.err
    assert not out.exists()


@pytest.mark.parametrize("depth", [30_000, 100_000])
def test_deeply_nested_e57_xml_is_refused_fast(tmp_path, e57_base, depth):
    nested = '<a type="Structure">' * depth + "</a>" * depth
    path = _hostile(tmp_path, e57_base, "deep.e57", '<coordinateMetadata type="String"/>', nested)
    run = _process("info", path, timeout=30)  # today: 12 s at 30,000, no end at 100,000
    assert run.returncode == 2, run.stderr
    assert f"{path}: the E57 XML section nests more than 64 levels" in run.stderr


def test_e57_xml_larger_than_the_bound_is_refused(cli, tmp_path, e57_base, monkeypatch):
    from pointalign.io.clouds.survey_formats import e57_guard

    path = tmp_path / "big.e57"
    path.write_bytes(e57_base)
    monkeypatch.setattr(e57_guard, "MAX_XML_BYTES", 2048)  # the base's XML is about 3 kB
    run = cli("info", path)
    assert run.code == 2, run.err
    assert "the E57 XML section is" in run.err and "more than 2048 bytes" in run.err, run.err


def test_e57_doctype_is_refused(cli, tmp_path, e57_base):
    entities = '<!DOCTYPE e57Root [<!ENTITY a "aaaaaaaaaa">]>\n<e57Root'
    path = _hostile(tmp_path, e57_base, "dtd.e57", "<e57Root", entities)
    run = cli("info", path)
    assert run.code == 2 and "declares a DTD or entities" in run.err, run.err


def test_e57_count_lie_with_pairing_index_is_an_input_error(cli, tmp_path, e57_base):
    """The harness's case: a scan read with fewer real points than it declares, given with --pairing index,
    ended as exit 1 (too few points); the file is the problem (exit 2, the scan named)."""
    honest = tmp_path / "honest.e57"
    honest.write_bytes(e57_base)
    lie = _hostile(tmp_path, e57_base, "lie.e57", 'recordCount="200"', 'recordCount="250"')
    run = cli("align", lie, honest, "--pairing", "index")
    assert run.code == 2, run.err
    assert f"{lie}: scan 1 ('north'): the XML declares 250 points" in run.err


def test_e57_fields_read_as_before(cli, tmp_path, rng):
    """Intensity, colours, the scan grid and invalid points, read by pointalign's own buffers (with the
    count check) as pye57's read_scan read them."""
    pye57 = pytest.importorskip("pye57")
    n = 120
    points = rng.uniform(-1, 1, size=(n, 3))
    invalid = np.zeros(n, dtype=np.int8)
    invalid[::10] = 1
    data = {f"cartesian{a}": np.ascontiguousarray(points[:, k]) for k, a in enumerate("XYZ")}
    data.update(
        intensity=rng.uniform(0, 1, n),
        colorRed=rng.integers(0, 256, n).astype(np.uint8),
        colorGreen=rng.integers(0, 256, n).astype(np.uint8),
        colorBlue=rng.integers(0, 256, n).astype(np.uint8),
        rowIndex=np.arange(n, dtype=np.uint16) // 10,
        columnIndex=np.arange(n, dtype=np.uint16) % 10,
        cartesianInvalidState=invalid,
    )
    path = tmp_path / "fields.e57"
    e57 = pye57.E57(str(path), mode="w")
    e57.write_scan_raw(data, name="fields", rotation=_IDENTITY, translation=np.zeros(3))
    e57.close()
    from pointalign.io.clouds.formats import read_cloud

    cloud = read_cloud(str(path))
    valid = invalid == 0
    assert cloud.count == int(valid.sum())
    np.testing.assert_allclose(cloud.points, points[valid], atol=1e-6)
    for name, field in (
        ("intensity", "intensity"),
        ("red", "colorRed"),
        ("row", "rowIndex"),
        ("column", "columnIndex"),
    ):
        np.testing.assert_allclose(cloud.attributes[name], data[field][valid], atol=1e-6)


@pytest.mark.parametrize("which", ["transform", "source"])
def test_library_apply_refuses_complex_arrays(rng, which):
    import pointalign

    x, _ = _pair(rng)
    transform, source = np.eye(4), x
    if which == "transform":
        transform = transform * (1 + 0j)
    else:
        source = source * (1 + 0j)
    with pytest.raises(pointalign.InputError, match=rf"^{which}: complex numbers"):
        pointalign.apply(transform, source)


def test_a_pcd_viewpoint_that_is_not_finite_names_the_file(cli, tmp_path):
    """Found by the fuzz (VIEWPOINT 0 0 1e400 ...): the message blamed --source-viewpoint, an option never given."""
    path = tmp_path / "vp.pcd"
    path.write_text(
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\n"
        "VIEWPOINT 0 0 1e400 1 0 0 0\nPOINTS 3\nDATA ascii\n0 0 0\n1 0 0\n0 1 0\n"
    )
    run = cli("align", path, path, "--pairing", "nearest", "-q")
    assert run.code == 2 and f"{path}: line 9: VIEWPOINT" in run.err and "--source-viewpoint" not in run.err


def test_a_csv_header_naming_a_column_twice_is_refused(cli, tmp_path):
    """Found by the fuzz (x,y,z,x): info said exit 0, apply to .ply exited 70 on the duplicate field."""
    path = tmp_path / "dup.csv"
    path.write_text("x,y,z,x\n1,2,3,4\n2,3,4,5\n3,1,2,3\n")
    run = cli("apply", SAMPLE_DATA / "scan_b_from_a_truth.txt", path, "-o", tmp_path / "out.ply")
    assert run.code == 2 and "line 1, column 4" in run.err and "'x' twice" in run.err
    assert not (tmp_path / "out.ply").exists()
