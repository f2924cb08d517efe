"""``align ESTIMATE GROUNDTRUTH`` on trajectory files (TUM, KITTI, EuRoC): the options and the command body.

``align`` hands over here when ``--format`` is given or both files are sniffed as trajectories.
"""

from __future__ import annotations

import json
from typing import Any

import click

from ...io.trajectories.extensions import may_be_trajectory
from ...pipeline.trajectories.option_names import TRAJECTORY_OPTIONS
from ..main import GateFailed, Session
from ..parsing.options import DISTANCE, stack

TRAJECTORY_EXAMPLES = """
\b
Trajectories (TUM, KITTI, EuRoC; the estimate first, onto the ground truth):
  pointalign align estimate.txt groundtruth.txt   # evo_ape tum gt est -a
  pointalign align orb.txt gt.txt --max-rmse 0.05 --max-rpe 0.01 -q  # CI
  pointalign align mono.txt gt.txt --model similarity --rpe-delta 1 \\
      --rpe-unit m
  pointalign align est.csv data.csv --format euroc --t-offset 0.02 \\
      -o aligned.csv --residuals-out ape.csv
  pointalign align 00.txt 00_gt.txt --format kitti --ape-part rotation
  pointalign align vio.txt gt.txt --model yaw --up z   # VIO: 4 DoF
"""

TRAJECTORY_FORMATS = ("tum", "kitti", "euroc")  # values of align's --format (the stdio option) for trajectories
TRAJECTORY_KEYS = TRAJECTORY_OPTIONS  # the trajectory options' one list (batch rows read it too)

trajectory_options = stack(
    click.option(
        "--t-max-diff",
        type=click.FloatRange(min=0.0),
        help="Trajectories: most seconds between matched stamps  [default: 0.01, evo's]",
    ),
    click.option(
        "--t-offset", type=float, help="Trajectories: seconds added to the estimate's stamps before matching."
    ),
    click.option(
        "--association",
        type=click.Choice(["evo", "one-to-one"], case_sensitive=False),
        help="Trajectories: a pose that two stamps match (repeated stamps) is paired twice, as evo pairs it "
        "(evo), or only with the nearer (one-to-one)  [default: evo]",
    ),
    click.option(
        "--align-first",
        type=click.IntRange(min=1),
        help="Trajectories: fit on the first N matched poses only (evo's --n_to_align).",
    ),
    click.option(
        "--align-origin", is_flag=True, default=None, help="Trajectories: make the first poses equal (no fit)."
    ),
    click.option(
        "--ape-part",
        type=click.Choice(["translation", "rotation", "rotation-chordal", "full"], case_sensitive=False),
        help="Trajectories: APE of the position (m, default), the rotation angle (deg), |R−I| or |E−I| (evo's "
        "trans_part, angle_deg, rot_part, full).",
    ),
    click.option(
        "--rpe-delta", type=click.FloatRange(min=0.0, min_open=True), help="Trajectories: RPE step  [default: 1]"
    ),
    click.option(
        "--rpe-unit",
        type=click.Choice(["frames", "m"], case_sensitive=False),
        help="Trajectories: RPE step in poses or metres travelled  [default: frames]",
    ),
    click.option(
        "--max-rpe", type=DISTANCE, help="Gate, trajectories: exit 3 when the RPE translation rmse exceeds D."
    ),
)


def is_trajectory_call(files: tuple[str, ...], opts: dict[str, Any]) -> bool:
    """True when the two files are trajectories (``--format``, or either is sniffed as one)."""
    given = [k for k in TRAJECTORY_KEYS if opts.get(k) not in (None, False)]
    fmt = opts.get("stdio_format")
    if fmt is not None and str(fmt).lower() in TRAJECTORY_FORMATS:
        if len(files) != 2:
            raise click.UsageError(f"--format {fmt}: a trajectory format takes ESTIMATE GROUNDTRUTH (two files)")
        return True
    if len(files) == 2 and any(may_be_trajectory(f) for f in files):  # a .ply or .las never is one
        from ...io.trajectories.formats import sniff_trajectory

        # one trajectory is enough: the reader then says precisely what is wrong with the other file
        if sniff_trajectory(files[0]) is not None or sniff_trajectory(files[1]) is not None:
            return True
    if given:
        names = ", ".join("--" + k.replace("_", "-") for k in given)
        raise click.UsageError(f"{names}: trajectory options, and these files are not trajectories (give --format)")
    if opts.get("model") == "none":
        raise click.UsageError("--model none applies to trajectories (ESTIMATE GROUNDTRUTH)")
    return False


def _refuse_other_options(opts: dict[str, Any]) -> None:
    checks = (
        ("ransac", bool(opts.get("ransac")), "trajectory poses are matched by time: there is no RANSAC step"),
        ("threshold", opts.get("threshold") is not None, "there is no RANSAC step for trajectories"),
        ("pairing", opts.get("pairing", "auto") != "auto", "trajectories are matched by timestamp (KITTI: by line)"),
        ("weights-column", opts.get("weights_column") is not None, "trajectory poses carry no weights"),
        ("min-inlier-ratio", opts.get("min_inlier_ratio") is not None, "every matched pose is used"),
        ("method", opts.get("method", "svd") != "svd", "trajectories use the SVD (evo's Umeyama)"),
        ("voxel", opts.get("voxel") is not None, "a cloud option"),
        ("init", opts.get("init_transform") is not None, "a cloud option"),
        ("no-icp", bool(opts.get("no_icp")), "a cloud option"),
        ("require-converged", bool(opts.get("require_converged")), "a cloud option"),
    )
    for name, given, why in checks:
        if given:
            raise click.UsageError(f"--{name} does not apply to trajectories ({why})")


def trajectory_options_from(opts: dict[str, Any]) -> Any:
    from ...pipeline.trajectories.evaluation import TrajectoryOptions

    columns = tuple(c for c in opts["columns"].split(",") if c.strip()) if opts.get("columns") else None
    fmt = opts.get("stdio_format")
    if fmt is not None and str(fmt).lower() not in TRAJECTORY_FORMATS:
        raise click.UsageError(f"--format {fmt}: trajectories are tum, kitti or euroc")
    settings: dict[str, Any] = {
        "format": None if fmt is None else str(fmt).lower(),
        "columns": columns,
        "nan": opts.get("nan", "error"),
        "model": opts.get("model", "rigid"),
        "up": opts.get("up") or "z",
        "align_first": opts.get("align_first"),
        "align_origin": bool(opts.get("align_origin")),
        "max_rmse": opts.get("max_rmse"),
        "max_p95": opts.get("max_p95"),
        "max_rpe": opts.get("max_rpe"),
        "expect": opts.get("expect"),
        "max_rotation_error": opts.get("max_rotation_error"),
        "max_translation_error": opts.get("max_translation_error"),
    }
    for key in ("t_max_diff", "t_offset", "ape_part", "rpe_delta", "rpe_unit"):
        if opts.get(key) is not None:
            settings[key] = opts[key]
    if opts.get("association") is not None:
        settings["association"] = str(opts["association"]).lower()
    return TrajectoryOptions(**settings)


def run_trajectory(session: Session, files: tuple[str, ...], opts: dict[str, Any]) -> None:
    """The body of ``align`` for two trajectory files: outputs, stdout, the summary, the gate exit."""
    _refuse_other_options(opts)
    from ...io.transforms import matrix_bytes
    from ...io.writers.atomic import check_outputs, write_outputs
    from ...pipeline.trajectories.evaluation import align_trajectories, aligned_estimate_bytes, residuals_csv

    outputs = [opts.get("transform_out"), opts.get("residuals_out"), opts.get("output"), opts.get("report")]
    check_outputs(outputs, opts.get("overwrite", False))
    options = trajectory_options_from(opts)
    result = align_trajectories(files[0], files[1], options)
    document = result.to_dict()
    payloads: dict[str, bytes] = {}
    if opts.get("transform_out"):
        payloads[opts["transform_out"]] = matrix_bytes(opts["transform_out"], result.transform.matrix, document)
    if opts.get("residuals_out"):
        payloads[opts["residuals_out"]] = residuals_csv(result)
    if opts.get("output"):
        payloads[opts["output"]] = aligned_estimate_bytes(result)
    if opts.get("report"):
        from ...report.trajectory_page import trajectory_report

        title = "pointalign align " + " ".join(files)
        payloads[opts["report"]] = trajectory_report(document, result, title).encode()
    write_outputs(payloads, opts.get("overwrite", False))
    if session.json:
        click.echo(json.dumps(document, indent=2))
    else:
        from ...io.transforms import format_matrix

        click.echo(format_matrix(result.transform.matrix), nl=False)
    if not session.quiet:
        from ..rendering.trajectory_render import print_trajectory_summary

        print_trajectory_summary(result, document, session.verbose)
    if result.status != "ok":
        from ...pipeline.gates import gate_summary

        raise GateFailed(gate_summary(result.gates))
