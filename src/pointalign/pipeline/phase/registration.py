"""Global registration by phase correlation (De Castro & Morandi 1987): 2-D scans, and gravity-aligned
3-D clouds on bird's-eye-view rasters; the hypotheses then go through coarse ICP like the features'.

The clouds arrive centred (pipeline.clouds.registration works in local frames); the rasters are centred on the
origin, so a pulse at shift s (cells) is the translation s * cell between the local frames.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ...core.geometry.transform import Transform, rotation_difference_deg
from ...core.registration.icp import IcpResult
from ...core.registration.phase import rasterise, rotation_2d, search_rotation
from ...errors import DegenerateError, InputError, NoConsensusError
from ..clouds.global_registration import same_pose
from ..clouds.refine import IcpPlan, coarse_icp
from ..clouds.voxels import Grids
from ..options import AlignOptions

PHASE_MODELS = ("rigid", "yaw", "planar")  # what a rotation about the vertical and a shift can start
PHASE_CELLS = 128  # the finest raster spans the larger cloud's diameter in about this many cells
_LEVELS = 2  # rasters of 2 and 1 times the finest cell
_MIN_OCCUPIED = 16  # fewer occupied cells than this carry no shape to correlate
_TRIED = 8  # distinct hypotheses refined by ICP
_SHARP_SAMPLE = 20_000  # source points that judge a refined hypothesis
_AMBIGUOUS = 0.95  # a distinct pose fitting this well relative to the best: the data do not decide
# The normalised cross-power spectrum of unrelated rasters has random phases: the values of its inverse
# transform have a standard deviation of 1/sqrt(cells), and the highest of a few hundred correlations of
# 10^4-10^5 cells stays below about 6 of those. A pulse under CHANCE_PULSE / sqrt(cells) is chance.
CHANCE_PULSE = 8.0
_PLANES = {"z": (0, 1, 2), "x": (1, 2, 0), "y": (2, 0, 1)}  # up axis -> (horizontal a, horizontal b, up)


@dataclass(frozen=True)
class PhaseResult:
    start: Transform  # the chosen hypothesis, between the centred frames
    coarse: IcpResult  # coarse ICP from it
    detail: dict[str, Any]


def chance_floor(cells: int) -> float:
    """The pulse height that chance alone reaches on a raster of ``cells`` cells."""
    return CHANCE_PULSE / float(np.sqrt(cells))


def _radius(points: np.ndarray) -> float:
    """How far the cloud reaches from its (centred) origin: a high quantile, so a stray point does not
    set the raster's size."""
    return float(np.quantile(np.linalg.norm(points, axis=1), 0.995)) if points.shape[0] else 0.0


def _horizontal(points: np.ndarray, up: str) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) coordinates in the plane normal to ``up``, ordered so that a positive angle is a rotation
    about ``up`` by the right-hand rule, and the heights along ``up``."""
    if points.shape[1] == 2:
        return points, np.zeros(points.shape[0])
    a, b, u = _PLANES[up]
    return points[:, [a, b]], points[:, u]


def _embed(angle: float, shift: np.ndarray, height: float, dimension: int, up: str) -> Transform:
    if dimension == 2:
        return Transform(rotation_2d(angle), shift)
    a, b, u = _PLANES[up]
    rotation = np.eye(3)
    rotation[np.ix_([a, b], [a, b])] = rotation_2d(angle)
    translation = np.zeros(3)
    translation[[a, b]] = shift
    translation[u] = height
    return Transform(rotation, translation)


def phase_cell(source: np.ndarray, target: np.ndarray, requested: float | None, spacing: float) -> float:
    """The finest raster's cell: ``--phase-cell``, or the larger diameter over ``PHASE_CELLS`` (but not
    below two point spacings, where occupancy turns into speckle)."""
    if requested is not None:
        return requested
    diameter = 2.0 * max(_radius(source), _radius(target))
    return max(diameter / PHASE_CELLS, 2.0 * spacing, 1e-300)


def _grid_size(source: np.ndarray, target: np.ndarray, cell: float) -> int:
    """Cells a side: room for both clouds side by side (the phase wraps at the grid's width, so a
    shift up to the sum of the radii must be unique), a multiple of 4 for the coarser levels."""
    span = 2.0 * (_radius(source) + _radius(target)) / cell
    return int(4 * np.ceil(max(span, 32.0) / 4.0))


def _height_offset(
    source_plane: np.ndarray,
    source_height: np.ndarray,
    target_plane: np.ndarray,
    target_height: np.ndarray,
    cell: float,
    size: int,
) -> float:
    """The vertical offset: the median, over cells both clouds occupy, of the difference of their mean
    heights (ground and roofs alike)."""
    ones_s, ones_t = np.ones(source_plane.shape[0]), np.ones(target_plane.shape[0])
    count_s = rasterise(source_plane, cell, size, ones_s)
    count_t = rasterise(target_plane, cell, size, ones_t)
    both = (count_s > 0) & (count_t > 0)
    if not both.any():
        return 0.0
    mean_s = rasterise(source_plane, cell, size, source_height)[both] / count_s[both]
    mean_t = rasterise(target_plane, cell, size, target_height)[both] / count_t[both]
    return float(np.median(mean_t - mean_s))


def phase_hypotheses(
    source: np.ndarray, target: np.ndarray, cell: float, up: str, vertical: bool = True
) -> tuple[list[Transform], dict[str, Any]]:
    """Rotation and translation hypotheses (best pulse first) between centred clouds, in 2-D or about
    ``up`` in 3-D, from occupancy rasters at three levels; ``vertical`` False keeps the heights (the
    planar model)."""
    source_plane, source_height = _horizontal(source, up)
    target_plane, target_height = _horizontal(target, up)
    size = _grid_size(source_plane, target_plane, cell)
    cells = [cell * 2 ** (_LEVELS - 1 - k) for k in range(_LEVELS)]
    sizes = [size // 2 ** (_LEVELS - 1 - k) for k in range(_LEVELS)]
    targets = [rasterise(target_plane, c, n) for c, n in zip(cells, sizes, strict=True)]
    source_cells = int(rasterise(source_plane, cells[-1], sizes[-1]).sum())
    target_cells = int(targets[-1].sum())
    if min(source_cells, target_cells) < _MIN_OCCUPIED:
        raise DegenerateError(
            f"phase correlation: the clouds occupy {source_cells} and {target_cells} cells of {cell:.6g}, too few "
            f"to correlate (at least {_MIN_OCCUPIED}): use a smaller --phase-cell"
        )

    def render(angle: float, level: int) -> np.ndarray:
        return rasterise(source_plane @ rotation_2d(angle).T, cells[level], sizes[level])

    radius = max(_radius(source_plane), cell)
    first_step = float(np.clip(0.5 * cells[0] / radius, np.radians(0.25), np.radians(3.0)))
    search = search_rotation(render, targets, first_step)
    hypotheses = []
    for h in search.hypotheses:
        shift = h.shift * cells[-1]
        height = 0.0
        if source.shape[1] == 3 and vertical:
            moved = source_plane @ rotation_2d(h.angle).T + shift
            height = _height_offset(moved, source_height, target_plane, target_height, cells[-1], sizes[-1])
        hypotheses.append(_embed(h.angle, shift, height, source.shape[1], up))
    best = search.hypotheses[0]
    floor = chance_floor(size * size)
    if best.height < floor:
        raise NoConsensusError(
            f"phase correlation found no pulse above chance (highest {best.height:.4f}, chance reaches {floor:.4f}): "
            "the clouds do not show the same scene, or the overlap is too small"
        )
    detail = {
        "phase_cell": cell,
        "phase_grid": size,
        "phase_peak": best.height,
        "phase_chance_peak": floor,
        "phase_angle_deg": float(np.degrees(best.angle)),
        "phase_correlations": search.correlations,
        "phase_hypotheses": len(hypotheses),
        "phase_occupied_cells": [source_cells, target_cells],
    }
    return hypotheses, detail


def _sharp_fitness(grids: Grids, transform: Transform, distance: float, target_tree: Any) -> float:
    """The share of (a strided sample of) the full source within ``distance`` of the full target: at
    the final ICP distance, where a pose flipped along a corridor loses its doors and recesses, which
    the coarse level's voxel-wide distance forgives."""
    source = grids.clouds["source"]
    sample = source[:: max(1, source.shape[0] // _SHARP_SAMPLE)]
    found, _ = target_tree.nearest(transform.apply(sample), distance)
    return float(np.isfinite(found).mean())


def phase_registration(
    grids: Grids, options: AlignOptions, plan: IcpPlan, cell: float | None, up: str, target_tree: Any
) -> PhaseResult:
    """The start for fine ICP: phase-correlation hypotheses, each refined by coarse ICP; the best fit
    at the final ICP distance wins, and a distinct pose that fits within 5 % of it is an ambiguous
    registration."""
    source, target = grids.clouds["source"], grids.clouds["target"]
    if options.estimation.model not in PHASE_MODELS:
        raise InputError(
            "--pairing phase estimates a rotation and a translation, not a scale: "
            f"--model {options.estimation.model} is not one of {', '.join(PHASE_MODELS)}"
        )
    used_cell = phase_cell(source, target, cell, grids.spacing)
    hypotheses, detail = phase_hypotheses(source, target, used_cell, up, options.estimation.model != "planar")
    tried: list[tuple[Transform, IcpResult, float]] = []
    for start in hypotheses:
        if len(tried) == _TRIED:
            break
        if not any(same_pose(start, earlier, plan.voxel) for earlier, _, _ in tried):
            coarse = coarse_icp(grids, start, plan, options)
            tried.append((start, coarse, _sharp_fitness(grids, coarse.transform, plan.final_distance, target_tree)))
    tried.sort(key=lambda t: -t[2])  # stable: equal fitness keeps the order of the pulses
    (start, best, best_fit), rivals = tried[0], tried[1:]
    for _, rival, rival_fit in rivals:
        if rival_fit >= _AMBIGUOUS * best_fit and not same_pose(rival.transform, best.transform, plan.voxel):
            apart = rotation_difference_deg(rival.transform, best.transform)
            raise DegenerateError(
                f"ambiguous registration: phase correlation found two poses {apart:.0f} degrees apart that fit about "
                f"equally well (fitness {best_fit:.3f} and {rival_fit:.3f} within {plan.final_distance:.3g}); the "
                "scene's shape does not fix the pose (a symmetric room, a repetitive structure): give matched "
                "points or --pairing nearest --init"
            )
    detail["distinct_poses"] = len(tried)
    detail["phase_fitness"] = best_fit
    return PhaseResult(start, best, detail)
