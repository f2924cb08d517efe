"""Trajectory files: TUM RGB-D, KITTI odometry and EuRoC/ASL CSV, read and written.

- TUM: ``timestamp tx ty tz qx qy qz qw`` per line (seconds; quaternion w last), ``#`` comments.
- KITTI: 12 numbers per line, the top three rows of a 4x4 pose, row-major; no timestamps (matched by line).
- EuRoC/ASL: ``#timestamp [ns], p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], ...``
  (nanoseconds; quaternion w first), comma-separated, any columns after the eighth kept as they are.

The format is sniffed from the content (or given as ``fmt``); ``columns`` picks the layout's columns by
header name or 1-based number, in the layout's order. Every problem is an InputError naming the file, the
line and the column. Quaternions become rotation matrices as evo's ``transformations.quaternion_matrix``
makes them (normalised), so that every figure computed from them is evo's.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field, replace

import numpy as np

from ...errors import InputError
from ..files import COORDINATE_LIMIT, InputInfo, read_bytes, read_head
from ..text_table import MAX_COLUMNS
from .extensions import TRAJECTORY_EXTENSIONS as _TRAJECTORY_EXTENSIONS

FORMATS = ("tum", "kitti", "euroc")
LAYOUTS = {
    "tum": ("timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"),
    "euroc": ("timestamp [ns]", "p_x", "p_y", "p_z", "q_w", "q_x", "q_y", "q_z"),
    "kitti": tuple(f"r{i}{j}" if j < 3 else f"t{i}" for i in range(3) for j in range(4)),
}
EUROC_HEADER = "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []"
_SNIFF_TOLERANCE = 1e-2  # a unit quaternion / orthonormal 3x3 as printed with a few digits
_ROTATION_TOLERANCE = 1e-2  # KITTI rotation blocks further than this from orthonormal are refused
MAX_LINE_BYTES = 1 << 20  # a pose line is a few hundred bytes; one of a megabyte is damage (or not a trajectory)


@dataclass(frozen=True)
class Trajectory:
    """Poses read from one file: positions (N, 3), rotations (N, 3, 3), timestamps (s) when the format has them."""

    path: str
    format: str
    positions: np.ndarray
    rotations: np.ndarray
    quaternions: np.ndarray | None  # (N, 4) w, x, y, z as written (TUM, EuRoC)
    timestamps: np.ndarray | None  # seconds (EuRoC: ns / 1e9, as evo)
    stamp_text: tuple[str, ...] | None  # timestamps as written, for writing them back exactly
    lines: np.ndarray  # 1-based line of each pose
    info: InputInfo
    extra: np.ndarray | None = None  # EuRoC: columns after the eighth, (N, k)
    extra_names: tuple[str, ...] = ()
    header: str | None = None  # EuRoC: the header line as written
    dropped: int = 0
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def count(self) -> int:
        return int(self.positions.shape[0])

    def subset(self, index: np.ndarray) -> Trajectory:
        def pick(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[index]

        stamps = None if self.stamp_text is None else tuple(self.stamp_text[i] for i in index.tolist())
        return replace(
            self,
            positions=self.positions[index],
            rotations=self.rotations[index],
            quaternions=pick(self.quaternions),
            timestamps=pick(self.timestamps),
            stamp_text=stamps,
            lines=self.lines[index],
            extra=pick(self.extra),
        )


def quaternion_matrices(q_wxyz: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions (w, x, y, z, any length > 0) to (N, 3, 3) rotations: evo's quaternion_matrix,
    vectorised (Gohlke's transformations.py: q scaled by sqrt(2 / |q|^2), then the outer product)."""
    q = np.array(q_wxyz, dtype=np.float64)
    n = np.einsum("ij,ij->i", q, q)
    q *= np.sqrt(2.0 / n)[:, None]
    o = q[:, :, None] * q[:, None, :]
    r = np.empty((q.shape[0], 3, 3))
    r[:, 0, 0] = 1.0 - o[:, 2, 2] - o[:, 3, 3]
    r[:, 0, 1] = o[:, 1, 2] - o[:, 3, 0]
    r[:, 0, 2] = o[:, 1, 3] + o[:, 2, 0]
    r[:, 1, 0] = o[:, 1, 2] + o[:, 3, 0]
    r[:, 1, 1] = 1.0 - o[:, 1, 1] - o[:, 3, 3]
    r[:, 1, 2] = o[:, 2, 3] - o[:, 1, 0]
    r[:, 2, 0] = o[:, 1, 3] - o[:, 2, 0]
    r[:, 2, 1] = o[:, 2, 3] + o[:, 1, 0]
    r[:, 2, 2] = 1.0 - o[:, 1, 1] - o[:, 2, 2]
    return r


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a ⊗ b of (…, 4) quaternions (w, x, y, z)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def rotation_quaternion(rotation: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z; w >= 0) of one proper 3x3 rotation: Markley's (2008) branch on the
    largest of the diagonal and the trace, so that no branch divides by a small number."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = float(np.trace(m))
    decision = [m[0, 0], m[1, 1], m[2, 2], trace]
    choice = int(np.argmax(decision))
    q = np.empty(4)  # x, y, z, w
    if choice == 3:
        q[:] = [m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1], 1.0 + trace]
    else:
        i, j, k = choice, (choice + 1) % 3, (choice + 2) % 3
        q[i] = 1.0 - trace + 2.0 * m[i, i]
        q[j] = m[j, i] + m[i, j]
        q[k] = m[k, i] + m[i, k]
        q[3] = m[k, j] - m[j, k]
    q /= np.linalg.norm(q)
    wxyz = np.array([q[3], q[0], q[1], q[2]])
    return -wxyz if wxyz[0] < 0 else wxyz


# --------------------------------------------------------------------------- sniffing


def _content_lines(text: str) -> list[tuple[int, str]]:
    out = []
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if stripped and not stripped.startswith("#"):
            out.append((number, stripped))
    return out


def _floats(cells: list[str]) -> list[float] | None:
    try:
        return [float(c) for c in cells]
    except ValueError:
        return None


def sniff_text(text: str) -> str | None:
    """``tum``, ``kitti`` or ``euroc`` when the first lines are one of those layouts, else None."""
    head = text[:65536]
    first = next((line.strip() for line in head.splitlines() if line.strip()), "")
    if first.startswith("#") and "timestamp" in first.lower() and "," in first and "q_" in first.lower():
        return "euroc"
    sample = _content_lines(head)[:20]
    if len(sample) == 0:
        return None
    if len(sample) > 1:
        sample = sample[:-1]  # the last line of the sample may be cut short
    rows = []
    for _, line in sample:
        values = _floats([c for c in re.split(r"[,\s]+", line) if c])
        if values is None:
            return None
        rows.append(values)
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        return None
    table = np.array(rows)
    table = table[np.isfinite(table).all(axis=1)]  # a NaN row is the reader's to report
    if table.shape[0] == 0:
        return None
    width = widths.pop()
    comma = "," in sample[0][1]
    if width == 12 and not comma:
        r = table.reshape(-1, 3, 4)[:, :, :3]
        gram = np.einsum("nji,njk->nik", r, r) - np.eye(3)
        return "kitti" if np.abs(gram).max() < _SNIFF_TOLERANCE else None
    if width == 8 and not comma:
        norms = np.linalg.norm(table[:, 4:8], axis=1)
        stamps = table[:, 0]
        if np.abs(norms - 1.0).max() < _SNIFF_TOLERANCE and np.all(np.diff(stamps) >= 0):
            return "tum"
    if width >= 8 and comma:
        norms = np.linalg.norm(table[:, 4:8], axis=1)
        if np.abs(norms - 1.0).max() < _SNIFF_TOLERANCE and np.all(np.diff(table[:, 0]) >= 0):
            return "euroc"
    return None


def sniff_trajectory(path: str) -> str | None:
    """The trajectory format of the file at ``path``, or None (not a trajectory, or unreadable)."""
    ext = os.path.splitext(path)[1].lower().lstrip(".")
    if ext not in _TRAJECTORY_EXTENSIONS:
        return None
    try:
        head = read_head(path, 65536)
    except InputError:  # missing, or not a regular file: the reader that follows says so
        return None
    if b"\0" in head:
        return None
    return sniff_text(head.decode("utf-8-sig", errors="replace"))


# --------------------------------------------------------------------------- reading


def _split(line: str, delimiter: str | None, most: int = -1) -> list[str]:
    if delimiter is None:
        return line.split(None, most)
    return [c.strip() for c in line.split(delimiter, most)]


def _fast_table(rows: list[str], delimiter: str | None, width: int | None) -> np.ndarray | None:
    """numpy's C parser on the data lines, or None when they are not a complete table of numbers
    (the careful path then names the line and column of the problem)."""
    import io
    import warnings

    joined = "\n".join(rows)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            table = np.loadtxt(io.StringIO(joined), dtype=np.float64, ndmin=2, delimiter=delimiter, comments=None)
    except ValueError:
        return None
    if table.shape[0] != len(rows) or (width is not None and table.shape[1] != width):
        return None
    return table


def _careful_table(
    path: str,
    fmt: str,
    rows: list[str],
    numbers: np.ndarray,
    delimiter: str | None,
    expected: int | None,
    names: tuple[str, ...],
) -> np.ndarray:
    """The table, line by line: the first wrong row count or cell is an InputError naming line and column
    (one line's cells at a time, so that a damaged file costs no more than its table)."""
    width = len(LAYOUTS[fmt])
    want = expected if expected is not None else (width if fmt != "euroc" else len(_split(rows[0], delimiter)))
    if fmt == "euroc" and want < width:
        raise InputError(f"{path}: line {numbers[0]}: an EuRoC row has at least 8 values, found {want}")
    _check_width(path, int(numbers[0]), want)
    table = np.empty((len(rows), want))
    for k, (number, line) in enumerate(zip(numbers.tolist(), rows, strict=True)):
        cells = _split(line, delimiter)
        if len(cells) != want:
            what = "the header's" if expected is not None else ("the first row's" if fmt == "euroc" else fmt.upper())
            detail = f": {' '.join(LAYOUTS[fmt])}" if fmt == "tum" and expected is None else ""
            raise InputError(
                f"{path}: line {number}: expected {want} values ({what} layout{detail}), found {len(cells)}"
            )
        values = _floats(cells)
        if values is None:
            raise _bad_cell(path, number, cells, names)
        table[k] = values
    return table


def _check_width(path: str, line: int, cells: int) -> None:
    if cells > MAX_COLUMNS:
        raise InputError(f"{path}: line {line}: {cells} values, more than the {MAX_COLUMNS} columns a table may have")


def _check_line_lengths(path: str, data: bytes) -> None:
    """Refuse a line longer than MAX_LINE_BYTES before the text is split into lines and cells (a 100 MB
    line would cost gigabytes of cells before any row count is compared)."""
    if len(data) <= MAX_LINE_BYTES:
        return
    codes = np.frombuffer(data, dtype=np.uint8)
    ends = np.concatenate([[-1], np.flatnonzero((codes == 10) | (codes == 13)), [len(data)]])  # \n, \r, \r\n
    lengths = np.diff(ends) - 1
    long = np.flatnonzero(lengths > MAX_LINE_BYTES)
    if long.size:
        start = int(ends[long[0]]) + 1
        line = len(data[:start].splitlines()) + 1  # as str.splitlines numbers the lines
        raise InputError(
            f"{path}: line {line}: longer than {MAX_LINE_BYTES} bytes ({int(lengths[long[0]])}): not a trajectory line"
        )


def _check_magnitudes(
    path: str,
    core: np.ndarray,
    numbers: np.ndarray,
    rows: list[str],
    delimiter: str | None,
    picked: list[int],
    names: tuple[str, ...],
) -> None:
    """Refuse a value beyond ±COORDINATE_LIMIT, naming its line and column: a position of 1e200 overflows
    every sum of squares (and a quaternion of 1e200 its norm), so it is damage, not data."""
    big = np.abs(core) > COORDINATE_LIMIT
    if not big.any():
        return
    k = int(np.flatnonzero(big.any(axis=1))[0])
    column = picked[int(np.flatnonzero(big[k])[0])]
    label = f"column {column + 1}" + (f" ({names[column]})" if column < len(names) else "")
    cell = _split(rows[k], delimiter)[column]
    raise InputError(f"{path}: line {numbers[k]}, {label}: {cell!r} is beyond ±{COORDINATE_LIMIT:g}: damaged data")


def _bad_cell(path: str, line: int, cells: list[str], names: tuple[str, ...] | None) -> InputError:
    for k, cell in enumerate(cells):
        try:
            value = float(cell)
        except ValueError:
            label = f"column {k + 1}" + (f" ({names[k]})" if names and k < len(names) else "")
            return InputError(f"{path}: line {line}, {label}: expected a number, found {cell!r}")
        if not np.isfinite(value):
            label = f"column {k + 1}" + (f" ({names[k]})" if names and k < len(names) else "")
            return InputError(f"{path}: line {line}, {label}: not a finite number ({cell!r}); --nan drop skips the row")
    return InputError(f"{path}: line {line}: cannot read the row")


def _header_and_rows(text: str, header_expected: bool) -> tuple[str | None, int, np.ndarray, list[str]]:
    """(header, its line number, data line numbers, data lines). The header is the first non-empty line when
    the format has one (EuRoC, or any layout read with --columns); other lines starting with # are comments."""
    lines = text.splitlines()
    header: str | None = None
    header_line = 0
    dropped: list[int] = []
    if header_expected:
        h = next((i for i, line in enumerate(lines) if line.strip()), None)
        if h is not None:
            header, header_line = lines[h].strip().lstrip("#").strip(), h + 1
            dropped.append(h)
    # only lines that are empty or start with a blank or # need a closer look: one cheap pass finds them
    for i in [i for i, line in enumerate(lines) if not line or line[0] in "# \t"]:
        if i + 1 == header_line:
            continue
        stripped = lines[i].strip()
        if not stripped or stripped.startswith("#"):
            dropped.append(i)
        else:
            lines[i] = stripped
    if not dropped:
        return header, header_line, np.arange(1, len(lines) + 1, dtype=np.int64), lines
    keep = np.ones(len(lines), dtype=bool)
    keep[dropped] = False
    index = np.flatnonzero(keep)
    return header, header_line, index + 1, [lines[i] for i in index.tolist()]


def _resolve_columns(path: str, columns: tuple[str, ...], names: list[str], fmt: str, line: int) -> list[int]:
    layout = LAYOUTS[fmt]
    if len(columns) != len(layout):
        raise InputError(
            f"--columns: a {fmt.upper()} trajectory needs {len(layout)} columns ({' '.join(layout)}), "
            f"got {len(columns)}"
        )
    lowered = [n.strip().lower() for n in names]
    picked = []
    for wanted in columns:
        key = wanted.strip()
        if key.isdigit():
            k = int(key) - 1
            if not 0 <= k < len(names):
                raise InputError(f"{path}: line {line}: --columns {key}: the header has {len(names)} columns")
            picked.append(k)
            continue
        if key.lower() not in lowered:
            raise InputError(
                f"{path}: line {line}: --columns {key!r}: no such header column (have: {', '.join(names)})"
            )
        picked.append(lowered.index(key.lower()))
    return picked


def header_names(path: str) -> list[str]:
    """The cells of the first non-empty line (a leading # removed), lower-cased; [] when unreadable."""
    try:
        head = read_head(path, 65536).decode("utf-8-sig", errors="replace")
    except InputError:
        return []
    first = next((line.strip() for line in head.splitlines() if line.strip()), "")
    return [c.strip().lower() for c in re.split(r"[,;\t]|\s+", first.lstrip("#").strip()) if c.strip()]


def columns_apply(path: str, columns: tuple[str, ...]) -> bool:
    """Whether ``--columns`` names columns of this file's header (numbers always apply)."""
    names = header_names(path)
    return all(c.strip().isdigit() or c.strip().lower() in names for c in columns)


def read_trajectory(
    path: str, fmt: str | None = None, columns: tuple[str, ...] | None = None, nan: str = "error"
) -> Trajectory:
    """Read a trajectory file; ``fmt`` None sniffs it. Raises InputError naming file, line and column."""
    data, digest = read_bytes(path)
    if b"\0" in data[:65536]:
        raise InputError(f"{path}: not a text file (binary data)")
    _check_line_lengths(path, data)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise InputError(f"{path}: line {line}: not UTF-8 text (byte {exc.start})") from None
    if fmt is None:
        fmt = "tum" if columns else sniff_text(text)
        if fmt is None:
            raise InputError(
                f"{path}: not a TUM (8 numbers a line), KITTI (12) or EuRoC (CSV with a #timestamp header) "
                "trajectory: give --format tum|kitti|euroc"
            )
    if fmt not in FORMATS:
        raise InputError(f"unknown trajectory format {fmt!r}: expected one of {', '.join(FORMATS)}")
    first = next((line.strip() for line in text[:65536].splitlines() if line.strip()), "")
    has_header = columns is not None or (fmt == "euroc" and first.startswith("#"))
    header, header_line, numbers, rows = _header_and_rows(text, has_header)
    if not rows:
        raise InputError(f"{path}: no poses (the file has no data lines)")
    delimiter = "," if fmt == "euroc" else None
    if columns is not None:
        sample = header or ""
        delimiter = next((d for d in (",", ";", "\t") if d in sample), None)
    names: list[str] = _split(header, delimiter) if header is not None else []
    layout = LAYOUTS[fmt]
    width = len(layout)
    expected: int | None
    if columns is not None:
        picked = _resolve_columns(path, columns, names, fmt, header_line)
        expected = len(names)
    else:
        picked = list(range(width))
        expected = len(names) if names else None
    label_names = tuple(names) if names else layout
    fast = expected if expected is not None else (None if fmt == "euroc" else width)
    # numpy's parser sizes its table by the first row: a first row of the wrong width (or of more than
    # MAX_COLUMNS) goes to the careful path, which names it, before numpy allocates rows × its width
    cells = len(_split(rows[0], delimiter))
    wrong = cells != fast if fast is not None else cells > MAX_COLUMNS
    table = None if wrong else _fast_table(rows, delimiter, fast)
    if table is None:
        table = _careful_table(path, fmt, rows, numbers, delimiter, expected, label_names)
    if fmt == "euroc" and table.shape[1] < width:
        raise InputError(f"{path}: line {numbers[0]}: an EuRoC row has at least 8 values, found {table.shape[1]}")
    core = table[:, picked]
    finite = np.isfinite(core).all(axis=1)
    dropped = 0
    if not finite.all():
        if nan != "drop":
            k = int(np.flatnonzero(~finite)[0])
            raise _bad_cell(path, int(numbers[k]), _split(rows[k], delimiter), label_names)
        keep = np.flatnonzero(finite)
        dropped = int(finite.size - keep.size)
        table, core, numbers = table[keep], core[keep], numbers[keep]
        rows = [rows[i] for i in keep.tolist()]
        if core.shape[0] == 0:
            raise InputError(f"{path}: no poses left after dropping rows with NaN/Inf")
    _check_magnitudes(path, core, numbers, rows, delimiter, picked, label_names)
    info = InputInfo(path, fmt, int(core.shape[0]), digest.hexdigest())
    if fmt == "kitti":
        matrices = core.reshape(-1, 3, 4)
        rotations = np.ascontiguousarray(matrices[:, :, :3])
        _check_rotations(path, rotations, numbers)
        return Trajectory(
            path,
            fmt,
            np.ascontiguousarray(matrices[:, :, 3]),
            rotations,
            None,
            None,
            None,
            numbers,
            info,
            dropped=dropped,
        )
    stamps_col = picked[0]
    if stamps_col == 0 and delimiter is None:
        stamp_text = tuple([line.split(None, 1)[0] for line in rows])
    elif stamps_col == 0:
        stamp_text = tuple([line.split(delimiter, 1)[0].strip() for line in rows])
    else:
        stamp_text = tuple(_split(line, delimiter)[stamps_col] for line in rows)
    stamps = core[:, 0] / 1e9 if fmt == "euroc" else core[:, 0].copy()
    positions = np.ascontiguousarray(core[:, 1:4])
    quaternions = core[:, [7, 4, 5, 6]] if fmt == "tum" else core[:, 4:8]
    quaternions = np.ascontiguousarray(quaternions)
    norms = np.einsum("ij,ij->i", quaternions, quaternions)
    zero = np.flatnonzero(norms < np.finfo(float).eps * 4.0)
    if zero.size:
        k = int(zero[0])
        raise InputError(f"{path}: line {numbers[k]}: the quaternion has zero length, not an orientation")
    extra: np.ndarray | None = None
    extra_names: tuple[str, ...] = ()
    if fmt == "euroc" and columns is None and table.shape[1] > width:
        extra = np.ascontiguousarray(table[:, width:])
        extra_names = tuple(names[width:]) if names else tuple(f"column {k + 1}" for k in range(width, table.shape[1]))
    return Trajectory(
        path,
        fmt,
        positions,
        quaternion_matrices(quaternions),
        quaternions,
        stamps,
        stamp_text,
        numbers,
        info,
        extra=extra,
        extra_names=extra_names,
        header=None if columns is not None else (first if fmt == "euroc" and first.startswith("#") else None),
        dropped=dropped,
    )


def _check_rotations(path: str, rotations: np.ndarray, lines: np.ndarray) -> None:
    gram = np.einsum("nji,njk->nik", rotations, rotations) - np.eye(3)
    off = np.abs(gram).reshape(-1, 9).max(axis=1)
    det = np.linalg.det(rotations)
    bad = np.flatnonzero((off > _ROTATION_TOLERANCE) | (det <= 0))
    if bad.size:
        k = int(bad[0])
        raise InputError(
            f"{path}: line {lines[k]}: columns 1-3, 5-7, 9-11 are not a rotation (|RᵀR − I| = {off[k]:.3g}, "
            f"det {det[k]:.6g})"
        )


# --------------------------------------------------------------------------- writing


def _number(value: float) -> str:
    return repr(float(value))


def write_trajectory_bytes(
    trajectory: Trajectory,
    positions: np.ndarray,
    rotations: np.ndarray,
    quaternions: np.ndarray | None,
    velocity_map: np.ndarray | None = None,
) -> bytes:
    """The trajectory with new poses, in its own format: timestamps as written, full precision, unit
    quaternions (TUM: qx qy qz qw; EuRoC: qw qx qy qz). EuRoC velocity columns (v_RS_R_*) are mapped by
    ``velocity_map`` (the alignment's s·R); the other extra columns (biases) are kept."""
    fmt = trajectory.format
    out: list[str] = []
    if fmt == "kitti":
        flat = np.concatenate([rotations, positions[:, :, None]], axis=2).reshape(-1, 12)
        out.extend(" ".join(_number(v) for v in row) for row in flat.tolist())
        return ("\n".join(out) + "\n").encode()
    assert quaternions is not None and trajectory.stamp_text is not None
    q = quaternions / np.linalg.norm(quaternions, axis=1, keepdims=True)
    if fmt == "tum":
        out.append("# timestamp tx ty tz qx qy qz qw")
        for stamp, p, qq in zip(trajectory.stamp_text, positions.tolist(), q.tolist(), strict=True):
            out.append(" ".join([stamp, *(_number(v) for v in p), *(_number(v) for v in (*qq[1:], qq[0]))]))
        return ("\n".join(out) + "\n").encode()
    extra = trajectory.extra
    names = list(trajectory.extra_names)
    if extra is not None and velocity_map is not None:
        lowered = [n.lower() for n in names]
        axes = [next((k for k, n in enumerate(lowered) if n.startswith(f"v_rs_r_{a}")), -1) for a in "xyz"]
        if min(axes) >= 0:
            extra = extra.copy()
            extra[:, axes] = extra[:, axes] @ velocity_map.T
    out.append(trajectory.header if trajectory.header else EUROC_HEADER + "".join(f",{n}" for n in names))
    rows = extra.tolist() if extra is not None else [[] for _ in range(positions.shape[0])]
    for stamp, p, qq, more in zip(trajectory.stamp_text, positions.tolist(), q.tolist(), rows, strict=True):
        out.append(",".join([stamp, *(_number(v) for v in p), *(_number(v) for v in qq), *(_number(v) for v in more)]))
    return ("\n".join(out) + "\n").encode()
