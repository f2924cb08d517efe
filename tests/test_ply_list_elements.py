"""An ascii PLY's list element that the reader discards (a range scan's ``range_grid``) is not split into
lines when the body surely holds its rows (io/clouds/point_formats/ply.py, ``_skippable``): the same cloud, the same
errors."""

from __future__ import annotations

import pytest

from pointalign.errors import InputError
from pointalign.io.clouds.formats import read_cloud
from pointalign.io.clouds.point_formats import ply

HEADER = (
    "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
    "element range_grid {grid}\nproperty list uchar int vertex_indices\nend_header\n"
)
VERTICES = "0 0 0\n1 0 0\n0 1.5 0\n"


def test_a_discarded_list_element_is_not_split_into_lines(tmp_path, monkeypatch) -> None:
    path = tmp_path / "scan.ply"
    path.write_text(HEADER.format(grid=4) + VERTICES + "1 0\n0\n1 1\n1 2\n")
    asked = []
    real = ply._ascii_rows
    monkeypatch.setattr(ply, "_ascii_rows", lambda *a: asked.append(a[3].name) or real(*a))
    cloud = read_cloud(str(path))
    assert cloud.points.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1.5, 0]]
    assert asked == []  # the 204,800 range_grid rows of a bunny scan cost more than its vertices' parse
    assert cloud.extras["lines"].tolist() == [10, 11, 12]  # the file lines an error would name


@pytest.mark.parametrize("ending", ["\r", "\r\n"])
def test_other_line_endings_read_as_before(tmp_path, ending: str) -> None:
    path = tmp_path / "scan.ply"
    path.write_bytes((HEADER.format(grid=4) + VERTICES).encode() + ending.join(["1 0", "0", "1 1", "1 2", ""]).encode())
    assert read_cloud(str(path)).points.tolist() == [[0, 0, 0], [1, 0, 0], [0, 1.5, 0]]


def test_a_truncated_list_element_is_still_refused(tmp_path) -> None:
    path = tmp_path / "scan.ply"
    path.write_text(HEADER.format(grid=5) + VERTICES + "1 0\n0\n1 1\n1 2\n")  # 5 promised, 4 written
    with pytest.raises(InputError, match="the header promises 5 range_grid records, the file holds 4"):
        read_cloud(str(path))
