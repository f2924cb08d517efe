"""pointalign: estimate the transform that maps a source point set onto a target.

The names below load lazily so that ``pointalign --help`` and the correspondence path start fast.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from .version import __version__

_EXPORTS = {
    "fit": ("pointalign.library", "fit"),
    "estimate": ("pointalign.core.closed_form", "estimate"),
    "ransac": ("pointalign.library", "ransac"),
    "Transform": ("pointalign.core.transform", "Transform"),
    "align": ("pointalign.library", "align"),
    "AlignOptions": ("pointalign.pipeline.options", "AlignOptions"),
    "AlignResult": ("pointalign.pipeline.result", "AlignResult"),
    "read_transform": ("pointalign.io.transforms", "read_transform"),
    "PointAlignError": ("pointalign.errors", "PointAlignError"),
    "InputError": ("pointalign.errors", "InputError"),
    "DegenerateError": ("pointalign.errors", "DegenerateError"),
    "NoConsensusError": ("pointalign.errors", "NoConsensusError"),
    "NotConvergedError": ("pointalign.errors", "NotConvergedError"),
    "align_trajectories": ("pointalign.pipeline.trajectories.evaluation", "align_trajectories"),
    "TrajectoryOptions": ("pointalign.pipeline.trajectories.evaluation", "TrajectoryOptions"),
    "read_trajectory": ("pointalign.io.trajectories.formats", "read_trajectory"),
    "RowsDoNotCorrespondError": ("pointalign.errors", "RowsDoNotCorrespondError"),
    "UnverifiedError": ("pointalign.errors", "UnverifiedError"),
    "InternalError": ("pointalign.errors", "InternalError"),
}

__all__ = [
    "AlignOptions",
    "AlignResult",
    "DegenerateError",
    "InputError",
    "InternalError",
    "NoConsensusError",
    "NotConvergedError",
    "PointAlignError",
    "RowsDoNotCorrespondError",
    "TrajectoryOptions",
    "Transform",
    "UnverifiedError",
    "__version__",
    "align",
    "align_trajectories",
    "estimate",
    "fit",
    "ransac",
    "read_trajectory",
    "read_transform",
]

if TYPE_CHECKING:
    from .core.closed_form import estimate
    from .core.transform import Transform
    from .errors import (
        DegenerateError,
        InputError,
        InternalError,
        NoConsensusError,
        NotConvergedError,
        PointAlignError,
        RowsDoNotCorrespondError,
        UnverifiedError,
    )
    from .io.trajectories.formats import read_trajectory
    from .io.transforms import read_transform
    from .library import align, fit, ransac
    from .pipeline.options import AlignOptions
    from .pipeline.result import AlignResult
    from .pipeline.trajectories.evaluation import TrajectoryOptions, align_trajectories


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        import importlib

        module, attribute = _EXPORTS[name]
        return getattr(importlib.import_module(module), attribute)
    raise AttributeError(f"module 'pointalign' has no attribute {name!r}")
