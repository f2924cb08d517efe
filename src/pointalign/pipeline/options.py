"""What a user can ask of ``align``: the CLI's options as one plain value."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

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


@dataclass(frozen=True)
class AlignOptions:
    model: str = defaults.MODEL
    method: str = defaults.METHOD
    weights_column: str | None = None
    columns: tuple[str, ...] | None = None
    nan: str = defaults.NAN
    pairing: str = defaults.PAIRING
    ransac: bool = False
    threshold: Distance | None = None
    confidence: float = defaults.CONFIDENCE
    max_iterations: int = defaults.MAX_ITERATIONS
    seed: int = defaults.SEED
    min_inlier_ratio: float | None = None
    max_rmse: Distance | None = None
    max_p95: Distance | None = None
    # two clouds without correspondences (pairing features / nearest)
    voxel: Distance | None = None
    matching: str = defaults.MATCHING  # descriptor matches RANSAC searches: auto, mutual, ratio, nearest
    match_ratio: float = defaults.MATCH_RATIO  # Lowe's ratio for matching "ratio"
    fpfh: str = defaults.FPFH  # descriptors: core.features (numpy) or Open3D's compute_fpfh_feature
    icp: bool = True
    icp_method: str = defaults.ICP_METHOD
    icp_max_distance: Distance | None = None
    icp_iterations: int = defaults.ICP_ITERATIONS
    icp_weighting: str = defaults.ICP_WEIGHTING
    require_converged: bool = False
    init: str | None = None  # path of a transform file to start ICP from
    # CI gates against a known transform
    expect: str | None = None  # path of the expected transform
    max_rotation_error: float | None = None  # degrees
    max_translation_error: Distance | None = None
    # phase correlation (--pairing phase): the finest raster's cell
    phase_cell: Distance | None = None
    # constrained models (yaw, yaw-similarity, planar): the vertical axis
    up: str = defaults.UP
    # survey: uncertainty, the global test, data snooping, Helmert output
    sigma: float | None = None  # a-priori sigma of a coordinate (data units)
    alpha: float = defaults.ALPHA  # global test
    robust: str | None = None  # "snooping"
    helmert_convention: str = defaults.HELMERT_CONVENTION
    require_global_test: bool = False
    alpha0: float = defaults.ALPHA0  # data snooping, per test
    # verification of registrations without correspondences (pipeline/verification.py)
    accept_unverified: bool = False  # keep a pose the verification does not support (status "unverified")
    source_viewpoint: str | None = None  # "X,Y,Z": the scanner's position in the source's frame
    target_viewpoint: str | None = None
    # clouds: the exact distance of every source point, also those beyond the inlier distance (an unbounded
    # search each); False leaves those residuals inf: the statistics only use the inliers
    exact_residuals: bool = True
    # clouds larger than memory (pipeline/outofcore.py): auto, always or never; the memory budget in bytes
    # (None: DEFAULT_MEMORY_BUDGET) that decides and bounds it; the points per chunk read
    out_of_core: str = "auto"
    memory_budget: int | None = None
    chunk_points: int = 1_000_000

    def __post_init__(self) -> None:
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
        from .verification import parse_viewpoint  # X,Y,Z: refused before any work is done

        parse_viewpoint(self.source_viewpoint, "--source-viewpoint")
        parse_viewpoint(self.target_viewpoint, "--target-viewpoint")

    def icp_method_for(self, dimension: int) -> str:
        """The ICP step used: point-to-plane needs 3-D normals and has no scale, so a similarity, a
        yaw-similarity and 2-D scans use point-to-point (yaw and planar linearise like rigid)."""
        return self.icp_method if self.model in ("rigid", "yaw", "planar") and dimension == 3 else "point"
