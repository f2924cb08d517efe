"""Phase correlation: the rotation and translation of a replica from finite Fourier transforms.

De Castro & Morandi (1987), "Registration of translated and rotated images using finite Fourier
transforms", IEEE PAMI 9(5). For a translated replica b(x) = a(x - s) the normalised cross-power spectrum
is a pure phase, B A* / |B A*| = exp(-j2π ξ·s) (their eq. 3), whose inverse transform is a pulse at s. For
a rotated and translated replica the shift theorem holds only once the rotation is undone (their eq. 5,
S_t(ξ, η) = e^{-j2π(ξx0+ηy0)} S_0(ξ cos θ0 + η sin θ0, -ξ sin θ0 + η cos θ0)), so θ0 is the rotation
that makes the phase correlation a sharp pulse again, and (x0, y0) is that pulse. Here θ is found by a
coarse-to-fine search over the full circle for the highest pulse (the paper's own procedure), on
rasters of growing resolution. numpy only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..geometry.transform import FloatArray

_TAPER = 0.125  # share of each border a Tukey window tapers to zero (the paper's edge effects)
_CANDIDATES = 12  # rotations carried from one level of the search to the next
_PEAK_EXCLUSION = 3  # cells around a pulse that belong to it (a second pulse lies further away)


@dataclass(frozen=True)
class Pulse:
    """One peak of a phase-correlation surface: its height (1 for a perfect replica, about 1/sqrt(cells)
    for noise), its energy (the 3 x 3 cells around it: a pulse between two cells splits its height,
    not its energy, so the rotation search compares energies) and the shift of the target against the
    source, in cells, refined below one cell."""

    height: float
    shift: FloatArray
    energy: float = 0.0


@dataclass(frozen=True)
class PhaseHypothesis:
    """A rotation (radians, of the source about its raster's centre) and the shift that follows it (in
    the units of the raster's cells times ``cell``), with the pulse height that supports them."""

    angle: float
    shift: FloatArray
    height: float


def tukey_window(shape: tuple[int, int], taper: float = _TAPER) -> FloatArray:
    """An apodising window: 1 inside, a cosine taper to 0 over ``taper`` of each border."""

    def one(n: int) -> FloatArray:
        x = (np.arange(n) + 0.5) / n
        edge = np.minimum(x, 1.0 - x) / taper
        return np.where(edge >= 1.0, 1.0, 0.5 - 0.5 * np.cos(np.pi * np.clip(edge, 0.0, 1.0)))

    return np.outer(one(shape[0]), one(shape[1]))


def rasterise(points: FloatArray, cell: float, size: int, weights: FloatArray | None = None) -> FloatArray:
    """Occupancy (or summed ``weights``) of ``points`` (N, 2), given about their own centre, on a
    ``size`` x ``size`` grid of ``cell`` centred on the origin. Points outside the grid are left out."""
    index = np.floor(points / cell + size / 2.0).astype(np.int64)
    inside = ((index >= 0) & (index < size)).all(axis=1)
    flat = index[inside, 0] * size + index[inside, 1]
    if weights is None:
        image = np.zeros(size * size)
        image[flat] = 1.0
    else:
        image = np.bincount(flat, weights=weights[inside], minlength=size * size).astype(np.float64)
    return image.reshape(size, size)


def spectrum(image: FloatArray, window: FloatArray) -> np.ndarray:
    return np.fft.rfft2((image - image.mean()) * window)


def correlation_surface(source_spectrum: np.ndarray, target_spectrum: np.ndarray, shape: tuple[int, int]) -> FloatArray:
    """The inverse transform of the normalised cross-power spectrum (De Castro & Morandi, eq. 3):
    a pulse at the shift s for which target(x) = source(x - s)."""
    cross = target_spectrum * np.conj(source_spectrum)
    magnitude = np.abs(cross)
    floor = 1e-12 * float(magnitude.max()) if magnitude.size else 0.0
    cross = np.where(magnitude > floor, cross / np.maximum(magnitude, floor), 0.0)
    return np.fft.irfft2(cross, s=shape)


def _subcell(surface: FloatArray, i: int, j: int) -> FloatArray:
    """A parabola through the peak and its two neighbours on each axis (wrapping): the sub-cell offset."""
    n0, n1 = surface.shape
    offsets = []
    for left, middle, right in (
        (surface[(i - 1) % n0, j], surface[i, j], surface[(i + 1) % n0, j]),
        (surface[i, (j - 1) % n1], surface[i, j], surface[i, (j + 1) % n1]),
    ):
        curvature = left - 2.0 * middle + right
        offsets.append(0.5 * (left - right) / curvature if curvature < 0 else 0.0)
    return np.clip(np.array(offsets), -0.5, 0.5)


def pulses(surface: FloatArray, count: int = 2) -> list[Pulse]:
    """The ``count`` highest pulses, each at least ``_PEAK_EXCLUSION`` cells from a higher one; shifts
    wrapped to (-n/2, n/2]."""
    work = surface.copy()
    n0, n1 = surface.shape
    found: list[Pulse] = []
    for _ in range(count):
        flat = int(np.argmax(work))
        i, j = divmod(flat, n1)
        height = float(surface[i, j])
        shift = np.array([i, j], dtype=np.float64) + _subcell(surface, i, j)
        shift = (shift + np.array([n0, n1]) / 2.0) % np.array([n0, n1]) - np.array([n0, n1]) / 2.0
        near_rows, near_cols = np.arange(i - 1, i + 2) % n0, np.arange(j - 1, j + 2) % n1
        energy = float(np.clip(surface[np.ix_(near_rows, near_cols)], 0.0, None).sum())
        found.append(Pulse(height, shift, energy))
        rows = np.arange(i - _PEAK_EXCLUSION, i + _PEAK_EXCLUSION + 1) % n0
        cols = np.arange(j - _PEAK_EXCLUSION, j + _PEAK_EXCLUSION + 1) % n1
        work[np.ix_(rows, cols)] = -np.inf
    return found


Render = Callable[[float, int], FloatArray]  # (angle, level) -> the rotated source's raster at that level


@dataclass(frozen=True)
class RotationSearch:
    """The result of the search: hypotheses best first (each a distinct rotation, and for the best one
    also its second translation pulse), and how many correlations were computed."""

    hypotheses: tuple[PhaseHypothesis, ...]
    correlations: int


def search_rotation(
    render: Render,
    targets: list[FloatArray],
    first_step: float,
    full_circle: bool = True,
    unrotated: bool = False,
) -> RotationSearch:
    """Coarse-to-fine search over θ for the highest phase-correlation pulse.

    ``targets[k]`` is the target's raster at level k (coarse first); ``render(θ, k)`` is the source's,
    rotated by θ. Level 0 scans the whole circle at ``first_step``; each later level halves the cells and
    searches ±1.5 steps of the level above around each of the best ``_CANDIDATES`` rotations, at a third
    of its step; a parabola through the last level's three best angles refines θ. ``unrotated`` adds the
    source as it is (θ = 0, scored on the finest level) to the hypotheses: a source rendered by resampling
    (an image turned by interpolation) is blurred at every other angle, so an exact replica's pulse of 1 is
    found only there, and the blur spreads the pulse's energy, which the search compares, above it.
    """
    windows = [tukey_window(t.shape) for t in targets]
    target_spectra = [spectrum(t, w) for t, w in zip(targets, windows, strict=True)]
    correlations = 0

    def score(angle: float, level: int) -> list[Pulse]:
        nonlocal correlations
        correlations += 1
        source = spectrum(render(angle, level), windows[level])
        return pulses(correlation_surface(source, target_spectra[level], targets[level].shape))

    span = 2.0 * np.pi if full_circle else first_step
    angles = np.arange(0.0, span, first_step)
    heights = np.array([score(float(a), 0)[0].energy for a in angles])
    candidates = _local_maxima(angles, heights, _CANDIDATES)
    step = first_step
    for level in range(1, len(targets)):
        step_below = step / 3.0
        refined = []
        for angle in candidates:
            trial = angle + step_below * np.arange(-4, 5)
            trial_heights = [score(float(a), level)[0].energy for a in trial]
            refined.append(float(trial[int(np.argmax(trial_heights))]))
        candidates = _distinct(refined, step_below)
        step = step_below
    last = len(targets) - 1
    hypotheses: list[PhaseHypothesis] = []
    for angle in candidates:
        # Parabolic refinement of the angle on the finest level, then the pulse at that angle.
        around = [angle - step, angle, angle + step]
        h = [score(a, last)[0].energy for a in around]
        curvature = h[0] - 2.0 * h[1] + h[2]
        best = angle + (0.5 * (h[0] - h[2]) / curvature * step if curvature < 0 else 0.0)
        found = score(best, last)
        hypotheses.append(PhaseHypothesis(_wrap(best), found[0].shift, found[0].height))
        if len(found) > 1:
            hypotheses.append(PhaseHypothesis(_wrap(best), found[1].shift, found[1].height))
    if unrotated:
        found = score(0.0, last)
        hypotheses.extend(PhaseHypothesis(0.0, pulse.shift, pulse.height) for pulse in found)
    hypotheses.sort(key=lambda h: -h.height)
    return RotationSearch(tuple(hypotheses), correlations)


def _wrap(angle: float) -> float:
    return float((angle + np.pi) % (2.0 * np.pi) - np.pi)


def _local_maxima(angles: FloatArray, heights: FloatArray, count: int) -> list[float]:
    """The ``count`` highest local maxima of a circular score (ties keep the earlier angle)."""
    left, right = np.roll(heights, 1), np.roll(heights, -1)
    peaks = np.flatnonzero((heights >= left) & (heights >= right))
    if peaks.size == 0:
        peaks = np.arange(heights.size)
    order = peaks[np.argsort(-heights[peaks], kind="stable")]
    return [float(angles[k]) for k in order[:count]]


def _distinct(angles: list[float], step: float) -> list[float]:
    kept: list[float] = []
    for angle in angles:
        if all(abs(_wrap(angle - other)) > 1.5 * step for other in kept):
            kept.append(angle)
    return kept


def rotation_2d(angle: float) -> FloatArray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]]) + 0.0  # + 0.0: no -0 in the identity
