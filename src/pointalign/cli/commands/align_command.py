"""``pointalign align``: estimate a transform from a correspondence file or two point files."""

from __future__ import annotations

import json
from typing import Any

import click

from ... import defaults
from ...errors import InputError
from ..main import GateFailed, Session, cli
from ..parsing.e57_options import e57_options
from ..parsing.input_checks import is_cloud_only, require_inputs
from ..parsing.options import (
    DISTANCE,
    cloud_options,
    expect_options,
    gate_options,
    json_option,
    nan_option,
    overwrite_option,
    precision_option,
    report_option,
    survey_options,
    verbosity_options,
    verification_options,
)
from ..parsing.outofcore_options import out_of_core_options
from ..parsing.sectioned_help import SectionedCommand
from ..parsing.stdio_options import check_stdio, format_option, named, set_stdin_format
from .trajectory_command import (
    TRAJECTORY_EXAMPLES,
    TRAJECTORY_KEYS,
    is_trajectory_call,
    run_trajectory,
    trajectory_options,
)

ALIGN_EXAMPLES = """
\b
Examples:
  pointalign align pairs.csv   # matrix on stdout, summary on stderr
  pointalign align pairs.csv --model similarity -t T.json
  pointalign align pairs.csv --model yaw --up z   # rotation about z only
  pointalign align control.csv --sigma 0.005 --robust snooping -t T.proj
  pointalign align pairs.csv --ransac --threshold 0.05 --residuals-out r.csv
  pointalign align pairs.csv --threshold 1% --min-inlier-ratio 0.6
  pointalign align pairs.txt --columns 2,3,4,5,6,7 --weights-column 8
  pointalign align src.csv dst.csv --pairing id --max-rmse 0.02 --json
  pointalign align a.ply b.ply -o a_moved.ply -t T.txt   # features, ICP
  pointalign align a.ply b.ply --voxel 1% --require-converged
  pointalign align scan.las ref.las --pairing nearest --init rough.txt
  pointalign align scan.ply ref.ply --expect T_survey.txt \\
      --max-rotation-error 0.5 --max-translation-error 0.01
  pointalign align scan.ply ref.ply --report report.html
  pointalign align a.csv b.csv --pairing phase   # 2-D scans: phase, ICP
  pointalign align a.png b.png --pairing phase   # two grey images
"""


SECTIONS = (  # the help's sections: one concern each, as AlignOptions' groups (pipeline/options.py)
    ("Estimation", ("model", "up", "method", "columns", "weights_column", "nan", "pairing")),
    ("Robust estimation (RANSAC)", ("ransac", "threshold", "confidence", "max_iterations", "seed")),
    ("Two clouds: features", ("voxel", "matching", "match_ratio", "fpfh")),
    (
        "Two clouds: ICP",
        ("no_icp", "icp_method", "icp_max_distance", "icp_iterations", "icp_weighting", "require_converged"),
    ),
    ("Two clouds: verification", ("accept_unverified", "source_viewpoint", "target_viewpoint", "init_transform")),
    ("Phase correlation", ("phase_cell",)),
    ("Clouds larger than memory", ("out_of_core", "memory_budget", "chunk_points")),
    ("Survey (matched pairs)", ("sigma", "alpha", "require_global_test", "robust", "alpha0", "helmert_convention")),
    (
        "Gates (exit 3 when one fails)",
        ("max_rmse", "max_p95", "min_inlier_ratio", "expect", "max_rotation_error", "max_translation_error"),
    ),
    ("Outputs", ("transform_out", "output", "precision", "residuals_out", "report", "as_json", "overwrite")),
    ("Trajectories (TUM, KITTI, EuRoC)", TRAJECTORY_KEYS),
    ("Input and output streams", ("stdio_format", "pose", "scan")),
    ("General", ("verbose", "quiet", "help")),
)


@cli.command(
    "align",
    cls=SectionedCommand,
    sections=SECTIONS,
    epilog=ALIGN_EXAMPLES + TRAJECTORY_EXAMPLES,
    short_help="Estimate the transform from matched pairs or two point files.",
)
@click.argument("files", nargs=-1, required=True, metavar="PAIRS | SOURCE TARGET")
@click.option(
    "--model",
    type=click.Choice(
        ["rigid", "similarity", "translation", "yaw", "yaw-similarity", "planar", "none"], case_sensitive=False
    ),
    default=defaults.MODEL,
    show_default=True,
    help="rigid: R, t. similarity: s, R, t (Umeyama 1991). translation: t only. yaw: rotation about --up and "
    "a 3-D translation (4 DoF). yaw-similarity: plus scale (5 DoF). planar: horizontal x, y and yaw (3 DoF). "
    "none: trajectories as they are.",
)
@click.option(
    "--up",
    type=click.Choice(["x", "y", "z"], case_sensitive=False),
    default=defaults.UP,
    show_default=True,
    help="The vertical axis of --model yaw, yaw-similarity and planar (2-D data: z, the plane's normal).",
)
@click.option(
    "--method",
    type=click.Choice(["svd", "quaternion"], case_sensitive=False),
    default=defaults.METHOD,
    show_default=True,
    help="Closed form: SVD (Arun 1987, Umeyama 1991) or unit quaternion (Horn 1987, 3-D).",
)
@click.option(
    "--columns",
    metavar="LIST",
    help="Comma-separated coordinate columns, source then target, by header name or 1-based number.",
)
@click.option("--weights-column", metavar="COLUMN", help="Per-pair weights from this column (name or number).")
@nan_option
@click.option(
    "--pairing",
    type=click.Choice(["auto", "index", "id", "features", "nearest", "phase"], case_sensitive=False),
    default=defaults.PAIRING,
    show_default=True,
    help="How the rows of SOURCE and TARGET are matched (two files only). auto: id when both carry one; "
    "two tables of points (CSV/TXT with named columns) of equal length by row; otherwise features.",
)
@click.option("--ransac", is_flag=True, help="Robust estimation: find the inliers first (needs --threshold).")
@click.option(
    "--threshold", type=DISTANCE, help="RANSAC inlier distance: D in data units or P% of the target's diagonal."
)
@click.option(
    "--confidence",
    type=click.FloatRange(0.0, 1.0, min_open=True, max_open=True),
    default=defaults.CONFIDENCE,
    show_default=True,
    help="RANSAC: wanted probability of drawing one all-inlier sample.",
)
@click.option(
    "--max-iterations",
    type=click.IntRange(min=1),
    default=defaults.MAX_ITERATIONS,
    show_default=True,
    help="RANSAC: most samples to draw.",
)
@click.option(
    "--seed", type=click.IntRange(min=0), default=defaults.SEED, show_default=True, help="RANSAC random seed."
)
@cloud_options
@out_of_core_options
@survey_options
@verification_options
@gate_options
@expect_options
@report_option
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False),
    help="Write the transformed source cloud (format from the extension; attributes kept, normals rotated).",
)
@precision_option
@click.option(
    "-t",
    "--transform-out",
    type=click.Path(dir_okay=False),
    help="Write the transform: .txt, .npy, .json, .proj (a PROJ Helmert step) or .pdal.json (PDAL).",
)
@click.option("--residuals-out", type=click.Path(dir_okay=False), help="Write index, residual, inlier per pair (CSV).")
@trajectory_options
@format_option
@e57_options
@json_option
@overwrite_option
@verbosity_options
@click.pass_obj
def align_command(session: Session, files: tuple[str, ...], **opts: Any) -> None:
    """Estimate the transform that maps the source onto the target (target ~ s*R*source + t).

    PAIRS is one file of matched pairs (source and target coordinates on each row). SOURCE TARGET
    are two point files or clouds (PLY, PCD, CSV/XYZ/TXT/PTS, NPY, OBJ/OFF/STL/GLB/GLTF, LAS/LAZ): paired
    by id or by index, or registered without correspondences (--pairing features: FPFH matches,
    RANSAC, then ICP; --pairing phase: phase correlation (De Castro & Morandi 1987) for 2-D scans,
    gravity-aligned clouds and grey images; --pairing nearest: ICP from --init). stdout gets the
    (d+1)x(d+1) matrix, or the result document with --json; the summary goes to stderr.
    """
    session.json, session.verbose, session.quiet = opts["as_json"], opts["verbose"], opts["quiet"]
    if len(files) > 2:
        raise click.UsageError(f"align takes PAIRS or SOURCE TARGET, got {len(files)} files")
    require_inputs(files)  # a missing file is the first thing to say, before any option's consistency
    if len(files) == 1 and is_cloud_only(files[0]):
        raise InputError(
            f"{files[0]}: a cloud alone: align needs SOURCE TARGET (two clouds), or PAIRS (one file of matched pairs)"
        )
    if is_trajectory_call(files, opts):
        run_trajectory(session, files, opts)
        return
    if opts["threshold"] is not None:
        opts["ransac"] = True  # a threshold is RANSAC's inlier distance: it means robust estimation
    if opts["ransac"] and opts["threshold"] is None and len(files) == 1:
        raise click.UsageError("--ransac needs --threshold (a distance such as 0.05, or 1% of the target's diagonal)")
    if len(files) == 1 and opts["pairing"] != "auto":
        raise click.UsageError("--pairing applies to two files (SOURCE TARGET), not to a correspondence file")
    if len(files) == 1 and opts["output"]:
        raise click.UsageError("-o/--output writes the moved source cloud: give SOURCE TARGET files")
    if opts["init_transform"] and opts["pairing"] != "nearest":
        raise click.UsageError("--init is the starting transform of --pairing nearest")

    from ..thread_pools import settle_thread_pools

    settle_thread_pools()  # before numpy and the k-d tree load
    from ...io.writers.atomic import check_outputs, write_outputs
    from ...pipeline.align import align
    from ...pipeline.options import (
        AlignOptions,
        ConsensusOptions,
        EstimationOptions,
        FeatureOptions,
        GateOptions,
        PhaseOptions,
        RefinementOptions,
        StreamingOptions,
        SurveyOptions,
        VerificationOptions,
    )
    from ..rendering.outputs import moved_source, note, residuals_csv, unwritten_source_attributes, warn_unwritten

    outputs = [opts["transform_out"], opts["residuals_out"], opts["output"], opts["report"]]
    to_stdout = check_stdio(
        [*files, opts["init_transform"], opts["expect"]],
        dict(zip(("-t/--transform-out", "--residuals-out", "-o/--output", "--report"), outputs, strict=True)),
        "--json" if session.json else None,
    )
    set_stdin_format(opts["stdio_format"])
    check_outputs(outputs, opts["overwrite"], stdout=True, inputs=[*files, opts["init_transform"], opts["expect"]])
    options = AlignOptions(  # assembled from the command's option groups
        estimation=EstimationOptions(
            model=opts["model"],
            method=opts["method"],
            up=opts["up"],
            pairing=opts["pairing"],
            weights_column=opts["weights_column"],
            columns=tuple(c for c in opts["columns"].split(",") if c.strip()) if opts["columns"] else None,
            nan=opts["nan"],
        ),
        consensus=ConsensusOptions(
            ransac=opts["ransac"],
            threshold=opts["threshold"],
            confidence=opts["confidence"],
            max_iterations=opts["max_iterations"],
            seed=opts["seed"],
        ),
        features=FeatureOptions(
            voxel=opts["voxel"],
            matching=opts["matching"],
            match_ratio=opts["match_ratio"],
            fpfh=opts["fpfh"],
        ),
        refinement=RefinementOptions(
            icp=not opts["no_icp"],
            icp_method=opts["icp_method"],
            icp_max_distance=opts["icp_max_distance"],
            icp_iterations=opts["icp_iterations"],
            icp_weighting=opts["icp_weighting"],
            require_converged=opts["require_converged"],
            init=opts["init_transform"],
        ),
        verification=VerificationOptions(
            accept_unverified=opts["accept_unverified"],
            source_viewpoint=opts["source_viewpoint"],
            target_viewpoint=opts["target_viewpoint"],
            exact_residuals=bool(opts["residuals_out"] or opts["report"]),  # only these show the far points
        ),
        gates=GateOptions(
            min_inlier_ratio=opts["min_inlier_ratio"],
            max_rmse=opts["max_rmse"],
            max_p95=opts["max_p95"],
            expect=opts["expect"],
            max_rotation_error=opts["max_rotation_error"],
            max_translation_error=opts["max_translation_error"],
        ),
        survey=SurveyOptions(
            sigma=opts["sigma"],
            alpha=opts["alpha"],
            robust=opts["robust"],
            helmert_convention=opts["helmert_convention"],
            require_global_test=opts["require_global_test"],
            alpha0=opts["alpha0"],
        ),
        phase=PhaseOptions(
            phase_cell=opts["phase_cell"],
        ),
        streaming=StreamingOptions(
            out_of_core=opts["out_of_core"],
            memory_budget=opts["memory_budget"],
            chunk_points=opts["chunk_points"],
        ),
    )
    from ..rendering.progress_line import progress_line

    with progress_line(session.quiet):
        result = align(files[0], files[1] if len(files) == 2 else None, options)
    document = result.to_dict()
    payloads: dict[str, bytes] = {}
    output_notes: tuple[str, ...] = ()
    if opts["transform_out"]:
        kind = opts["stdio_format"] if opts["stdio_format"] in ("txt", "npy", "json") else "txt"
        transform_name = named(opts["transform_out"], kind)
        from ...io.transforms import matrix_bytes

        payloads[opts["transform_out"]] = matrix_bytes(transform_name, result.transform.matrix, document)
    if opts["residuals_out"]:
        payloads[opts["residuals_out"]] = residuals_csv(result)
    if opts["output"]:
        output_name = named(opts["output"], opts["stdio_format"], files[0])
        payloads[opts["output"]], output_notes = moved_source(output_name, result, opts["precision"])
    if opts["report"]:
        from ...report import result_report

        title = "pointalign align " + " ".join(files)
        with progress_line(session.quiet):  # "writing report": on a big cloud it is a stage of its own
            page = result_report(
                document,
                result.source_points,
                result.target_points,
                result.residuals,
                title,
                inliers=result.inlier_mask,
                ids=result.ids,
            )
        payloads[opts["report"]] = page.encode()
    write_outputs(payloads, opts["overwrite"])

    if session.json:
        click.echo(json.dumps(document, indent=2))
    elif not to_stdout:
        from ...io.transforms import format_matrix

        click.echo(format_matrix(result.transform.matrix), nl=False)
    if not session.quiet:
        from ..rendering.render import print_summary

        if opts["output"]:
            output_name = named(opts["output"], opts["stdio_format"], files[0])
            warn_unwritten(output_name, unwritten_source_attributes(output_name, result))
            for line in output_notes:
                note(line)
        print_summary(result, document, session.verbose)
        if _surveyor_asked(document, opts, session.verbose):
            from ..rendering.survey_render import print_survey

            print_survey(document, session.verbose)
    if result.status == "unverified":  # only with --accept-unverified; printed even with -q, like a gate
        click.echo(f"pointalign: warning: unverified registration: {result.verification.summary()}", err=True)
    if not all(g.passed for g in result.gates):
        from ...pipeline.gates import gate_summary

        raise GateFailed(gate_summary(result.gates))


def _surveyor_asked(document: dict[str, Any], opts: dict[str, Any], verbose: int) -> bool:
    """The surveyor's block (sigma0, Helmert, the points worst first) is printed for those who asked for a
    survey (--sigma or a sigma column, --robust, --require-global-test) or for more (-v); it is always in the
    document."""
    survey = document.get("uncertainty")
    if survey is None:
        return False
    asked = opts["sigma"] is not None or opts["robust"] is not None or opts["require_global_test"]
    return bool(asked or verbose or survey.get("sigma_apriori") is not None)
