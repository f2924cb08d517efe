"""Options shared by several commands, defined once (after rasterio's rio/options.py)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import click

from ... import defaults

F = Callable[..., Any]


class DistanceType(click.ParamType):
    """A distance in data units (``0.01``) or a percentage of the target's bounding-box diagonal (``0.5%``)."""

    name = "distance"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        from ...errors import InputError
        from ...pipeline.options import Distance

        try:
            return Distance.parse(value, f"--{param.name.replace('_', '-')}" if param and param.name else "distance")
        except InputError as exc:
            self.fail(str(exc).split(": ", 1)[-1], param, ctx)


DISTANCE = DistanceType()


def stack(*decorators: F) -> F:
    def apply(function: F) -> F:
        for decorator in reversed(decorators):
            function = decorator(function)
        return function

    return apply


json_option = click.option("--json", "as_json", is_flag=True, help="Print the result document (JSON) on stdout.")
overwrite_option = click.option("--overwrite", is_flag=True, help="Replace output files that already exist.")
verbosity_options = stack(
    click.option("-v", "--verbose", count=True, help="More detail on stderr (and tracebacks of internal errors)."),
    click.option("-q", "--quiet", is_flag=True, help="Nothing on stderr but errors."),
)
nan_option = click.option(
    "--nan",
    type=click.Choice(["error", "drop"], case_sensitive=False),
    default=defaults.NAN,
    show_default=True,
    help="Rows with NaN/Inf/empty coordinates: refuse the file, or drop the rows (and count them).",
)
gate_options = stack(
    click.option("--max-rmse", type=DISTANCE, help="Gate: exit 3 when the residual RMSE exceeds D (or D%)."),
    click.option("--max-p95", type=DISTANCE, help="Gate: exit 3 when the 95th percentile residual exceeds D."),
    click.option("--min-inlier-ratio", type=click.FloatRange(0.0, 1.0), help="Gate: exit 3 below this inlier ratio."),
)
expect_options = stack(
    click.option("--expect", type=click.Path(dir_okay=False), help="Gate: the transform the result should be near."),
    click.option("--max-rotation-error", type=click.FloatRange(min=0.0), help="Gate with --expect: most degrees off."),
    click.option("--max-translation-error", type=DISTANCE, help="Gate with --expect: most translation off (D or P%)."),
)
def _html_path(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    if value is not None and value != "-" and not value.lower().endswith((".html", ".htm")):  # "-": stdout
        raise click.BadParameter(f"{value!r}: a report is an HTML page, name it *.html", ctx, param)
    return value


report_option = click.option(
    "--report",
    type=click.Path(dir_okay=False),
    callback=_html_path,
    help="Write a self-contained HTML report (views, histogram, numbers).",
)
cloud_options = stack(
    click.option(
        "--voxel", type=DISTANCE, help="Clouds: voxel size for features and coarse ICP (default: from the data)."
    ),
    click.option(
        "--matching",
        type=click.Choice(["auto", "mutual", "ratio", "nearest"], case_sensitive=False),
        default=defaults.MATCHING,
        show_default=True,
        help="Clouds: FPFH matches for RANSAC: mutual nearest, Lowe's ratio test, every nearest, or auto "
        "(mutual, then every nearest; the best verified pose wins).",
    ),
    click.option(
        "--match-ratio",
        type=click.FloatRange(min=0.0, max=1.0, min_open=True),
        default=defaults.MATCH_RATIO,
        show_default=True,
        help="Clouds, --matching ratio: keep a match when its descriptor distance is below this times the second's.",
    ),
    click.option(
        "--fpfh",
        type=click.Choice(["numpy", "open3d"], case_sensitive=False),
        default=defaults.FPFH,
        show_default=True,
        help="Clouds: FPFH descriptors from pointalign's numpy code or Open3D's compute_fpfh_feature "
        "(the same algorithm; open3d costs 1.2 s to import).",
    ),
    click.option("--no-icp", "no_icp", is_flag=True, help="Clouds: stop after the global (feature) registration."),
    click.option(
        "--icp-method",
        type=click.Choice(["plane", "point"], case_sensitive=False),
        default=defaults.ICP_METHOD,
        show_default=True,
        help="Clouds: ICP point-to-plane or point-to-point (a similarity and 2-D clouds use point-to-point).",
    ),
    click.option(
        "--icp-max-distance",
        type=DISTANCE,
        help="Clouds: starting ICP correspondence distance (default: 2 voxels); it shrinks as ICP settles.",
    ),
    click.option(
        "--icp-iterations",
        type=click.IntRange(min=1),
        default=defaults.ICP_ITERATIONS,
        show_default=True,
        help="Clouds: most ICP iterations per level (coarse, then fine).",
    ),
    click.option(
        "--icp-weighting",
        type=click.Choice(["tukey", "huber", "trimmed", "none"], case_sensitive=False),
        default=defaults.ICP_WEIGHTING,
        show_default=True,
        help="Clouds: robust weights of the ICP correspondences.",
    ),
    click.option(
        "--require-converged", is_flag=True, help="Clouds: exit 1 when ICP does not converge (else a warning)."
    ),
    click.option(
        "--init",
        "init_transform",
        type=click.Path(dir_okay=False),
        help="Clouds: starting transform (.txt, .npy, .json) for --pairing nearest.",
    ),
    click.option(
        "--phase-cell",
        type=DISTANCE,
        help="Clouds, --pairing phase: the finest raster's cell (default: the larger cloud's diameter / 128).",
    ),
)
precision_option = click.option(
    "--precision",
    type=click.Choice(["auto", "double"], case_sensitive=False),
    default="auto",
    show_default=True,
    help="Coordinates of the moved cloud (PLY, PCD): auto keeps the input's float32 while it holds the moved "
    "coordinates as finely as the input's, else writes float64; double always writes float64.",
)

survey_options = stack(
    click.option(
        "--sigma",
        type=click.FloatRange(min=0.0, min_open=True),
        help="Pairs: a-priori standard deviation of a target coordinate (data units); enables the chi-square "
        "global test. A per-pair 'sigma' column weights the pairs by (S/sigma_i)^2; sigma_x/y/z, sigma_h/v "
        "or cov_xx..cov_zz columns by the inverse of each target point's covariance.",
    ),
    click.option(
        "--alpha",
        type=click.FloatRange(0.0, 1.0, min_open=True, max_open=True),
        default=defaults.ALPHA,
        show_default=True,
        help="Pairs: significance level of the global test.",
    ),
    click.option(
        "--require-global-test",
        is_flag=True,
        help="Gate: exit 3 when the global test rejects (sigma0 too large for --sigma).",
    ),
    click.option(
        "--robust",
        type=click.Choice(["snooping"], case_sensitive=False),
        help="Pairs: Baarda's data snooping: remove the worst point while its w-test exceeds the critical value, "
        "refit, repeat (with --ransac: on RANSAC's inliers).",
    ),
    click.option(
        "--alpha0",
        type=click.FloatRange(0.0, 1.0, min_open=True, max_open=True),
        default=defaults.ALPHA0,
        show_default=True,
        help="Data snooping: significance level per w-test (Baarda's B-method default), not for the network: "
        "one pass makes n = d x pairs tests, so a blunder-free network loses a point with the familywise "
        "rate 1-(1-alpha0)^n (20 3-D points: 5.8 %), shown in the survey summary.",
    ),
    click.option(
        "--helmert-convention",
        type=click.Choice(["position_vector", "coordinate_frame"], case_sensitive=False),
        default=defaults.HELMERT_CONVENTION,
        show_default=True,
        help="Rotation sign convention of the PROJ Helmert step written by -t T.proj.",
    ),
)
verification_options = stack(
    click.option(
        "--accept-unverified",
        is_flag=True,
        help="Clouds: keep a pose the verification does not support (status unverified, exit 0, the reason on "
        "stderr) instead of exit 1.",
    ),
    click.option(
        "--source-viewpoint",
        metavar="X,Y,Z",
        help="Clouds: where the source's scanner stood (source frame), for the free-space check "
        "(default: a PCD's VIEWPOINT).",
    ),
    click.option(
        "--target-viewpoint",
        metavar="X,Y,Z",
        help="Clouds: where the target's scanner stood (target frame), for the free-space check.",
    ),
)
