"""pointalign: estimate the transform that maps a source point set onto a target.

    import pointalign
    T = pointalign.fit(source, target, model="rigid")            # matched (N, d) points -> Transform
    r = pointalign.ransac(source, target, threshold="1%")         # RansacResult: .transform, .inliers
    res = pointalign.align("scan_a.ply", "scan_b.ply")            # AlignResult; .to_dict() is the document
    c = pointalign.check("moved.ply", "scan_b.ply")               # CheckResult: how well one lies on the other
    cloud = pointalign.read_cloud("scan.las")                     # Cloud: .points, .attributes, .info
    moved = pointalign.apply(T, cloud)                            # the cloud moved, normals turned
    many = pointalign.register("scans/")                          # .poses: name -> Transform

Also: ``estimate`` (fit with its conditioning), ``AlignOptions`` (every option of ``align``), ``Transform``,
``read_transform``, ``align_trajectories`` / ``TrajectoryOptions`` / ``read_trajectory`` (evo's APE and RPE),
and the errors, all ``PointAlignError``: ``InputError``, ``DegenerateError``, ``NoConsensusError``,
``NotConvergedError``, ``RowsDoNotCorrespondError``, ``UnverifiedError``, ``InternalError``. docs/api.md has
every argument. The names load lazily, so that ``pointalign --help`` and the correspondence path start fast.
"""

from __future__ import annotations

from .version import __version__

TYPE_CHECKING = False  # typing's flag without importing typing: the console script's first 0.03 s, before
# its Ctrl-C guard (cli/main.py), stay short; mypy reads any TYPE_CHECKING as true

_EXPORTS = {
    "fit": ("pointalign.library", "fit"),
    "estimate": ("pointalign.core.estimators.closed_form", "estimate"),
    "ransac": ("pointalign.library", "ransac"),
    "Transform": ("pointalign.core.geometry.transform", "Transform"),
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
    "read_cloud": ("pointalign.library", "read_cloud"),
    "check": ("pointalign.library", "check"),
    "apply": ("pointalign.library", "apply"),
    "register": ("pointalign.library", "register"),
}

_SUBPACKAGES = ("cli", "core", "io", "pipeline", "report", "samples")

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
    "apply",
    "check",
    "estimate",
    "fit",
    "ransac",
    "read_cloud",
    "read_trajectory",
    "read_transform",
    "register",
]

if TYPE_CHECKING:
    from .core.estimators.closed_form import estimate
    from .core.geometry.transform import Transform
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
    from .library import align, apply, check, fit, ransac, read_cloud, register
    from .pipeline.options import AlignOptions
    from .pipeline.result import AlignResult
    from .pipeline.trajectories.evaluation import TrajectoryOptions, align_trajectories


def __getattr__(name: str) -> object:
    if name in _EXPORTS:
        import importlib

        module, attribute = _EXPORTS[name]
        return getattr(importlib.import_module(module), attribute)
    if name in _SUBPACKAGES:  # pointalign.core.robust.ransac without importing it first, as before the lazy names
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module 'pointalign' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
