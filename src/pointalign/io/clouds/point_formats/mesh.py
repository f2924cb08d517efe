"""Meshes (OBJ, OFF, STL, GLB/GLTF) through trimesh: their vertices are the points, faces are kept."""

from __future__ import annotations

import io
import os
import re

import numpy as np

from ....errors import InputError, MissingDependencyError
from ...files import InputInfo, open_regular
from ..cloud import COLOUR_CHANNELS, Cloud, eight_bit_colours

MESH_EXTENSIONS = ("obj", "off", "stl", "glb", "gltf")


def _trimesh():  # type: ignore[no-untyped-def]
    try:
        import trimesh
    except ImportError:
        raise MissingDependencyError("reading meshes needs trimesh: pip install trimesh") from None
    return trimesh


def _geometries(trimesh, path: str, data: bytes, extension: str) -> list:  # type: ignore[no-untyped-def]
    """The meshes and point clouds in the file, placed by its scene graph (a GLB/GLTF scene may hold many)."""
    # A .gltf may keep its buffers in files beside it; a resolver finds them (a .glb embeds them).
    resolver = _regular_resolver(trimesh, path) if extension == "gltf" else None
    # maintain_order: an OBJ's vertices as written, the ones no face uses too (trimesh drops those otherwise)
    extra = {"maintain_order": True} if extension == "obj" else {}
    loaded = trimesh.load(io.BytesIO(data), file_type=extension, process=False, resolver=resolver, **extra)
    geometries = loaded.dump() if isinstance(loaded, trimesh.Scene) else [loaded]
    return [g for g in geometries if isinstance(g, trimesh.Trimesh | trimesh.PointCloud)]


def _regular_resolver(trimesh, path: str):  # type: ignore[no-untyped-def]
    """trimesh's resolver of files beside ``path``, refusing a buffer that is not a regular file
    (``/dev/zero`` as a buffer would be read without bound)."""

    class RegularFiles(trimesh.resolvers.FilePathResolver):  # type: ignore[misc]
        def get(self, name: str) -> bytes:
            for candidate in (name.strip(), name.strip().lstrip("/"), os.path.split(name)[-1]):
                try:
                    found = self.absolute(candidate)
                except ValueError:
                    continue
                if os.path.lexists(found):
                    with open_regular(str(found)) as handle:
                        return bytes(handle.read())
            return bytes(super().get(name))

    return RegularFiles(path)


def _check_off(path: str, data: bytes) -> None:
    """OFF as trimesh reads it (line by line, ``#`` comments and blank lines skipped): a counts line of
    non-negative integers that the file can hold, then that many vertex lines and that many face lines, each
    face ``n i1 ... in`` with n >= 3 and its n indices present. trimesh reads fewer faces than declared, or
    a face cut short, as if all were well."""
    lines = [
        (number, words)
        for number, line in enumerate(data.splitlines(), start=1)
        if (words := line.split(b"#", 1)[0].split())
    ]
    if lines and lines[0][1][0].upper().endswith(b"OFF"):
        lines[0] = (lines[0][0], lines[0][1][1:])
        if not lines[0][1]:
            lines.pop(0)
    if not lines:
        return  # trimesh names the problem
    number, words = lines[0]
    try:
        counts = [int(w) for w in words[:3]]
    except ValueError:
        return
    if len(counts) < 2 or any(c < 0 for c in counts) or any(c > len(data) for c in counts):
        shown = " ".join(map(str, counts))
        raise InputError(f"{path}: OFF counts {shown} (expected non-negative counts that the file holds)")
    vertices, faces = counts[:2]
    if len(lines) - 1 < vertices + faces:
        raise InputError(
            f"{path}: line {number}: the OFF counts declare {vertices} vertices and {faces} faces, "
            f"the file holds {len(lines) - 1} lines of them"
        )
    for number, words in lines[1 + vertices : 1 + vertices + faces]:
        try:
            size = int(words[0])
        except ValueError:
            raise InputError(f"{path}: line {number}: an OFF face starts with its count, found {words[0]!r}") from None
        if size < 3 or len(words) < size + 1:
            raise InputError(
                f"{path}: line {number}: an OFF face of {size} indices "
                f"({'a face has at least 3' if size < 3 else f'found {len(words) - 1}'})"
            )


_OBJ_ZERO_INDEX = re.compile(rb"(?m)^[ \t]*[fpl](?=[ \t])[^\n#]*?[ \t/][-+]?0+(?=[ \t/\r\n#]|$)")


def _check_obj(path: str, data: bytes) -> None:
    """OBJ indices are 1-based (negative ones count back from the last vertex): 0 is no vertex, and trimesh
    would take it as the last one."""
    zero = _OBJ_ZERO_INDEX.search(data)
    if zero is not None:
        line = data.count(b"\n", 0, zero.start()) + 1
        raise InputError(f"{path}: line {line}: an OBJ index of 0 (indices count from 1)")


def _vertex_colours(geometry) -> np.ndarray | None:  # type: ignore[no-untyped-def]
    if hasattr(geometry, "faces"):
        visual = getattr(geometry, "visual", None)
        return np.asarray(visual.vertex_colors) if getattr(visual, "kind", None) == "vertex" else None
    colours = np.asarray(geometry.colors)  # a point cloud: empty when it has none
    return colours if colours.shape[0] == len(geometry.vertices) else None


def read_mesh(path: str, data: bytes, digest: str, extension: str) -> Cloud:
    """Vertices (and faces, when every geometry is a mesh) of an OBJ, OFF, STL, GLB or GLTF file; a file of
    points only (as trimesh and pointalign write a cloud without faces) reads as a cloud."""
    trimesh = _trimesh()
    if extension == "off":
        _check_off(path, data)
    elif extension == "obj":
        _check_obj(path, data)
    try:
        geometries = _geometries(trimesh, path, data, extension)
        meshes = [g for g in geometries if hasattr(g, "faces")]
        if meshes and len(meshes) == len(geometries):
            geometries = [meshes[0] if len(meshes) == 1 else trimesh.util.concatenate(meshes)]
    except InputError:
        raise
    except Exception as exc:  # trimesh raises many types for damaged files
        raise InputError(f"{path}: cannot read the {extension.upper()} mesh ({type(exc).__name__}: {exc})") from None
    if any(np.asarray(g.vertices).size % 3 for g in geometries):
        raise InputError(f"{path}: the {extension.upper()} file's vertices are not triples of coordinates")
    if not geometries or sum(len(g.vertices) for g in geometries) == 0:
        raise InputError(f"{path}: the {extension.upper()} file holds no vertices")
    vertices = np.vstack([np.asarray(g.vertices, dtype=np.float64).reshape(-1, 3) for g in geometries])
    single = geometries[0] if len(geometries) == 1 else None
    faces = None
    if single is not None and len(getattr(single, "faces", [])):
        faces = np.asarray(single.faces, dtype=np.int64)
    attributes: dict[str, np.ndarray] = {}
    colour_sets = [_vertex_colours(g) for g in geometries]
    if all(c is not None for c in colour_sets):
        colours = np.vstack(colour_sets)  # type: ignore[arg-type]
        for i, name in enumerate(COLOUR_CHANNELS[: colours.shape[1]]):
            attributes[name] = colours[:, i].astype(np.uint8)
    info = InputInfo(path, extension, int(vertices.shape[0]), digest)
    cloud = Cloud(vertices, attributes, faces, info, np.dtype(np.float64))
    if faces is not None:
        loose = int(vertices.shape[0] - np.unique(faces).size)
        if loose:
            note = f"{path}: {loose} of {vertices.shape[0]} vertices belong to no face: taken as points too"
            cloud.extras["notes"] = (note,)
            cloud.extras["info"] = {"loose_vertices": loose}
    return cloud


def _off_points(points: np.ndarray) -> bytes:
    """OFF with no faces: the format allows it, and trimesh cannot write it."""
    body = "\n".join(" ".join(repr(float(v)) for v in row) for row in points)
    return f"OFF\n{points.shape[0]} 0 0\n{body}\n".encode()


def mesh_unwritten(cloud: Cloud, extension: str) -> list[str]:
    """Mesh formats hold vertices, faces and (OBJ, GLB, GLTF) 8-bit vertex colours: nothing else of a cloud."""
    keeps_colour = extension in ("obj", "glb", "gltf") and eight_bit_colours(cloud.attributes) is not None
    colours = COLOUR_CHANNELS if keeps_colour else ()
    return [name for name in cloud.attributes if name not in colours]


def mesh_bytes(cloud: Cloud, extension: str) -> bytes:
    trimesh = _trimesh()
    if extension == "stl" and cloud.faces is None:
        raise InputError("STL output needs faces, and the source has none: write .ply, .pcd, .csv or .obj instead")
    if extension == "off" and cloud.faces is None:
        return _off_points(cloud.points)
    colours = eight_bit_colours(cloud.attributes)
    if cloud.faces is not None:
        geometry = trimesh.Trimesh(vertices=cloud.points, faces=cloud.faces, process=False)
        if colours is not None:
            geometry.visual.vertex_colors = colours
    else:
        geometry = trimesh.PointCloud(cloud.points, colors=colours)
    if extension == "gltf":  # one self-contained file: buffers embedded, not written beside it
        return bytes(geometry.export(file_type="gltf", embed_buffers=True)["model.gltf"])
    data = geometry.export(file_type=extension)
    return data.encode() if isinstance(data, str) else bytes(data)
