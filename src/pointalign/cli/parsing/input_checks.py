"""What a command can say about its inputs before reading them: a missing file first (before any option's
consistency), a cloud given where pairs or a transform were expected, two arguments swapped."""

from __future__ import annotations

import os
from collections.abc import Iterable

from ...errors import InputError

# Formats that only ever hold a cloud (or a mesh): never a file of pairs, a transform or a trajectory.
CLOUD_ONLY = ("ply", "pcd", "las", "laz", "e57", "obj", "off", "stl", "glb", "gltf", "pts", "xyz", "asc")
TRANSFORMS = ("txt", "npy", "json", "proj")


def require_inputs(paths: Iterable[str | None]) -> None:
    """InputError naming the first input that does not exist (``-`` is standard input)."""
    for path in paths:
        if path and path != "-" and not os.path.lexists(path):
            raise InputError(f"{path}: no such file")


def _extension(path: str) -> str:
    from ...io.files import extension  # here: --help never reads a file

    return extension(path)


def is_cloud_only(path: str) -> bool:
    return path != "-" and _extension(path) in CLOUD_ONLY


def refuse_swapped(transform: str, cloud: str) -> None:
    """``apply scan.ply T.txt``: the transform comes first."""
    if is_cloud_only(transform) and _extension(cloud) in TRANSFORMS:
        raise InputError(
            f"{transform} is a cloud and {cloud} a transform: apply takes TRANSFORM INPUT (the arguments are "
            f"swapped? pointalign apply {cloud} {transform} -o OUTPUT)"
        )
