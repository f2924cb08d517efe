"""Clouds as delimited text (x y z and more columns) and as ``.npy`` arrays."""

from __future__ import annotations

import io

import numpy as np

from ....errors import InputError
from ...columns import find_named, lower_names
from ...files import InputInfo
from ...npy import load_npy
from ...text_table import Table, read_table
from ..cloud import Cloud

TEXT_EXTENSIONS = ("csv", "txt", "xyz", "pts", "asc", "tsv")


def _coordinate_columns(table: Table) -> list[int]:
    names = lower_names(table)
    if names is not None:
        names = [n.lstrip("/") for n in names]  # CloudCompare writes "//X,Y,Z"
        for column, name in enumerate(names):  # two columns of one name: which is the coordinate?
            if name and name in names[:column]:
                raise InputError(
                    f"{table.path}: line 1, column {column + 1}: the header names {name!r} twice "
                    f"(columns {names.index(name) + 1} and {column + 1})"
                )
        xy = [find_named(names, [a]) for a in ("x", "y")]
        if None in xy:
            raise InputError(f"{table.path}: header has no x and y columns (found {', '.join(table.names or [])})")
        z = find_named(names, ["z"])
        return [i for i in (*xy, z) if i is not None]
    if table.columns == 2:
        return [0, 1]
    if table.columns >= 3:
        return [0, 1, 2]  # x y z, then whatever the scanner added (intensity, colour...)
    raise InputError(f"{table.path}: expected at least 2 coordinate columns, found {table.columns}")


def read_text_cloud(path: str, data: bytes, digest: str, fmt: str) -> Cloud:
    from .pts import check_counts, pts_attribute, pts_names, strip_counts

    counted = strip_counts(path, data)  # Leica PTS: the point count on the first line
    if counted is not None:
        data = counted[0]
    table = read_table(path, data, {"id"})
    if counted is not None:
        check_counts(path, counted[1], int(table.numeric.shape[0]))
        names = pts_names(table.columns) if table.names is None else None
        if names is not None:
            table.names = ["x", "y", "z", *names]
    coords = _coordinate_columns(table)
    points = np.ascontiguousarray(table.numeric[:, coords])
    attributes: dict[str, np.ndarray] = {}
    for column in range(table.columns):
        if column in coords:
            continue
        name = table.names[column].strip() if table.names else f"column{column + 1}"
        if column in table.text:
            attributes[name.lower() if name.lower() == "id" else name] = np.array(table.text[column], dtype=object)
        else:
            values = table.numeric[:, column]
            attributes[name] = pts_attribute(name, values) if counted is not None else values
    line_of = table.data_lines
    cloud = Cloud(points, attributes, None, InputInfo(path, fmt, int(points.shape[0]), digest))
    if table.names is not None:
        cloud.extras["named_columns"] = True  # a table of points, which --pairing auto may pair by row
    if line_of is not None:
        cloud.extras["lines"] = line_of
        cloud.extras["columns"] = [c + 1 for c in coords]
    return cloud


def read_npy_cloud(path: str, data: bytes, digest: str) -> Cloud:
    array = load_npy(path, data)
    if array.shape[1] < 2:
        raise InputError(f"{path}: expected (N, 2) or (N, 3+) coordinates, found shape {array.shape}")
    d = 2 if array.shape[1] == 2 else 3
    attributes = {f"column{i + 1}": array[:, i] for i in range(d, array.shape[1])}
    return Cloud(
        np.ascontiguousarray(array[:, :d]), attributes, None, InputInfo(path, "npy", int(array.shape[0]), digest)
    )


def text_cloud_bytes(cloud: Cloud, extension: str) -> bytes:
    """CSV with a header for ``.csv``; space-separated rows without one for the other text types.
    Floats are written in the shortest form that reads back to the same number."""
    import polars as pl

    axes = ("x", "y", "z")[: cloud.dimension]
    columns: dict[str, object] = {a: cloud.points[:, i] for i, a in enumerate(axes)}
    for name, values in cloud.attributes.items():
        if values.ndim == 1:
            columns[name] = values.tolist() if values.dtype == object else values
        else:
            for k in range(values.shape[1]):
                columns[f"{name}_{k}"] = values[:, k]
    frame = pl.DataFrame(columns)
    buffer = io.BytesIO()
    if extension == "csv":
        frame.write_csv(buffer)
    else:
        frame.write_csv(buffer, separator=" ", include_header=False)
    return buffer.getvalue()


def npy_holds(values: np.ndarray) -> bool:
    """A cloud's NPY array is float64 columns: numeric attributes only."""
    return values.dtype.kind in "biuf"


def npy_cloud_bytes(cloud: Cloud) -> bytes:
    numeric = [v.reshape(cloud.count, -1).astype(np.float64) for v in cloud.attributes.values() if npy_holds(v)]
    buffer = io.BytesIO()
    np.save(buffer, np.hstack([cloud.points, *numeric]) if numeric else cloud.points, allow_pickle=False)
    return buffer.getvalue()
