"""Two grey images registered by phase correlation (De Castro & Morandi 1987): a rotation and a
translation in pixels, x along the columns and y along the rows (origin at the first pixel's centre)."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from ...core.estimators.conditioning import image_conditioning
from ...core.geometry.transform import Transform, rotation_difference_deg
from ...core.registration.phase import rotation_2d, search_rotation
from ...core.statistics.metrics import residual_stats
from ...errors import DegenerateError, InputError, NoConsensusError
from ...io.image import GreyImage, read_image
from ..options import AlignOptions
from ..result import AlignResult
from .registration import chance_floor

_LEVELS = 3
# The search correlates a thousand rotated copies (a 512 x 512 pair takes about 20 s, a 1024 x 1024 one 100 s, two
# 8000 x 8000 ones hours and gigabytes): larger images are registered on copies reduced to at most this many pixels.
PHASE_PIXELS = 1 << 18
_AMBIGUOUS_PULSE = 0.8  # a distinct pose whose pulse is within 20 % of the best: the image does not decide
_SAME_POSE_DEG = 2.0
_SAME_POSE_PIXELS = 3.0
_SWAP = np.array([[0.0, 1.0], [1.0, 0.0]])  # (x, y) <-> (row, column)


def align_images(source: str, target: str, opts: AlignOptions, started: float) -> AlignResult:
    """``align`` of two grey images: phase correlation of the pixels themselves; no points, so no residuals."""
    if opts.estimation.pairing not in ("auto", "phase"):
        raise InputError(
            f"two images are registered by phase correlation: --pairing phase, not {opts.estimation.pairing}"
        )
    if opts.estimation.model != "rigid":
        raise InputError(
            f"two images are registered by a rotation and a translation: --model rigid, not {opts.estimation.model}"
        )
    a, b = read_image(source, PHASE_PIXELS), read_image(target, PHASE_PIXELS)
    factor = max(a.reduced, b.reduced)
    a, b = _reduced_to(a, factor), _reduced_to(b, factor)
    read_done = time.perf_counter()
    with threadpool_limits(limits=1, user_api="blas"):
        transform, detail = register_images(a, b)
    warnings: tuple[str, ...] = ()
    if factor > 1:
        transform = _at_full_size(transform, factor)
        detail["phase_reduced_by"] = factor
        sizes = " and ".join(f"{w} x {h}" for w, h in (a.size, b.size))
        warnings = (
            f"{source}, {target}: registered on copies reduced {factor} times ({sizes} pixels; phase correlation "
            f"works on at most {PHASE_PIXELS:,}): the translation is good to about {factor} pixels",
        )
    estimated = time.perf_counter()
    empty = np.zeros(0)
    timing = {"read": read_done - started, "estimate": estimated - read_done, "total": time.perf_counter() - started}
    return AlignResult(
        transform=transform,
        model=opts.estimation.model,
        method="phase",
        pairing="phase",
        residuals=empty,
        inlier_mask=np.zeros(0, dtype=bool),
        stats=residual_stats(empty),
        inlier_threshold=None,
        conditioning=image_conditioning(a.pixels, b.pixels),
        inputs=(a.info, b.info),
        timing=timing,
        pairing_detail=detail,
        warnings=warnings,
    )


def _reduced_to(image: GreyImage, factor: int) -> GreyImage:
    """``image`` reduced by ``factor`` in all (a power of two, at least the image's own reduction)."""
    if image.reduced == factor:
        return image
    return replace(image, pixels=_reduce(image.pixels, factor // image.reduced), reduced=factor)


def _at_full_size(transform: Transform, factor: int) -> Transform:
    """The transform between images reduced by ``factor`` as one between the files' pixels: a reduced pixel
    u covers the file's pixels f·u … f·u + f − 1, centred at x = f·u + c with c = (f − 1) / 2, so
    x' = R x + f·t + (I − R) c."""
    centre = np.full(2, (factor - 1) / 2.0)
    return Transform(transform.rotation, factor * transform.translation + centre - transform.rotation @ centre)


def _canvas(pixels: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    canvas = np.zeros(shape)
    canvas[: pixels.shape[0], : pixels.shape[1]] = pixels
    return canvas


def _reduce(image: np.ndarray, factor: int) -> np.ndarray:
    rows, cols = image.shape[0] // factor, image.shape[1] // factor
    return image[: rows * factor, : cols * factor].reshape(rows, factor, cols, factor).mean(axis=(1, 3))


def _rotated(image: np.ndarray, angle: float) -> np.ndarray:
    """The image turned by ``angle`` about its centre, in (x, y) = (column, row) coordinates:
    out(x) = in(R⁻¹ (x − c) + c), bilinear, zero outside."""
    from scipy import ndimage

    centre = (np.array(image.shape[::-1], dtype=np.float64) - 1.0) / 2.0
    inverse = rotation_2d(-angle)
    matrix = _SWAP @ inverse @ _SWAP
    offset = _SWAP @ (centre - inverse @ centre)
    return ndimage.affine_transform(image, matrix, offset=offset, order=1, cval=0.0)


def register_images(source: GreyImage, target: GreyImage) -> tuple[Transform, dict[str, Any]]:
    """The rotation and translation (pixels) that map the source image onto the target."""
    for image in (source, target):
        if float(np.ptp(image.pixels)) <= 0.0:
            raise DegenerateError(f"{image.info.path}: the image is uniform: there is nothing to correlate")
    rows = max(source.pixels.shape[0], target.pixels.shape[0])
    cols = max(source.pixels.shape[1], target.pixels.shape[1])
    shape = (int(4 * np.ceil(rows / 4)), int(4 * np.ceil(cols / 4)))
    factors = [2 ** (_LEVELS - 1 - k) for k in range(_LEVELS)]
    sources = [_reduce(_canvas(source.pixels, shape), f) for f in factors]
    targets = [_reduce(_canvas(target.pixels, shape), f) for f in factors]

    def render(angle: float, level: int) -> np.ndarray:
        return _rotated(sources[level], angle)

    radius = 0.5 * float(np.hypot(*shape))
    first_step = float(np.clip(0.5 * factors[0] / radius, np.radians(0.25), np.radians(3.0)))
    search = search_rotation(render, targets, first_step, unrotated=True)
    centre = (np.array(shape[::-1], dtype=np.float64) - 1.0) / 2.0
    poses = []
    for h in search.hypotheses:
        rotation = rotation_2d(h.angle)
        shift = h.shift[::-1]  # (row, column) cells at the finest level -> (x, y) pixels
        poses.append((Transform(rotation, centre + shift - rotation @ centre), h.height))
    best, height = poses[0]
    floor = chance_floor(shape[0] * shape[1])
    detail: dict[str, Any] = {
        "phase_grid": list(shape),
        "phase_peak": height,
        "phase_chance_peak": floor,
        "phase_correlations": search.correlations,
        "phase_hypotheses": len(poses),
        "image_coordinates": "x = column, y = row, pixels, origin at the first pixel's centre",
    }
    if height < floor:
        raise NoConsensusError(
            f"phase correlation found no pulse above chance (highest {height:.4f}, chance reaches {floor:.4f}): "
            "the images do not show the same scene"
        )
    for rival, rival_height in poses[1:]:
        apart = rotation_difference_deg(rival, best)
        moved = float(np.linalg.norm(rival.translation - best.translation))
        if rival_height >= _AMBIGUOUS_PULSE * height and (apart > _SAME_POSE_DEG or moved > _SAME_POSE_PIXELS):
            raise DegenerateError(
                f"ambiguous registration: two poses {apart:.0f} degrees apart correlate about equally well (pulses "
                f"{height:.3f} and {rival_height:.3f}); the image's pattern does not fix the pose"
            )
    detail["phase_angle_deg"] = float(np.degrees(search.hypotheses[0].angle))
    return best, detail
