"""Issue #25, "valid inputs refused": files a user of Open3D, PDAL or CloudCompare would expect read, in the
variations exporters write (docs/hostile-input.md, "Variants that are read"), from the CLI. Each case is a
small cloud of 200 points (or a transform) written the way the case says; ``info`` (or ``apply``) must read it."""

from __future__ import annotations

import json

import numpy as np
import pytest

POINTS = np.random.default_rng(0).uniform(0, 1, (200, 3))
T = np.array([[0.0, -1.0, 0.0, 0.1], [1.0, 0.0, 0.0, 0.2], [0.0, 0.0, 1.0, 0.3], [0.0, 0.0, 0.0, 1.0]])
VERTEX = ["element vertex 200", "property float x", "property float y", "property float z"]


def _rows(separator: str = " ", number: str = "{:.6f}", end: str = "") -> str:
    return "".join(separator.join(number.format(v) for v in p) + end + "\n" for p in POINTS)


def _ply(header: list[str], body: str | bytes, newline: str = "\n") -> bytes:
    head = newline.join(header) + newline
    return head.encode() + (body if isinstance(body, bytes) else body.encode())


ASCII = ["ply", "format ascii 1.0"]
PLY_VARIANTS = {
    "extra properties": _ply(
        [*ASCII, *VERTEX, "property uchar red", "property double quality", "end_header"],
        "".join(" ".join(f"{v:.6f}" for v in p) + " 7 0.5\n" for p in POINTS),
    ),
    "comments and obj_info, one before format": _ply(
        ["ply", "comment by a scanner", "format ascii 1.0", "obj_info x", *VERTEX, "comment", "end_header"], _rows()
    ),
    "CRLF header and rows": _ply([*ASCII, *VERTEX, "end_header"], _rows().replace("\n", "\r\n"), "\r\n"),
    "CRLF header of a binary file": _ply(
        ["ply", "format binary_little_endian 1.0", *VERTEX, "end_header"], POINTS.astype("<f4").tobytes(), "\r\n"
    ),
    "element face 0": _ply(
        [*ASCII, *VERTEX, "element face 0", "property list uchar int vertex_indices", "end_header"], _rows()
    ),
    "face list uint8 uint32 named vertex_index": _ply(
        [*ASCII, *VERTEX, "element face 1", "property list uint8 uint32 vertex_index", "end_header"],
        _rows() + "3 0 1 2\n",
    ),
    "face list int int, with a colour": _ply(
        [*ASCII, *VERTEX, "element face 1", "property list int int vertex_indices", "property uchar red", "end_header"],
        _rows() + "3 0 1 2 5\n",
    ),
    "an element before the vertices": _ply(
        [*ASCII, "element camera 1", "property float view_px", *VERTEX, "end_header"], "1\n" + _rows()
    ),
    "trailing blanks, tabs and double spaces in the header": _ply(
        [
            "ply ",
            "format\tascii  1.0",
            "element vertex 200 ",
            "property  float x",
            "property float y\t",
            "property float z",
            "end_header ",
        ],
        _rows(),
    ),
    "double coordinates in scientific notation, tabs": _ply(
        [*ASCII, "element vertex 200", *[f"property double {a}" for a in "xyz"], "end_header"], _rows("\t", "{:.9e}")
    ),
    "no newline after the last row": _ply([*ASCII, *VERTEX, "end_header"], _rows().rstrip("\n")),
    "an edge element after the vertices": _ply(
        [*ASCII, *VERTEX, "element edge 1", "property int vertex1", "property int vertex2", "end_header"],
        _rows() + "0 1\n",
    ),
}

TEXT_VARIANTS = {
    "trailing.csv": "x,y,z\n" + _rows(",", end=","),  # some exporters end every row with the delimiter
    "trailing_header_too.csv": "x,y,z,\n" + _rows(",", end=","),
    "trailing_semicolons.csv": "x;y;z;\n" + _rows(";", end=";"),
    "tabs.txt": _rows("\t"),
    "bom.csv": "\ufeffx,y,z\n" + _rows(","),
    "comments.xyz": "# exported by a scanner\n" + _rows().replace("\n", "\n# a note\n", 2),
    "scientific.xyz": _rows(" ", "{:.6e}"),
    "scientific_upper_signed.xyz": _rows(" ", "{:+.6E}"),
    "crlf.xyz": _rows().replace("\n", "\r\n"),
    "blank_lines.xyz": "\n" + _rows().replace("\n", "\n\n", 5) + "\n\n",
    "cloudcompare_header.txt": "//X,Y,Z\n" + _rows(","),
    "upper_header.csv": "X,Y,Z\n" + _rows(","),
}


def _text_matrix(separator: str = " ", newline: str = "\n", rows=T) -> str:
    return newline.join(separator.join(repr(float(v)) for v in row) for row in rows) + newline


TRANSFORM_VARIANTS = {
    "no_final_newline.txt": _text_matrix().rstrip("\n"),
    "commas.txt": _text_matrix(", "),
    "tabs.txt": _text_matrix("\t"),
    "crlf.txt": _text_matrix(newline="\r\n"),
    "comment.txt": "# T_target_source\n" + _text_matrix(),
    "bom.txt": "\ufeff" + _text_matrix(),
    "three_rows.txt": _text_matrix(rows=T[:3]),
    "one_line_of_16.txt": " ".join(repr(float(v)) for v in T.ravel()) + "\n",  # PDAL's filters.transformation
    "one_line_of_12.txt": " ".join(repr(float(v)) for v in T[:3].ravel()) + "\n",  # a KITTI pose line
    "result_document.json": json.dumps({"schema": "pointalign.result/1", "transform": {"matrix": T.tolist()}}),
    "matrix_object.json": json.dumps({"matrix": T.tolist()}),
    "list_of_rows.json": json.dumps(T.tolist()),
}


@pytest.mark.parametrize("name", PLY_VARIANTS)
def test_ply_variants_are_read(cli, tmp_path, name):
    path = tmp_path / "cloud.ply"
    path.write_bytes(PLY_VARIANTS[name])
    run = cli("info", path, "--json")
    assert run.code == 0, (name, run.err)
    assert json.loads(run.out)["points"] == 200, run.out


def test_an_uppercase_ply_keyword_is_refused_as_rply_refuses_it(cli, tmp_path):
    """PLY's keywords are lowercase; rply (Open3D, CloudCompare) refuses 'FORMAT' too: refusing is right."""
    path = tmp_path / "upper.ply"
    path.write_bytes(_ply(["ply", "FORMAT ascii 1.0", *VERTEX, "end_header"], _rows()))
    run = cli("info", path)
    assert run.code == 2 and "upper.ply: header line 2" in run.err, run.err


@pytest.mark.parametrize("name", TEXT_VARIANTS)
def test_text_cloud_variants_are_read_with_their_points(cli, tmp_path, name):
    path = tmp_path / name
    path.write_bytes(TEXT_VARIANTS[name].encode())
    run = cli("apply", _identity(tmp_path), path, "-o", tmp_path / "out.npy")
    assert run.code == 0, (name, run.err)
    assert np.allclose(np.load(tmp_path / "out.npy"), POINTS, atol=1e-6), name


@pytest.mark.parametrize("name", TRANSFORM_VARIANTS)
def test_transform_variants_are_read_as_the_same_matrix(cli, tmp_path, name):
    transform = tmp_path / name
    transform.write_bytes(TRANSFORM_VARIANTS[name].encode())
    cloud = tmp_path / "cloud.npy"
    np.save(cloud, POINTS)
    run = cli("apply", transform, cloud, "-o", tmp_path / "out.npy")
    assert run.code == 0, (name, run.err)
    assert np.allclose(np.load(tmp_path / "out.npy"), POINTS @ T[:3, :3].T + T[:3, 3], atol=1e-12), name


def _identity(folder):
    path = folder / "identity.txt"
    path.write_text(_text_matrix(rows=np.eye(4)))
    return path
