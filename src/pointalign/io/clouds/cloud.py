"""The cloud value every reader returns and every writer takes: points plus what they carry."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..files import InputInfo

COLOUR_CHANNELS = ("red", "green", "blue", "alpha")

# Names under which formats store normals; a cloud's normals are rotated when it is transformed.
NORMAL_NAMES = (("nx", "ny", "nz"), ("normal_x", "normal_y", "normal_z"), ("normalx", "normaly", "normalz"))


@dataclass(frozen=True)
class Cloud:
    """Points (N, d) float64 and per-point attributes (each (N,) or (N, k), any dtype).

    ``faces`` are triangle indices for meshes; ``coordinate_dtype`` is how the file stored x, y, z
    (writers keep it); ``extras`` holds format-specific state a writer of the same format needs
    (a LAS header, a mesh object), and for text formats where each point stands: ``lines`` (the file
    line of each point) and ``columns`` (the 1-based file columns of x, y, z), for error messages.
    """

    points: np.ndarray
    attributes: dict[str, np.ndarray] = field(default_factory=dict)
    faces: np.ndarray | None = None
    info: InputInfo = field(default_factory=lambda: InputInfo("<memory>", "array", 0, ""))
    coordinate_dtype: np.dtype = field(default_factory=lambda: np.dtype(np.float64))
    extras: dict[str, Any] = field(default_factory=dict)
    dropped: int = 0  # points refused as non-finite under --nan drop

    @property
    def count(self) -> int:
        return int(self.points.shape[0])

    @property
    def dimension(self) -> int:
        return int(self.points.shape[1])

    def normal_names(self) -> tuple[str, str, str] | None:
        lowered = {name.lower(): name for name in self.attributes}
        for triple in NORMAL_NAMES:
            if all(n in lowered for n in triple):
                return tuple(lowered[n] for n in triple)  # type: ignore[return-value]
        return None

    def ids(self) -> list[str] | None:
        values = self.attributes.get("id")
        return None if values is None else [str(v) for v in values.tolist()]

    def select(self, mask: np.ndarray) -> Cloud:
        """The points where ``mask`` holds, attributes alongside (faces are dropped)."""
        extras = dict(self.extras)
        if "lines" in extras:
            extras["lines"] = extras["lines"][mask]
        return replace(
            self,
            points=self.points[mask],
            attributes={k: v[mask] for k, v in self.attributes.items()},
            faces=None,
            extras=extras,
        )

    def moved(self, points: np.ndarray, rotation: np.ndarray) -> Cloud:
        """The same cloud at new ``points``, its normals turned by ``rotation``."""
        attributes = dict(self.attributes)
        names = self.normal_names()
        if names is not None and rotation.shape == (3, 3):
            normals = np.column_stack([attributes[n].astype(np.float64) for n in names]) @ rotation.T
            for i, n in enumerate(names):
                attributes[n] = normals[:, i].astype(self.attributes[n].dtype)
        return replace(self, points=points, attributes=attributes)


def eight_bit_colours(attributes: dict[str, np.ndarray]) -> np.ndarray | None:
    """(N, 3, or 4 with alpha) uint8 colours from the red, green, blue [, alpha] attributes, for formats
    that store 8-bit colour (PCD's packed rgb, OBJ, GLB). LAS's 16-bit channels are scaled down; anything
    else (float colours in 0..1, say) is None, and the writer keeps the channels as fields or reports them."""
    channels = [attributes.get(c) for c in COLOUR_CHANNELS[:3]]
    if any(c is None or c.ndim != 1 or c.dtype.kind not in "uif" for c in channels):
        return None
    values = [np.asarray(c, dtype=np.float64) for c in channels]  # type: ignore[arg-type]
    if all(c.dtype == np.uint16 for c in channels) and any(v.size and v.max() > 255 for v in values):  # type: ignore[union-attr]
        values = [np.round(v / 257.0) for v in values]
    alpha = attributes.get("alpha")
    if alpha is not None and alpha.ndim == 1:
        values.append(np.asarray(alpha, dtype=np.float64))
    if any(v.size and (v.min() < 0 or v.max() > 255 or not np.array_equal(v, np.round(v))) for v in values):
        return None
    return np.column_stack(values).astype(np.uint8)
