"""Grey images for phase correlation of the images themselves (De Castro & Morandi's own case)."""

from __future__ import annotations

import io
import os
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, MissingDependencyError
from .files import InputInfo, extension, read_bytes

IMAGE_EXTENSIONS = ("png", "jpg", "jpeg", "tif", "tiff", "bmp", "pgm", "ppm")
MAX_PIXELS = 64_000_000  # a larger image is refused before it is decoded (a decompression bomb)


@dataclass(frozen=True)
class GreyImage:
    """Intensities (rows, columns) as float64 in 0..1, and what was read: ``reduced`` > 1 when the pixels
    are a copy reduced by that factor (each the mean of ``reduced`` x ``reduced`` pixels of the file)."""

    pixels: np.ndarray
    info: InputInfo
    size: tuple[int, int] = (0, 0)  # the file's width and height
    reduced: int = 1


def reduction(width: int, height: int, pixels: int) -> int:
    """The smallest power of two that reduces a ``width`` x ``height`` image to at most ``pixels`` pixels."""
    factor = 1
    while -(-width // factor) * -(-height // factor) > pixels:
        factor *= 2
    return factor


def is_image(path: object) -> bool:
    return isinstance(path, (str, os.PathLike)) and extension(os.fspath(path)) in IMAGE_EXTENSIONS


def read_image(path: str, max_pixels: int | None = None) -> GreyImage:
    """A grey image; colour images are converted with ITU-R 601 luma (Pillow's "L" and "F" modes). With
    ``max_pixels``, a larger image is reduced (Pillow's box reduction, by a power of two) before its pixels
    become float64."""
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - Pillow is a dependency
        raise MissingDependencyError("reading images needs Pillow: pip install pillow") from None
    data, digest = read_bytes(path)
    if not data:
        raise InputError(f"{path}: the file is empty")
    try:
        with Image.open(io.BytesIO(data)) as image:
            width, height = image.size
            if width * height > MAX_PIXELS:
                raise InputError(f"{path}: {width} x {height} pixels is more than {MAX_PIXELS:,} (refused)")
            if width < 8 or height < 8:
                raise InputError(f"{path}: {width} x {height} pixels is too small to correlate (at least 8 x 8)")
            frame = image.convert("F") if image.mode in ("I", "I;16", "F") else image.convert("L")
            factor = 1 if max_pixels is None else reduction(width, height, max_pixels)
            if factor > 1:
                frame = frame.reduce(factor)
            pixels = np.asarray(frame, dtype=np.float64)
    except InputError:
        raise
    except (OSError, ValueError, Image.DecompressionBombError) as exc:
        raise InputError(f"{path}: not a readable image ({exc})") from None
    top = float(pixels.max()) if pixels.size else 0.0
    scale = 255.0 if frame.mode == "L" else (top if top > 0 else 1.0)
    if not np.isfinite(pixels).all():
        raise InputError(f"{path}: the image holds non-finite values")
    info = InputInfo(path, extension(path), int(width * height), digest.hexdigest())
    return GreyImage(pixels / scale, info, (width, height), factor)
