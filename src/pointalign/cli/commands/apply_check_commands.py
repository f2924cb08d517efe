"""``pointalign apply`` (move a cloud by a known transform) and ``pointalign check`` (measure, no estimation)."""

from __future__ import annotations

import json

import click

from ..main import GateFailed, Session, cli
from ..parsing.e57_options import e57_options
from ..parsing.options import (
    DISTANCE,
    gate_options,
    json_option,
    nan_option,
    overwrite_option,
    precision_option,
    report_option,
    verbosity_options,
)
from ..parsing.outofcore_options import out_of_core_options
from ..parsing.stdio_options import check_stdio, format_option, named, set_stdin_format


@cli.command(
    "apply",
    short_help="Move a cloud by a transform (attributes kept, normals rotated).",
    epilog="\b\nExamples:\n  pointalign apply T.txt scan.ply -o scan_in_target.ply\n"
    "  pointalign apply result.json scan.las -o scan_back.las --inverse\n"
    "  pointalign apply T.npy points.csv -o moved.csv\n"
    "  pointalign apply result.json stakeout.csv -o moved.csv --covariance\n"
    "  cat scan.ply | pointalign apply T.txt - -o - --format ply > moved.ply",
)
@click.argument("transform", type=click.Path(dir_okay=False))
@click.argument("input_path", metavar="INPUT", type=click.Path(dir_okay=False))
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False),
    help="The moved cloud (format from the extension).",
)
@click.option("--inverse", is_flag=True, help="Apply the inverse transform (target frame back to source).")
@nan_option
@precision_option
@format_option
@e57_options
@overwrite_option
@verbosity_options
@click.option(
    "--covariance",
    is_flag=True,
    help="With a fitted result document (.json): add each moved point's standard deviations "
    "(sigma_x, sigma_y, sigma_z, sigma) propagated from the fit's covariance.",
)
@out_of_core_options
@click.pass_obj
def apply_command(
    session: Session,
    transform: str,
    input_path: str,
    output: str,
    inverse: bool,
    nan: str,
    precision: str,
    stdio_format: str | None,
    overwrite: bool,
    verbose: int,
    quiet: bool,
    covariance: bool = False,
    out_of_core: str = "auto",
    memory_budget: int | None = None,
    chunk_points: int = 1_000_000,
) -> None:
    """Write INPUT moved by TRANSFORM (.txt, .npy or a result .json) to OUTPUT, any cloud format."""
    session.verbose, session.quiet = verbose, quiet
    from ...io.writers.atomic import check_outputs, write_outputs
    from ...pipeline.apply import apply_transform
    from ..parsing.input_checks import refuse_swapped, require_inputs
    from ..rendering.outputs import note, warn_unwritten

    require_inputs([transform, input_path])
    refuse_swapped(transform, input_path)
    check_stdio([transform, input_path], {"-o/--output": output}, None)
    set_stdin_format(stdio_format)
    check_outputs([output], overwrite, stdout=True, inputs=[transform, input_path])
    output_name = named(output, stdio_format, input_path)
    payload, unwritten, notes = apply_transform(
        transform, input_path, output_name, inverse, nan, precision, covariance,
        (out_of_core, memory_budget, chunk_points),
    )
    write_outputs({output: payload}, overwrite)
    if not quiet:
        warn_unwritten(output_name, unwritten)
        for line in notes:
            note(line)
        click.echo(f"pointalign: wrote {output if output != '-' else 'standard output'}", err=True)


@cli.command(
    "check",
    short_help="Measure how well SOURCE (moved by --transform) lies on TARGET; no estimation.",
    epilog="\b\nExamples:\n  pointalign check scan.ply ref.ply --transform T.txt --max-rmse 0.002\n"
    "  pointalign check moved.ply ref.ply --inlier-distance 1% --json\n"
    "  pointalign check scan.ply ref.ply --transform T.json --report check.html",
)
@click.argument("source", type=click.Path(dir_okay=False))
@click.argument("target", type=click.Path(dir_okay=False))
@click.option(
    "--transform",
    type=click.Path(dir_okay=False),
    help="Move SOURCE by this transform first (no -t: that is --transform-out on align).",
)
@click.option("--inlier-distance", type=DISTANCE, help="Inlier distance D or P% (default: 3 target point spacings).")
@gate_options
@click.option(
    "--residuals-out", type=click.Path(dir_okay=False), help="Write index, residual, inlier per source point."
)
@report_option
@nan_option
@format_option
@e57_options
@click.option(
    "--source-viewpoint", metavar="X,Y,Z", help="Where the source's scanner stood (source frame), for free space."
)
@click.option(
    "--target-viewpoint", metavar="X,Y,Z", help="Where the target's scanner stood (target frame), for free space."
)
@json_option
@overwrite_option
@verbosity_options
@click.pass_obj
def check_command(
    session: Session,
    source: str,
    target: str,
    transform: str | None,
    inlier_distance,
    max_rmse,  # type: ignore[no-untyped-def]
    max_p95,
    min_inlier_ratio,
    residuals_out,
    report,
    nan,
    stdio_format,
    source_viewpoint,
    target_viewpoint,
    as_json,
    overwrite,
    verbose,
    quiet,
) -> None:
    """Nearest-neighbour residuals of SOURCE on TARGET, fitness and gates: exit 0, or 3 when a gate fails."""
    session.json, session.verbose, session.quiet = as_json, verbose, quiet
    from ...io.transforms import format_matrix
    from ...io.writers.atomic import check_outputs, write_outputs
    from ...io.writers.residuals import per_point_csv
    from ...pipeline.check import check
    from ...pipeline.gates import GateLimits, gate_summary

    to_stdout = check_stdio(
        [source, target, transform],
        {"--residuals-out": residuals_out, "--report": report},
        "--json" if as_json else None,
    )
    set_stdin_format(stdio_format)
    check_outputs([residuals_out, report], overwrite, stdout=True, inputs=[source, target, transform])
    limits = GateLimits(max_rmse, max_p95, min_inlier_ratio)
    result = check(source, target, transform, inlier_distance, limits, nan, source_viewpoint, target_viewpoint)
    document = result.to_dict()
    payloads: dict[str, bytes] = {}
    if residuals_out:
        payloads[residuals_out] = per_point_csv(result.residuals, result.inlier_mask, None)
    if report:
        from ...report import result_report

        page = result_report(
            document,
            result.source_cloud.points if result.source_cloud else None,
            result.target_cloud.points if result.target_cloud else None,
            result.residuals,
            f"pointalign check {source} {target}",
        )
        payloads[report] = page.encode()
    write_outputs(payloads, overwrite)
    if as_json:
        click.echo(json.dumps(document, indent=2))
    if not quiet:
        from ..rendering.render import print_check_summary

        print_check_summary(document)
    if not as_json and not to_stdout:
        click.echo(format_matrix(result.transform.matrix), nl=False)
    if result.verification is not None and not result.verification.confident:  # exit 3, like a gate
        failed = "; ".join(result.verification.reasons)
        click.echo(f"pointalign: unverified registration: {failed}", err=True)
        if result.status == "unverified":
            raise click.exceptions.Exit(3)
    if result.status != "ok":
        raise GateFailed(gate_summary(result.gates))
