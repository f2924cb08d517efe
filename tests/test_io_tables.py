"""Delimited text: sniffing, headers, comments; the polars fast path agrees with the Python parser."""

import numpy as np
import pytest

from pointalign import InputError
from pointalign.io import text_table
from pointalign.io.pairs.correspondences import read_pairs
from pointalign.io.text_table import parse_text, read_table


@pytest.mark.parametrize(
    ("text", "delimiter"),
    [
        ("1,2,3,4\n5,6,7,8\n", ","),
        ("1;2;3;4\n5;6;7;8\n", ";"),
        ("1\t2\t3\t4\n5\t6\t7\t8\n", "\t"),
        ("1  2 3   4\n 5 6 7 8 \n", " "),
    ],
)
def test_sniffs_delimiters(text, delimiter):
    table = parse_text("f", text)
    assert table.delimiter == delimiter
    assert table.numeric.tolist() == [[1, 2, 3, 4], [5, 6, 7, 8]]


def test_comments_blank_lines_bom_crlf_quotes():
    text = '\ufeff# header comment\r\n"sx","sy","tx","ty"\r\n\r\n1,2,3,4 # trailing\r\n# middle\r\n5,6,7,8\r\n'
    table = parse_text("f", text)
    assert table.names == ["sx", "sy", "tx", "ty"]
    assert table.numeric.tolist() == [[1, 2, 3, 4], [5, 6, 7, 8]]
    assert table.data_lines.tolist() == [4, 6]


def _big_file(tmp_path, rng, rows=60_000, delimiter=",", header=True, comments=False):
    data = rng.normal(size=(rows, 6)) * 1000
    lines = ["sx,sy,sz,tx,ty,tz".replace(",", delimiter)] if header else []
    if comments:
        lines.insert(0, "# generated")
    lines += [delimiter.join(repr(float(v)) for v in row) for row in data]
    path = tmp_path / "big.csv"
    path.write_text("\n".join(lines) + "\n")
    return path, data


@pytest.mark.parametrize(
    ("delimiter", "header", "comments"), [(",", True, False), (" ", False, True), (";", True, True)]
)
def test_fast_path_equals_python_parser(tmp_path, rng, delimiter, header, comments):
    path, data = _big_file(tmp_path, rng, delimiter=delimiter, header=header, comments=comments)
    raw = path.read_bytes()
    assert len(raw) > text_table.FAST_PATH_BYTES
    fast = text_table._parse_polars(str(path), raw, set())
    assert fast is not None, "the fast path should accept a clean file"
    slow = parse_text(str(path), raw.decode())
    assert np.array_equal(fast.numeric, slow.numeric)  # bit for bit
    assert np.array_equal(fast.numeric, data)
    assert fast.names == slow.names


def test_fast_path_normalises_runs_of_blanks_like_the_python_parser(tmp_path, rng):
    data = rng.normal(size=(60_000, 3)) * 1000
    blanks = [" ", "  ", "\t", " \t ", "   "]
    lines = []
    for k, row in enumerate(data):
        gaps = [blanks[(k + j) % len(blanks)] for j in range(2)]
        line = f"{float(row[0])!r}{gaps[0]}{float(row[1])!r}{gaps[1]}{float(row[2])!r}"
        lines.append((" " if k % 3 == 0 else "") + line + (" " if k % 5 == 0 else ""))
    path = tmp_path / "messy.xyz"
    path.write_text("\n".join(lines) + "\n")
    raw = path.read_bytes()
    fast = text_table._parse_polars(str(path), raw, set())
    assert fast is not None and np.array_equal(fast.numeric, data)
    assert np.array_equal(fast.numeric, parse_text(str(path), raw.decode()).numeric)


def test_fast_path_defers_errors_to_the_python_parser(tmp_path, rng):
    path, _ = _big_file(tmp_path, rng)
    lines = path.read_text().splitlines()
    lines[50_001] = "1,2,3,oops,5,6"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"line 50002, column 4 \(tx\): expected a number, found 'oops'"):
        read_pairs(str(path))
    lines[50_001] = "1,2,3,4,5"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match="line 50002: expected 6 columns, found 5"):
        read_pairs(str(path))
    lines[50_001] = "1,2,3,nan,5,6"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"line 50002, column 4 \(tx\): expected a finite number"):
        read_pairs(str(path))
    assert read_pairs(str(path), nan="drop").dropped == 1


def test_text_ids_kept_on_both_paths(tmp_path, rng):
    rows = 40_000
    data = rng.normal(size=(rows, 3))
    path = tmp_path / "ids.csv"
    path.write_text("id,x,y,z\n" + "\n".join(f"pt{i},{r[0]!r},{r[1]!r},{r[2]!r}" for i, r in enumerate(data.tolist())))
    table = read_table(str(path), path.read_bytes(), {"id"})
    assert table.text[0][:2] == ["pt0", "pt1"] and np.array_equal(table.numeric[:, 1:], data)
