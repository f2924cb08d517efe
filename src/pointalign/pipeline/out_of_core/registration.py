"""``align`` of two clouds larger than memory: each file read in chunks and voxelised while it is read into
at most ``kept_points`` points, the registration run on those bounded clouds (the in-memory pipeline, as
is), then every source point's residual answered chunk by chunk against the target's bounded cloud.

When: ``--out-of-core auto`` (default) goes out of core when the in-memory pipeline's estimated peak
(``IN_MEMORY_BYTES_PER_POINT`` per point of both clouds) exceeds ``--memory-budget``; ``always`` and
``never`` force it. See docs/out_of_core.md."""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ...core.geometry.sampling import bounding_diagonal
from ...core.statistics.metrics import residual_stats
from ...errors import InputError
from ...io.clouds.cloud import Cloud
from ...io.clouds.streaming.open_stream import open_stream, streamable
from ...io.clouds.streaming.stream_types import CloudStream, NotStreamable
from ...progress import report
from ..options import AlignOptions
from .grid import StreamingGrid, starting_voxel

DEFAULT_MEMORY_BUDGET = 4 << 30
OUT_OF_CORE_MODES = ("auto", "always", "never")
# Peak bytes of the in-memory pipeline per point of the two clouds: the file's bytes, the float64 points,
# a k-d tree, two voxel-grid indices, residuals (measured: 2.6 GB for two 10M-point LAS clouds).
IN_MEMORY_BYTES_PER_POINT = 150
# Out of core, per point kept of each cloud: the registration on it (~130 B) and the grid's merges while
# reading (sums, counts, keys and their sort, twice over), with room for the residual pass.
KEPT_BYTES_PER_POINT = 1000


_SIZE = re.compile(r"^\s*([0-9]*\.?[0-9]+)\s*([kmgt]?)i?b?\s*$", re.IGNORECASE)
_UNITS = {"": 1, "k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}


def parse_size(value: int | str, what: str = "--memory-budget") -> int:
    """A number of bytes from ``4G``, ``500M``, ``2.5GB`` or ``1048576`` (K, M, G, T: powers of 1024)."""
    if isinstance(value, int) and not isinstance(value, bool):
        size = value
    else:
        match = _SIZE.match(str(value))
        if not match:
            raise InputError(f"{what}: expected a size such as 4G, 500M or 1048576, got {value!r}")
        size = int(float(match.group(1)) * _UNITS[match.group(2).lower()])
    if size < 1:
        raise InputError(f"{what}: must be at least one byte, got {value!r}")
    return size


def memory_budget(options: AlignOptions) -> int:
    """The budget in bytes (a manifest row may give it as text, ``4G``)."""
    if options.streaming.memory_budget is None:
        return DEFAULT_MEMORY_BUDGET
    return parse_size(options.streaming.memory_budget)


def kept_points(options: AlignOptions) -> int:
    """The most points of each cloud the registration holds out of core."""
    return max(10_000, memory_budget(options) // KEPT_BYTES_PER_POINT)


def out_of_core_streams(source: Any, target: Any, options: AlignOptions) -> tuple[CloudStream, CloudStream] | None:
    """The two streams when ``align`` of these inputs runs out of core, else None."""
    mode = options.streaming.out_of_core
    if mode not in OUT_OF_CORE_MODES:
        raise InputError(f"--out-of-core must be one of {', '.join(OUT_OF_CORE_MODES)}, got {mode!r}")
    if mode == "never" or not all(isinstance(p, str) for p in (source, target)):
        return None
    if mode == "auto" and not (streamable(source) and streamable(target)):
        return None
    if (
        mode == "auto"
        and _at_most_points(source) + _at_most_points(target) <= memory_budget(options) // IN_MEMORY_BYTES_PER_POINT
    ):
        return None  # small files: not even their headers are read twice
    try:
        streams = (open_stream(source, options.estimation.nan), open_stream(target, options.estimation.nan))
    except NotStreamable:
        if mode == "always":
            raise
        return None
    if mode == "auto" and sum(s.count for s in streams) * IN_MEMORY_BYTES_PER_POINT <= memory_budget(options):
        return None
    return streams


def _at_most_points(path: str) -> int:
    """An upper bound of a file's points from its size: every uncompressed point takes at least 12 bytes
    (x, y, z as float32; a LAS record at least 20); a LAZ file's header is read for its count."""
    import os

    from ...io.files import extension

    if extension(path) == "laz":
        from ...io.clouds.streaming.las_chunks import open_las_stream

        return open_las_stream(path).count
    return os.path.getsize(path) // 12


@dataclass(frozen=True)
class Kept:
    """What the registration holds of one cloud: its points (all of them, a COPC's first levels, or the
    centroids of a grid of ``voxel``), and how they were made."""

    points: np.ndarray
    how: str  # "all" | "copc_levels" | "grid"
    voxel: float | None = None
    levels: int | None = None

    def detail(self, stream: CloudStream) -> dict[str, Any]:
        return {
            "points": stream.count,
            "kept": int(self.points.shape[0]),
            "kept_as": self.how,
            "reading_voxel": self.voxel,
            "copc_levels": self.levels,
            "copc": bool(getattr(stream, "copc", False)),
        }


def keep(stream: CloudStream, limit: int, chunk: int) -> Kept:
    """At most ``limit`` points of ``stream``: all when they fit, a COPC file's first octree levels, or
    the centroids of a grid built while reading."""
    if stream.count <= limit:
        parts = list(stream.points(chunk))
        return Kept(np.concatenate(parts) if parts else np.zeros((0, 3)), "all")
    copc = getattr(stream, "copc", False)
    if copc and stream.nan == "error":
        from ...io.clouds.streaming.las_chunks import copc_levels

        levels, count = copc_levels(stream, limit)  # type: ignore[arg-type]
        if 0 < count <= limit:  # a root without points: read as any other LAZ
            cloud = stream._finite(stream.level_points(levels, count), 0)  # type: ignore[attr-defined]
            return Kept(cloud.points, "copc_levels", levels=levels)
    grid: StreamingGrid | None = None
    for points in stream.points(chunk):
        if grid is None:
            grid = StreamingGrid(points.min(axis=0), starting_voxel(points, stream.count, limit), limit)
        grid.add(points)
    if grid is None:
        return Kept(np.zeros((0, 3)), "grid")
    return Kept(grid.centroids(), "grid", voxel=grid.voxel)


def align_out_of_core(source: CloudStream, target: CloudStream, options: AlignOptions) -> Any:
    """The result of ``align`` on the two streams (see the module's docstring)."""
    from ..alignment import begin
    from ..clouds.align_clouds import align_clouds
    from ..pairs.pairing import pairing_rule

    started = time.perf_counter()
    if options.estimation.pairing in ("index", "id") or ("id" in source.names and "id" in target.names):
        raise InputError(
            f"{source.path}, {target.path}: pairing by index or id needs every point in memory (--out-of-core never)"
        )
    for stream in (source, target):
        stream.digest.start()
    limit, chunk = kept_points(options), options.streaming.chunk_points
    report("reading", f"{source.path} in chunks of {chunk}")
    kept_source = keep(source, limit, chunk)
    report("reading", f"{target.path} in chunks of {chunk}")
    kept_target = keep(target, limit, chunk)
    clouds = [_cloud(s, k) for s, k in ((source, kept_source), (target, kept_target))]
    read = time.perf_counter() - started
    in_memory = replace(options, out_of_core="never")
    choice = pairing_rule(in_memory.estimation.pairing, clouds[0], clouds[1], in_memory.estimation.model)  # not by rows
    result = align_clouds(clouds, choice.pairing, choice.rule, in_memory, begin(in_memory))
    detail = {
        "memory_budget": memory_budget(options),
        "chunk_points": chunk,
        "source": kept_source.detail(source),
        "target": kept_target.detail(target),
        "residuals_against": "all target points" if kept_target.how == "all" else "the target's kept points",
    }
    timing = dict(result.timing)
    timing["read"] = timing["read"] + read
    if kept_source.how != "all" or kept_target.how != "all":
        report("residuals", f"every source point, in chunks of {chunk}")
        residual_started = time.perf_counter()
        result = _every_source_point(result, source, kept_target.points, options)
        timing["residuals"] = time.perf_counter() - residual_started
    timing["total"] = time.perf_counter() - started
    return replace(result, pairing_detail={**result.pairing_detail, "out_of_core": detail}, timing=timing)


def _cloud(stream: CloudStream, kept: Kept) -> Cloud:
    extras = {**stream.extras, "stream": stream}
    return Cloud(kept.points, {}, None, stream.info(), stream.coordinate_dtype, extras, stream.dropped)


def _every_source_point(result: Any, source: CloudStream, target: np.ndarray, options: AlignOptions) -> Any:
    """Residuals of every source point (read again, in chunks) against ``target``; the statistics, the
    inlier ratio and the gates from them."""
    from ...core.registration.nearest import NearestTree, nearest_distances
    from ..gates import GateLimits, evaluate_gates

    origin = target[:: max(1, target.shape[0] // 1024)].mean(axis=0)
    tree = NearestTree(target - origin)
    transform, near = result.transform, result.inlier_threshold
    residuals = np.empty(source.count)  # filled chunk by chunk: no list of parts to concatenate (2x the memory)
    filled = 0
    for points in source.points(options.streaming.chunk_points):
        queries = transform.apply(points) - origin
        residuals[filled : filled + points.shape[0]] = nearest_distances(
            tree, queries, near, options.verification.exact_residuals
        )
        filled += points.shape[0]
    residuals = residuals[:filled]  # --nan drop: the points read
    inliers = residuals <= near
    stats = residual_stats(residuals[inliers])
    limits = GateLimits(
        options.gates.max_rmse,
        options.gates.max_p95,
        options.gates.min_inlier_ratio,
        _expected(options),
        options.gates.max_rotation_error,
        options.gates.max_translation_error,
    )
    diagonal = bounding_diagonal(target)
    gates = tuple(g for g in result.gates if g.name == "global_test")
    gates = (*evaluate_gates(limits, stats, inliers, diagonal, transform), *gates)
    return replace(result, residuals=residuals, inlier_mask=inliers, stats=stats, gates=gates)


def _expected(options: AlignOptions) -> Any:
    if not options.gates.expect:
        return None
    from ...io.transforms import read_transform_noted

    return read_transform_noted(options.gates.expect)[0]
