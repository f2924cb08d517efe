"""The Python API (``pointalign.align``, ``fit``, ``ransac``): the CLI's engine, with the CLI's manners.

Each function takes points as a NumPy array, a path of any file the CLI reads, an Open3D ``PointCloud``, a
trimesh ``PointCloud`` or ``Trimesh``, or anything else with ``.points`` or ``.vertices``; distances as a
number or a percentage of the target's bounding-box diagonal (``"1%"``), as the CLI's options do. Every failure is
a :class:`pointalign.PointAlignError`: a misspelt keyword is told the name it was probably meant to be, an array
of the wrong shape or with NaN says which, and anything unexpected arrives as :class:`InternalError` with the
original exception chained.
"""

from __future__ import annotations

import functools
import inspect
import os
import re
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from . import defaults
from .core.geometry.moments import real_array
from .errors import InputError, InternalError, PointAlignError, suggestion

if TYPE_CHECKING:
    from .core.geometry.transform import Transform
    from .core.robust.ransac import RansacResult
    from .io.clouds.cloud import Cloud
    from .pipeline.check import CheckResult
    from .pipeline.result import AlignResult

F = TypeVar("F", bound=Callable[..., Any])
_FLAG = re.compile(r"--([a-z][a-z0-9]*(?:-[a-z0-9]+)*)(?: ([\w.%+-]+))?")
# The words that follow a flag as its value in the pipeline's messages (``--pairing features``).
_CHOICES = {
    *("auto", "index", "id", "features", "nearest", "phase", "mutual", "ratio"),
    *("rigid", "similarity", "translation", "yaw", "yaw-similarity", "planar", "svd", "quaternion"),
    *("snooping", "point", "plane", "tukey", "huber", "trimmed", "none", "numpy", "open3d", "x", "y", "z"),
    *("always", "never", "error", "drop", "position_vector", "coordinate_frame"),
}


def in_keywords(message: str) -> str:
    """A message written for the command line, in the library's words: ``--pairing features`` is the
    keyword ``pairing="features"``, ``--threshold 0.05`` is ``threshold=0.05``, ``--ransac`` is ``ransac=True``
    (the CLI's flags are the keywords, kebab-cased)."""
    from .pipeline.options import AlignOptions

    types = AlignOptions.types()

    def keyword(match: re.Match[str]) -> str:
        name, value = match.group(1).replace("-", "_"), match.group(2)
        if name not in types:
            return match.group(0)
        if value in _CHOICES:
            return f'{name}="{value}"'
        if value is not None and re.fullmatch(r"[-+]?[0-9.]+(?:[eE][-+]?[0-9]+)?%?", value):
            return f'{name}="{value}"' if value.endswith("%") else f"{name}={value}"
        rest = f" {value}" if value is not None else ""
        return (f"{name}=True" if types[name] == "bool" else f"{name}=") + rest

    return _FLAG.sub(keyword, message)


def unknown_keyword(function: str, name: str, known: list[str]) -> InputError:
    return InputError(f"{function}() got an unknown keyword {name!r}{suggestion(name, known)}")


def _library_boundary(function: F) -> F:
    """Check the keywords against the signature (suggesting the nearest name) and turn any failure that is
    not already a PointAlignError into one."""
    signature = inspect.signature(function)
    names = [p for p, v in signature.parameters.items() if v.kind is not v.VAR_KEYWORD]
    takes_more = any(v.kind is v.VAR_KEYWORD for v in signature.parameters.values())

    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        if not takes_more:
            for key in kwargs:
                if key not in names:
                    raise unknown_keyword(function.__name__, key, names)
        try:
            signature.bind(*args, **kwargs)
        except TypeError as exc:
            raise InputError(f"{function.__name__}(): {exc}") from None
        try:
            return function(*args, **kwargs)
        except PointAlignError as exc:
            if exc.args and isinstance(exc.args[0], str):
                exc.args = (in_keywords(exc.args[0]), *exc.args[1:])
            raise
        except (ValueError, TypeError, ArithmeticError, np.linalg.LinAlgError, OSError) as exc:
            raise InputError(f"{function.__name__}(): {exc}") from exc
        except Exception as exc:
            raise InternalError(f"{function.__name__}(): {type(exc).__name__}: {exc}") from exc

    return wrapper  # type: ignore[return-value]


def _kind_of(value: Any) -> str:
    module = type(value).__module__.split(".")[0]
    return module if module in ("open3d", "trimesh") else type(value).__name__


def _object_points(value: Any, name: str) -> np.ndarray | None:
    """The (N, d) coordinates of a cloud or mesh object (Open3D, trimesh, or anything with .points/.vertices)."""
    for attribute in ("points", "vertices"):
        held = getattr(value, attribute, None)
        if held is not None and not callable(held):
            return real_array(held, name)
    return None


def _is_path(value: Any) -> bool:
    return isinstance(value, (str, bytes, os.PathLike))


def as_cloud(value: Any, name: str, nan: str = defaults.NAN, any_dimension: bool = False) -> Any:
    """A :class:`pointalign.io.clouds.cloud.Cloud` from any accepted input (paths are read as the CLI reads them)."""
    from .io.clouds.cloud import Cloud
    from .io.clouds.formats import read_cloud
    from .io.files import InputInfo

    if isinstance(value, Cloud):
        return value
    if _is_path(value):
        return read_cloud(os.fsdecode(value), nan)
    points = _object_points(value, name)
    if points is not None:
        described = f"<{name} {type(value).__name__}>"
        fmt = _kind_of(value)
    else:
        try:
            points = real_array(value, name)
        except (TypeError, ValueError):
            raise InputError(
                f"{name}: expected an (N, 2) or (N, 3) array, a path, or a cloud with .points or .vertices; "
                f"got {type(value).__name__}"
            ) from None
        described, fmt = f"<{name} array>", "array"
    if points.ndim != 2 or (points.shape[1] not in (2, 3) and not (any_dimension and points.shape[1] >= 1)):
        wanted = "an (N, d)" if any_dimension else "an (N, 2) or (N, 3)"
        raise InputError(f"{name} points must be {wanted} array, got shape {points.shape}")
    if points.shape[0] == 0:
        raise InputError(f"{name}: no points")
    # One sum is finite exactly when every value is (unless huge values overflow it): the row-wise test, five
    # times slower on a million points, runs only then.
    with np.errstate(over="ignore", invalid="ignore"):
        total = points.sum()
    if not np.isfinite(total) and not (finite := np.isfinite(points).all(axis=1)).all():
        row = int(np.flatnonzero(~finite)[0])
        values = ", ".join(repr(float(v)) for v in points[row])
        raise InputError(f"{name}: point {row} is not finite (NaN or Inf): ({values})")
    return Cloud(np.ascontiguousarray(points), info=InputInfo(described, fmt, int(points.shape[0]), ""))


def as_points(value: Any, name: str) -> np.ndarray:
    """(N, d) float64 coordinates of any accepted input (matched points may have any dimension)."""
    return as_cloud(value, name, any_dimension=True).points  # type: ignore[no-any-return]


def _distance(value: Any, what: str, target: np.ndarray) -> float:
    """A number, or a percentage of the target's bounding-box diagonal (``"1%"``), in data units."""
    from .core.geometry.sampling import bounding_diagonal
    from .pipeline.options import Distance

    parsed = Distance.parse(value, what)
    return parsed.resolve(bounding_diagonal(target)) if parsed.percent else parsed.value


@_library_boundary
def fit(
    source: Any,
    target: Any,
    model: str = defaults.MODEL,
    weights: Any | None = None,
    method: str = defaults.METHOD,
    up: str = defaults.UP,
) -> Transform:
    """The closed-form transform (Arun 1987, Umeyama 1991; Horn 1987 with ``method="quaternion"``) that maps
    the matched points ``source`` onto ``target``: a :class:`pointalign.Transform`."""
    from .core.estimators.closed_form import fit as closed_form_fit

    x, y = as_points(source, "source"), as_points(target, "target")
    return closed_form_fit(x, y, model=model, weights=weights, method=method, up=up)


@_library_boundary
def ransac(
    source: Any,
    target: Any,
    threshold: float | str,
    model: str = defaults.MODEL,
    confidence: float = defaults.CONFIDENCE,
    max_iterations: int = defaults.MAX_ITERATIONS,
    seed: int = defaults.SEED,
    weights: Any | None = None,
    method: str = defaults.METHOD,
    up: str = defaults.UP,
) -> RansacResult:
    """Robust fit of matched points with outliers (a RansacResult: ``.transform``, ``.inliers``, ``.iterations``).
    ``threshold`` is the inlier distance: a number, or a percentage of the target's diagonal (``"1%"``)."""
    from .core.robust.ransac import ransac as core_ransac

    x, y = as_points(source, "source"), as_points(target, "target")
    distance = _distance(threshold, "threshold", y)
    return core_ransac(
        x,
        y,
        distance,
        model=model,
        confidence=confidence,
        max_iterations=max_iterations,
        seed=seed,
        weights=weights,
        method=method,
        up=up,
    )


@_library_boundary
def align(source: Any, target: Any = None, options: Any = None, **kwargs: Any) -> AlignResult:
    """Estimate the transform that maps ``source`` onto ``target`` exactly as ``pointalign align`` does.

    ``source`` alone is a correspondence file or an (N, 2d) array of pairs; with ``target``, both are point sets
    or clouds (see the module's list), paired by the rules of ``--pairing``. Options are an ``AlignOptions`` or
    its fields as keywords (``threshold="1%"``, ``pairing="features"``, ``max_rmse=0.01`` ...).
    Returns an :class:`pointalign.AlignResult`.
    """
    from .pipeline.align import align as pipeline_align
    from .pipeline.options import AlignOptions

    known = AlignOptions.names()
    for key in kwargs:
        if key not in known:
            raise unknown_keyword("align", key, known)
    if options is not None and kwargs:
        raise InputError("align(): give options= or keyword options, not both")
    if target is None:
        pairs = source if _is_path(source) else real_array(source, "source")
        return pipeline_align(pairs, None, options, **kwargs)
    # Paths go through as they are: the pipeline reads them with the options' --nan policy.
    clouds = [
        value if _is_path(value) else as_cloud(value, name) for value, name in ((source, "source"), (target, "target"))
    ]
    return pipeline_align(clouds[0], clouds[1], options, **kwargs)


@_library_boundary
def read_cloud(path: str | os.PathLike[str], nan: str = defaults.NAN) -> Cloud:
    """A cloud file of any format the CLI reads (``.points`` (N, d) float64, ``.attributes``, ``.faces``,
    ``.info``), checked as the CLI checks it; ``nan="drop"`` drops and counts non-finite points."""
    from .io.clouds.formats import read_cloud as read_any_cloud

    return read_any_cloud(os.fsdecode(path), nan)


@_library_boundary
def check(
    source: str | os.PathLike[str],
    target: str | os.PathLike[str],
    transform: str | os.PathLike[str] | None = None,
    inlier_distance: float | str | None = None,
    nan: str = defaults.NAN,
) -> CheckResult:
    """What ``pointalign check`` measures: how well ``source`` (moved by the ``transform`` file, else as it is)
    lies on ``target``: each source point's distance to the nearest target point, the statistics over the
    inliers (within ``inlier_distance``, by default three times the target's spacing), the fitness and the
    verification of the pose (``.residuals``, ``.stats``, ``.verification``; ``.to_dict()`` is the document)."""
    from .pipeline.check import check as check_clouds
    from .pipeline.options import Distance

    distance = Distance.parse(inlier_distance, "inlier_distance") if inlier_distance is not None else None
    moved_by = os.fsdecode(transform) if transform is not None else None
    return check_clouds(os.fsdecode(source), os.fsdecode(target), moved_by, distance, None, nan)


@_library_boundary
def apply(transform: Any, source: Any, inverse: bool = False) -> Cloud:
    """``source`` (a path or any cloud ``align`` takes) moved by ``transform`` (a Transform, a (d+1)x(d+1)
    matrix or a transform file): every attribute kept, normals rotated, as ``pointalign apply`` moves it."""
    from .core.geometry.transform import Transform as TransformType
    from .io.transforms import read_transform

    if isinstance(transform, TransformType):
        moving = transform
    elif _is_path(transform):
        moving = read_transform(os.fsdecode(transform))
    else:
        moving = TransformType.from_matrix(real_array(transform, "transform"))
    if inverse:
        moving = moving.inverse()
    cloud = as_cloud(source, "source")
    if cloud.dimension != moving.dimension:
        raise InputError(f"a {moving.dimension}-D transform cannot move {cloud.dimension}-D points")
    return cloud.moved(moving.apply(cloud.points), moving.rotation)  # type: ignore[no-any-return]


class Registered:
    """What :func:`register` returns: ``.poses`` (scan name -> ``Transform`` into the reference scan's frame;
    a disconnected scan has none), ``.disconnected`` (their names), ``.result`` (the pipeline's record of
    every edge) and ``.to_dict()`` (the document ``pointalign register --json`` prints)."""

    def __init__(self, result: Any) -> None:
        from .core.geometry.transform import Transform as TransformType

        self.result = result
        posed = [s for s in result.scans if s.index in result.poses]
        self.poses = {s.name: TransformType.from_matrix(result.poses[s.index]) for s in posed}
        self.disconnected = [s.name for s in result.disconnected]

    def to_dict(self) -> dict[str, Any]:
        from .pipeline.many_scans.outputs import to_document

        return to_document(self.result)  # type: ignore[no-any-return]

    def __repr__(self) -> str:
        return f"Registered(scans={len(self.result.scans)}, posed={len(self.poses)}, disconnected={self.disconnected})"


@_library_boundary
def register(
    scans: Any,
    reference: str | None = None,
    pairs: str = "auto",
    window: int = 3,
    max_pairs: int = 45,
    min_overlap: float = 0.25,
    refine: bool = False,
    seed: int = defaults.SEED,
    max_iterations: int = 100_000,
    nan: str = defaults.NAN,
    loop_closures: int = 4,
) -> Registered:
    """Many scans into one frame, as ``pointalign register`` does them: ``scans`` is a list of cloud files (or
    one folder of them), registered pairwise with verification, joined by a pose graph; ``reference`` names the
    scan whose frame the poses are in (default: the first). A scan no verified edge reaches is listed in
    ``.disconnected`` without a pose (the CLI's exit 1 unless --allow-disconnected). ``loop_closures``: the
    pose-predicted pairs past the candidates a scan may take at most (``--loop-closures``)."""
    from .pipeline.many_scans.register import register_many
    from .pipeline.many_scans.scan_set import candidate_pairs, read_scans, scans_in
    from .pipeline.options import AlignOptions

    paths = [os.fsdecode(scans)] if _is_path(scans) else [os.fsdecode(p) for p in scans]
    loaded = read_scans(scans_in(paths), nan)
    index = 0
    if reference is not None:
        named = [s.index for s in loaded if reference in (s.name, s.cloud.info.path)]
        if not named:
            raise InputError(f"reference={reference!r}: no such scan (scans: {', '.join(s.name for s in loaded)})")
        index = int(named[0])
    candidates, rule, more = candidate_pairs(loaded, pairs, window, max_pairs)
    options = AlignOptions(pairing="features", seed=seed, max_iterations=max_iterations)
    found = register_many(
        loaded,
        candidates,
        rule,
        options,
        reference=index,
        min_overlap=min_overlap,
        refine=refine,
        adaptive=pairs == "auto",
        more=more,
        per_scan=loop_closures,
    )
    return Registered(found)
