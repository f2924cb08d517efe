"""The scans of a ``register`` run: read from paths or a manifest, and the candidate pairs among them."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from itertools import combinations

import numpy as np

from ...core.geometry.transform import Transform
from ...errors import InputError, suggestion
from ...io.clouds.cloud import Cloud
from ...io.clouds.formats import read_cloud

PAIR_MODES = ("auto", "all", "sequential")
_DESCRIPTOR_SAMPLE = 2000  # points of each scan the shape descriptor looks at
_DESCRIPTOR_PAIRS = 20_000
_DESCRIPTOR_BINS = 32


@dataclass(frozen=True)
class Scan:
    index: int
    name: str
    cloud: Cloud
    init: Transform | None = None  # an initial pose in the manifest's common frame
    fixed: bool = False  # the initial pose is known: the graph holds it


def _names(paths: list[str]) -> list[str]:
    """Each scan's name: its file name without the extension, or the path when two file names clash."""
    stems = [os.path.splitext(os.path.basename(p))[0] for p in paths]
    return [stem if stems.count(stem) == 1 else p for stem, p in zip(stems, paths, strict=True)]


def _identity(path: str) -> object:
    """What makes two paths one file: the inode (a hard link, a symlink), else the real path."""
    try:
        status = os.stat(path)
    except (OSError, ValueError):
        return os.path.realpath(path)
    return (status.st_dev, status.st_ino)


def check_distinct_names(scans: list[Scan], file_name: Callable[[str], str]) -> None:
    """Refuse two scans with one name (or whose names make one pose file): one pose would replace the
    other in --poses-out, and --init-poses could not tell them apart."""
    for key in (lambda scan: scan.name, lambda scan: file_name(scan.name)):
        seen: dict[str, Scan] = {}
        for scan in scans:
            other = seen.setdefault(key(scan), scan)
            if other is not scan:
                clash = f"named {scan.name!r}" if other.name == scan.name else f"posed in one file {key(scan)!r}"
                raise InputError(
                    f"{other.cloud.info.path} and {scan.cloud.info.path}: both scans are {clash}; "
                    "give each a distinct name (a manifest's name column)"
                )


def scans_in(paths: list[str]) -> list[str]:
    """``paths`` with each folder replaced by the cloud files it holds, in name order (``register scans/``
    is ``register scans/*.ply``); a folder with none is refused naming it."""
    from ...io.clouds.formats import CLOUD_EXTENSIONS
    from ...io.files import extension

    found: list[str] = []
    for path in paths:
        if not os.path.isdir(path):
            found.append(path)
            continue
        clouds = sorted(
            os.path.join(path, name)
            for name in os.listdir(path)
            if os.path.isfile(os.path.join(path, name)) and extension(name) in CLOUD_EXTENSIONS
        )
        if not clouds:
            raise InputError(f"{path}: a folder with no cloud files ({', '.join(CLOUD_EXTENSIONS)})")
        found.extend(clouds)
    return found


def read_scans(paths: list[str], nan: str = "error") -> list[Scan]:
    if len(paths) < 2:
        raise InputError(f"register needs at least two scans, got {len(paths)}")
    real = [_identity(p) for p in paths]
    for i, path in enumerate(real):
        if path in real[:i]:
            raise InputError(f"{paths[i]}: the same file as {paths[real.index(path)]} (a scan named twice)")
    scans = [Scan(i, name, read_cloud(p, nan)) for i, (p, name) in enumerate(zip(paths, _names(paths), strict=True))]
    for scan in scans:
        if scan.cloud.dimension != 3:
            raise InputError(f"{scan.cloud.info.path}: register needs 3-D scans, this one is {scan.cloud.dimension}-D")
    return scans


def read_scan_manifest(path: str, nan: str = "error") -> list[Scan]:
    """A CSV (header) or JSON Lines list of scans: ``path`` (or ``scan``), optional ``name``, ``pose`` (a
    transform file: the scan's initial pose in a frame common to the manifest) and ``fixed`` (true: hold
    that pose). Paths are relative to the manifest."""
    from ...io.manifest import read_manifest
    from ...io.transforms import read_transform

    base = os.path.dirname(os.path.abspath(path))
    rows = read_manifest(path)
    paths, poses, fixed, names = [], [], [], []
    for row in rows:
        values = dict(row.values)
        where = f"{path}: line {row.line}"
        scan = values.pop("path", None) or values.pop("scan", None)
        if not scan:
            raise InputError(f"{where}: no path (the scan's file) in this row")
        pose = values.pop("pose", None) or values.pop("init", None)
        flag = str(values.pop("fixed", "") or "").strip().lower()
        unknown = [k for k, v in values.items() if v not in ("", None)]
        if unknown:
            hint = suggestion(unknown[0], ("path", "name", "pose", "fixed"))
            raise InputError(f"{where}: unknown field {unknown[0]!r}{hint} (expected path, name, pose, fixed)")
        if flag not in ("", "true", "false", "yes", "no", "1", "0"):
            raise InputError(f"{where}: fixed: expected true or false, got {flag!r}")
        is_fixed = flag in ("true", "yes", "1")
        if is_fixed and not pose:
            raise InputError(f"{where}: a fixed scan needs its pose")
        resolve = lambda p: p if os.path.isabs(p) else os.path.join(base, p)  # noqa: E731
        paths.append(resolve(str(scan).strip()))
        poses.append(read_transform(resolve(str(pose).strip())) if pose else None)
        fixed.append(is_fixed)
        given = row.name if not row.name.startswith("row ") else ""
        names.append(given)
    scans = read_scans(paths, nan)
    if any(p is not None for p in poses) and not all(p is not None for p in poses):
        missing = next(s.name for s, p in zip(scans, poses, strict=True) if p is None)
        raise InputError(f"{path}: poses are given for some scans but not for {missing}: give every scan's or none")
    for pose, scan in zip(poses, scans, strict=True):
        if pose is not None and (pose.dimension != 3 or abs(pose.scale - 1.0) > 1e-9):
            raise InputError(f"{path}: the pose of {scan.name} is not a rigid 3-D transform")
    return [
        Scan(s.index, name or s.name, s.cloud, pose, flag)
        for s, name, pose, flag in zip(scans, names, poses, fixed, strict=True)
    ]


def read_pairs_file(path: str, scans: list[Scan]) -> list[tuple[int, int]]:
    """Pairs given by the user: one ``source target`` (scan names or 0-based indices) a line, commas or
    blanks between, ``#`` comments."""
    from ...io.files import read_bytes

    data, _ = read_bytes(path)
    by_name = {s.name: s.index for s in scans}
    pairs: list[tuple[int, int]] = []
    for number, line in enumerate(data.decode("utf-8", errors="replace").splitlines(), start=1):
        text = line.split("#", 1)[0].replace(",", " ").split()
        if not text or text in (["source", "target"],):
            continue
        if len(text) != 2:
            raise InputError(f"{path}: line {number}: expected two scans (source target), found {len(text)} fields")
        ends = []
        for column, item in enumerate(text, start=1):
            if item in by_name:
                ends.append(by_name[item])
            elif item.isdigit() and int(item) < len(scans):
                ends.append(int(item))
            else:
                raise InputError(f"{path}: line {number}, column {column}: no scan named {item!r}")
        if ends[0] == ends[1]:
            raise InputError(f"{path}: line {number}: a scan paired with itself")
        pair = (ends[0], ends[1])
        if pair not in pairs and pair[::-1] not in pairs:
            pairs.append(pair)
    if not pairs:
        raise InputError(f"{path}: no pairs")
    return pairs


def _overlapping(a: Scan, b: Scan) -> bool:
    """Do the scans' bounding boxes, under their initial poses, meet (with a margin of 5 % of the larger)?"""
    boxes = []
    for scan in (a, b):
        sample = scan.cloud.points[:: max(1, scan.cloud.count // _DESCRIPTOR_SAMPLE)]
        moved = scan.init.apply(sample) if scan.init is not None else sample
        boxes.append((moved.min(axis=0), moved.max(axis=0)))
    margin = 0.05 * max(float(np.linalg.norm(hi - lo)) for lo, hi in boxes)
    return bool(np.all(boxes[0][0] - margin <= boxes[1][1]) and np.all(boxes[1][0] - margin <= boxes[0][1]))


def shape_descriptor(points: np.ndarray, scale: float) -> np.ndarray:
    """Osada et al. (2002) D2 shape distribution: the histogram of distances between random point pairs,
    over [0, scale]; invariant to the scan's pose, cheap, and close for scans of the same part."""
    rng = np.random.default_rng(0)
    sample = points[:: max(1, points.shape[0] // _DESCRIPTOR_SAMPLE)]
    i = rng.integers(0, sample.shape[0], _DESCRIPTOR_PAIRS)
    j = rng.integers(0, sample.shape[0], _DESCRIPTOR_PAIRS)
    distances = np.linalg.norm(sample[i] - sample[j], axis=1)
    histogram = np.histogram(distances, bins=_DESCRIPTOR_BINS, range=(0.0, scale))[0].astype(np.float64)
    return histogram / max(histogram.sum(), 1.0)


def candidate_pairs(
    scans: list[Scan], mode: str, window: int, budget: int
) -> tuple[list[tuple[int, int]], str, list[tuple[int, int]]]:
    """(pairs (source, target), how they were chosen, the other pairs ``auto`` may still register when the
    poses from the first pairs show them overlapping).

    ``all``: every pair. ``sequential``: each scan with the next ``window`` scans. ``auto``: every pair
    while there are at most ``budget``; past that, each scan with its ``window`` nearest neighbours by the
    D2 shape descriptor. Initial poses (every scan has one) keep only the pairs whose boxes overlap under
    them; in a sequential sweep they add such pairs beyond the window (loop closures) and the window's
    pairs are kept whatever the poses say.
    """
    if mode not in PAIR_MODES:
        raise InputError(f"--pairs must be one of {', '.join(PAIR_MODES)}, got {mode!r}")
    n = len(scans)
    more: list[tuple[int, int]] = []
    every = [(j, i) for i, j in combinations(range(n), 2)]  # the later scan onto the earlier
    if mode == "sequential":
        pairs = [(j, i) for i in range(n) for j in range(i + 1, min(n, i + 1 + window))]
        rule = f"sequential, window {window}"
    elif mode == "all":
        pairs, rule = every, "all pairs"
    else:
        scale = max(float(np.linalg.norm(s.cloud.points.max(axis=0) - s.cloud.points.min(axis=0))) for s in scans)
        descriptors = np.array([shape_descriptor(s.cloud.points, scale) for s in scans])
        distance = np.abs(descriptors[:, None, :] - descriptors[None, :, :]).sum(axis=2)
        if len(every) <= budget:
            pairs = every
            rule = f"auto: all {len(every)} pairs (budget {budget})"
        else:
            chosen: set[tuple[int, int]] = set()
            for i in range(n):
                order = sorted((float(distance[i, j]), j) for j in range(n) if j != i)
                for _, j in order[:window]:
                    chosen.add((max(i, j), min(i, j)))
            pairs = [p for p in every if p in chosen]
            rule = f"auto: {len(every)} pairs exceed the budget {budget}: each scan's {window} nearest by D2 shape"
            rule += ", then the pairs the poses found show overlapping"
            more = [p for p in every if p not in chosen]
        # Most similar first, so that the first edges connect the set and the poses they give can rule
        # out the pairs that do not overlap.
        pairs.sort(key=lambda p: (float(distance[p]), p))
        rule += ", most similar first; pairs the poses found so far show apart are not registered"
    if all(s.init is not None for s in scans) and mode == "sequential":  # loop closures the poses suggest
        extra = [p for p in every if p not in pairs and _overlapping(scans[p[0]], scans[p[1]])]
        rule += f"; {len(extra)} loop-closure pairs that overlap under the initial poses"
        pairs = [p for p in every if p in pairs or p in extra]
    elif all(s.init is not None for s in scans):
        kept = [p for p in pairs if _overlapping(scans[p[0]], scans[p[1]])]
        rule += f"; {len(pairs) - len(kept)} of {len(pairs)} dropped: no overlap under the initial poses"
        pairs = kept
        more = [p for p in more if _overlapping(scans[p[0]], scans[p[1]])]
    return pairs, rule, more
