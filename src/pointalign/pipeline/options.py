"""What a user can ask of ``align``: the CLI's options as one value, made of small groups by concern."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from .. import defaults
from ..errors import InputError

PAIRINGS = ("auto", "index", "id", "features", "nearest", "phase")
_DISTANCE = re.compile(r"^\s*([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(%?)\s*$")


@dataclass(frozen=True)
class Distance:
    """A distance in data units, or a percentage of the target's bounding-box diagonal."""

    value: float
    percent: bool = False

    @classmethod
    def parse(cls, text: str | float | Distance, what: str = "distance") -> Distance:
        if isinstance(text, Distance):
            return text
        if isinstance(text, (int, float)):
            number, percent = float(text), False
        else:
            match = _DISTANCE.match(str(text))
            if not match:
                raise InputError(f"{what}: expected a number (0.01) or a percentage (0.5%), got {text!r}")
            number, percent = float(match.group(1)), bool(match.group(2))
        if not (number > 0 and np.isfinite(number)):
            raise InputError(f"{what}: must be a positive number, got {text!r}")
        return cls(number, percent)

    def resolve(self, diagonal: float) -> float:
        return self.value * diagonal / 100.0 if self.percent else self.value

    def resolve_within(self, diagonal: float, what: str) -> float:
        """``resolve``, refused (InputError) when the distance is beyond any scale of the data: more than
        1e12 diagonals (its powers overflow) or less than 1e-12 of one (a voxel grid past int64)."""
        value = self.resolve(diagonal)
        if self.percent and not value > 0:
            from ..errors import DegenerateError

            raise DegenerateError(f"{what} {self}: the target's points all coincide (bounding-box diagonal 0)")
        if diagonal > 0 and not DISTANCE_RANGE[0] <= value / diagonal <= DISTANCE_RANGE[1]:
            raise InputError(
                f"{what} {self}: {value:.3g} is out of scale with the data (bounding-box diagonal {diagonal:.6g})"
            )
        return value

    def __str__(self) -> str:
        return f"{self.value:g}%" if self.percent else f"{self.value:g}"


DISTANCE_RANGE = (1e-12, 1e12)  # of the target's bounding-box diagonal


MATCHINGS = ("auto", "mutual", "ratio", "nearest")
REGISTRATIONS = ("features", "nearest", "phase")  # pairings of two clouds without correspondences


def _distances(group: Any, *names: str) -> None:
    """A group's distances as ``Distance``: the library may give a number (data units) or ``"P%"`` (the fields'
    annotations, ``Distance | float | str | None``, say what is taken; what is kept is always a ``Distance``)."""
    for name in names:
        value = getattr(group, name)
        if value is not None and not isinstance(value, Distance):
            object.__setattr__(group, name, Distance.parse(value, name))


# The options by concern: each group is what one part of the pipeline reads (a function that needs only the
# ICP settings takes ``options.refinement``). The field names are the CLI's (and the library's keywords),
# unique across the groups, so that ``AlignOptions(threshold=...)`` and ``options.threshold`` name one field.


@dataclass(frozen=True)
class EstimationOptions:
    """What is estimated from what: the model, the closed form, the pairing, the input columns."""

    model: str = defaults.MODEL
    method: str = defaults.METHOD
    up: str = defaults.UP  # the vertical axis of the constrained models (yaw, yaw-similarity, planar)
    pairing: str = defaults.PAIRING
    weights_column: str | None = None
    columns: tuple[str, ...] | None = None
    nan: str = defaults.NAN

    def __post_init__(self) -> None:
        if isinstance(self.columns, str):  # "sx,sy,sz,tx,ty,tz", as the CLI takes them
            object.__setattr__(self, "columns", tuple(c for c in self.columns.split(",") if c))
        elif self.columns is not None and not isinstance(self.columns, tuple):
            object.__setattr__(self, "columns", tuple(self.columns))


@dataclass(frozen=True)
class ConsensusOptions:
    """Robust estimation: RANSAC on matched pairs (and on feature matches between clouds)."""

    ransac: bool = False
    threshold: Distance | float | str | None = None
    confidence: float = defaults.CONFIDENCE
    max_iterations: int = defaults.MAX_ITERATIONS
    seed: int = defaults.SEED

    def __post_init__(self) -> None:
        _distances(self, "threshold")


@dataclass(frozen=True)
class FeatureOptions:
    """Two clouds without correspondences: the voxel and the FPFH descriptor matches."""

    voxel: Distance | float | str | None = None
    matching: str = defaults.MATCHING  # descriptor matches RANSAC searches: auto, mutual, ratio, nearest
    match_ratio: float = defaults.MATCH_RATIO  # Lowe's ratio for matching "ratio"
    fpfh: str = defaults.FPFH  # descriptors: core.registration.features (numpy) or Open3D's compute_fpfh_feature

    def __post_init__(self) -> None:
        _distances(self, "voxel")


@dataclass(frozen=True)
class RefinementOptions:
    """ICP after the global step (or alone, ``--pairing nearest`` from ``init``)."""

    icp: bool = True
    icp_method: str = defaults.ICP_METHOD
    icp_max_distance: Distance | float | str | None = None
    icp_iterations: int = defaults.ICP_ITERATIONS
    icp_weighting: str = defaults.ICP_WEIGHTING
    require_converged: bool = False
    init: str | None = None  # path of a transform file to start ICP from

    def __post_init__(self) -> None:
        _distances(self, "icp_max_distance")


@dataclass(frozen=True)
class VerificationOptions:
    """The verdict on a registration without correspondences (pipeline/verify)."""

    accept_unverified: bool = False  # keep a pose the verification does not support (status "unverified")
    source_viewpoint: str | None = None  # "X,Y,Z": the scanner's position in the source's frame
    target_viewpoint: str | None = None
    # clouds: the exact distance of every source point, also those beyond the inlier distance (an unbounded
    # search each); False leaves those residuals inf: the statistics only use the inliers
    exact_residuals: bool = True


@dataclass(frozen=True)
class GateOptions:
    """CI gates: limits on the residuals and the inlier ratio, and the distance to an expected transform."""

    min_inlier_ratio: float | None = None
    max_rmse: Distance | float | str | None = None
    max_p95: Distance | float | str | None = None
    expect: str | None = None  # path of the expected transform
    max_rotation_error: float | None = None  # degrees
    max_translation_error: Distance | float | str | None = None

    def __post_init__(self) -> None:
        _distances(self, "max_rmse", "max_p95", "max_translation_error")


@dataclass(frozen=True)
class SurveyOptions:
    """The surveyor's adjustment of matched pairs: uncertainty, the global test, data snooping, Helmert."""

    sigma: float | None = None  # a-priori sigma of a coordinate (data units)
    alpha: float = defaults.ALPHA  # global test
    robust: str | None = None  # "snooping"
    helmert_convention: str = defaults.HELMERT_CONVENTION
    require_global_test: bool = False
    alpha0: float = defaults.ALPHA0  # data snooping, per test


@dataclass(frozen=True)
class PhaseOptions:
    """Phase correlation (``--pairing phase``): the finest raster's cell."""

    phase_cell: Distance | float | str | None = None

    def __post_init__(self) -> None:
        _distances(self, "phase_cell")


@dataclass(frozen=True)
class StreamingOptions:
    """Clouds larger than memory (pipeline/out_of_core): auto, always or never; the memory budget in bytes
    (None: DEFAULT_MEMORY_BUDGET) that decides and bounds it; the points per chunk read."""

    out_of_core: str = "auto"
    memory_budget: int | None = None
    chunk_points: int = 1_000_000


GROUPS: dict[str, type] = {
    "estimation": EstimationOptions,
    "consensus": ConsensusOptions,
    "features": FeatureOptions,
    "refinement": RefinementOptions,
    "verification": VerificationOptions,
    "gates": GateOptions,
    "survey": SurveyOptions,
    "phase": PhaseOptions,
    "streaming": StreamingOptions,
}
# Every option's group, by its name: the names are unique across the groups.
OWNER: dict[str, str] = {f.name: group for group, kind in GROUPS.items() for f in fields(kind)}


@dataclass(frozen=True, init=False)
class AlignOptions:
    """Everything a user can ask of ``align``, in groups by concern. Built from the groups (as the CLI does)
    or from the options' own names as keywords (``AlignOptions(threshold=0.05)``, the library's way: a
    distance is a ``Distance``, a number in data units or a ``"P%"`` string of the target's diagonal, and
    ``columns`` a tuple or ``"a,b,c"``); either way ``options.threshold`` reads the option (a ``Distance``)
    and ``options.consensus`` its group."""

    estimation: EstimationOptions
    consensus: ConsensusOptions
    features: FeatureOptions
    refinement: RefinementOptions
    verification: VerificationOptions
    gates: GateOptions
    survey: SurveyOptions
    phase: PhaseOptions
    streaming: StreamingOptions

    def __init__(self, **given: Any) -> None:
        changes: dict[str, dict[str, Any]] = {group: {} for group in GROUPS}
        for name, value in given.items():
            if name in GROUPS:
                if not isinstance(value, GROUPS[name]):
                    raise InputError(f"AlignOptions({name}=...) takes a {GROUPS[name].__name__}, got {value!r}")
                continue
            if name not in OWNER:
                raise TypeError(f"AlignOptions.__init__() got an unexpected keyword argument {name!r}")
            changes[OWNER[name]][name] = value
        for group, kind in GROUPS.items():
            base = given.get(group) or kind()
            object.__setattr__(self, group, replace(base, **changes[group]) if changes[group] else base)
        self._validate()

    def __getattr__(self, name: str) -> Any:
        group = OWNER.get(name)
        if group is None:
            raise AttributeError(f"'AlignOptions' object has no attribute {name!r}")
        return getattr(object.__getattribute__(self, group), name)

    @staticmethod
    def names() -> list[str]:
        """Every option's name, as the library's keywords and the CLI's options (kebab-cased) have it."""
        return list(OWNER)

    @staticmethod
    def defaults() -> dict[str, Any]:
        """Every option's default, by its name."""
        return {f.name: f.default for kind in GROUPS.values() for f in fields(kind)}

    @staticmethod
    def types() -> dict[str, Any]:
        """Every option's annotation, by its name (what a manifest's cell is converted to)."""
        return {f.name: f.type for kind in GROUPS.values() for f in fields(kind)}

    def _validate(self) -> None:
        if self.pairing not in PAIRINGS:
            raise InputError(f"unknown pairing {self.pairing!r}: expected one of {', '.join(PAIRINGS)}")
        if not 0.0 < self.confidence < 1.0:
            raise InputError(f"--confidence must be between 0 and 1 (exclusive), got {self.confidence}")
        if self.max_iterations < 1:
            raise InputError(f"--max-iterations must be at least 1, got {self.max_iterations}")
        if self.min_inlier_ratio is not None and not 0.0 <= self.min_inlier_ratio <= 1.0:
            raise InputError(f"--min-inlier-ratio must be between 0 and 1, got {self.min_inlier_ratio}")
        if self.seed < 0:
            raise InputError(f"--seed must be >= 0, got {self.seed}")
        if self.icp_method not in ("point", "plane"):
            raise InputError(f"--icp-method must be point or plane, got {self.icp_method!r}")
        if self.icp_weighting not in ("tukey", "huber", "trimmed", "none"):
            raise InputError(f"--icp-weighting must be tukey, huber, trimmed or none, got {self.icp_weighting!r}")
        if (self.max_rotation_error is not None or self.max_translation_error is not None) and self.expect is None:
            raise InputError("--max-rotation-error and --max-translation-error compare with --expect TRANSFORM: add it")
        if self.expect is not None and self.max_rotation_error is None and self.max_translation_error is None:
            raise InputError("--expect needs --max-rotation-error DEG and/or --max-translation-error D")
        if self.matching not in MATCHINGS:
            raise InputError(f"--matching must be one of {', '.join(MATCHINGS)}, got {self.matching!r}")
        if self.fpfh not in ("numpy", "open3d"):
            raise InputError(f"--fpfh must be numpy or open3d, got {self.fpfh!r}")
        if not 0.0 < self.match_ratio <= 1.0:
            raise InputError(f"--match-ratio must be in (0, 1], got {self.match_ratio}")
        if self.max_rotation_error is not None and not 0.0 <= self.max_rotation_error < math.inf:
            raise InputError(f"--max-rotation-error must be a number of degrees >= 0, got {self.max_rotation_error}")
        if self.icp_iterations < 1:
            raise InputError(f"--icp-iterations must be at least 1, got {self.icp_iterations}")
        if self.up not in ("x", "y", "z"):
            raise InputError(f"--up must be x, y or z, got {self.up!r}")
        if self.sigma is not None and not (self.sigma > 0 and np.isfinite(self.sigma)):
            raise InputError(f"--sigma must be a positive number, got {self.sigma!r}")
        for name, value in (("--alpha", self.alpha), ("--alpha0", self.alpha0)):
            if not 0.0 < value < 1.0:
                raise InputError(f"{name} must be between 0 and 1 (exclusive), got {value}")
        if self.robust not in (None, "snooping"):
            raise InputError(f"--robust must be snooping, got {self.robust!r}")
        if self.helmert_convention not in ("position_vector", "coordinate_frame"):
            raise InputError(
                f"--helmert-convention must be position_vector or coordinate_frame, got {self.helmert_convention!r}"
            )
        if self.robust is not None and self.pairing in ("features", "nearest", "phase"):
            raise InputError("--robust snooping tests matched pairs; clouds registered without pairs have none")
        parse_viewpoint(self.source_viewpoint, "--source-viewpoint")
        parse_viewpoint(self.target_viewpoint, "--target-viewpoint")

    def icp_method_for(self, dimension: int) -> str:
        """The ICP step used: point-to-plane needs 3-D normals and has no scale, so a similarity, a
        yaw-similarity and 2-D scans use point-to-point (yaw and planar linearise like rigid)."""
        return self.icp_method if self.model in ("rigid", "yaw", "planar") and dimension == 3 else "point"


def uses_percent(options: AlignOptions) -> bool:
    """Whether a distance option is a percentage of the target's diagonal (which must then be measured)."""
    distances = (
        options.consensus.threshold,
        options.gates.max_rmse,
        options.gates.max_p95,
        options.features.voxel,
        options.refinement.icp_max_distance,
        options.gates.max_translation_error,
        options.phase.phase_cell,
    )
    return any(d is not None and d.percent for d in distances)


def parse_viewpoint(text: str | None, what: str) -> np.ndarray | None:
    """``X,Y,Z`` as a 3-vector (None for None)."""
    if text is None:
        return None
    parts = [p for p in str(text).replace(" ", ",").split(",") if p]
    try:
        values = np.array([float(p) for p in parts])
    except ValueError:
        raise InputError(f"{what}: expected X,Y,Z numbers, got {text!r}") from None
    if values.shape != (3,) or not np.all(np.isfinite(values)):
        raise InputError(f"{what}: expected three finite numbers X,Y,Z, got {text!r}")
    return values
