"""Where a scanner stood, when the file says so: PCD's ``VIEWPOINT`` header line."""

from __future__ import annotations

import math

from ...errors import InputError
from ..files import read_head

_HEADER_BYTES = 4096  # a PCD header is a dozen short lines


def pcd_viewpoint(path: str) -> str | None:
    """``"X,Y,Z"`` from a PCD header's ``VIEWPOINT tx ty tz qw qx qy qz``; None when the file is not a PCD,
    has no such line, or carries the default ``0 0 0 1 0 0 0`` that PCL writes whatever the scanner
    (a default is not knowledge: a cloud merged or moved after scanning keeps it)."""
    if not str(path).lower().endswith(".pcd"):
        return None
    try:
        head = read_head(path, _HEADER_BYTES).decode("ascii", errors="replace")
    except InputError:
        return None
    for number, line in enumerate(head.splitlines(), start=1):
        parts = line.split()
        if parts and parts[0].upper() == "DATA":
            return None
        if len(parts) == 8 and parts[0].upper() == "VIEWPOINT":
            try:
                values = [float(v) for v in parts[1:]]
            except ValueError:
                return None
            if not all(math.isfinite(v) for v in values):  # the file's fault, said as such: not the option's
                raise InputError(f"{path}: line {number}: VIEWPOINT holds a value that is not a finite number")
            if values == [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]:
                return None
            return ",".join(repr(v) for v in values[:3])
    return None
