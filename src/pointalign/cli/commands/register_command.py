"""``pointalign register``: many scans into one frame (pairwise edges, a pose graph, one merged cloud)."""

from __future__ import annotations

import json
import os
from typing import Any

import click

from ..main import Session, cli
from ..parsing.options import DISTANCE, json_option, nan_option, overwrite_option, report_option, verbosity_options

REGISTER_EXAMPLES = """
\b
Examples:
  pointalign register scans/*.ply -o merged.ply --poses-out poses/
  pointalign register a.ply b.ply c.ply --reference b --poses-out p.json
  pointalign register sweep/*.ply --pairs sequential --window 2 --jobs 2
  pointalign register scans.csv --refine -o merged.las   # path,pose,fixed

\b
Each pose T_reference_scan maps the scan into the reference scan's frame
(the first, or --reference). A manifest (.csv with a header, or .jsonl)
lists path, optional name, pose (an initial pose file) and fixed (true:
hold that pose). Exit codes as for align: 1 when a scan is reached by no
verified edge after every pair that could join it was tried (unless
--allow-disconnected), 2 for bad input.
"""


def _is_manifest(paths: tuple[str, ...]) -> bool:
    return len(paths) == 1 and paths[0].lower().endswith((".csv", ".jsonl", ".ndjson"))


def _reference(scans: list[Any], name: str | None) -> int:
    from ...errors import InputError

    if name is None:
        return 0
    for scan in scans:
        if name in (scan.name, scan.cloud.info.path) or os.path.realpath(name) == os.path.realpath(
            scan.cloud.info.path
        ):
            return int(scan.index)
    raise InputError(f"--reference {name}: no such scan (scans: {', '.join(s.name for s in scans)})")


def _init_poses(path: str, scans: list[Any]) -> list[Any]:
    """Initial poses from a folder of <name>.txt files or a register result document (poses.json)."""
    from dataclasses import replace

    from ...errors import InputError
    from ...io.files import read_bytes
    from ...io.transforms import read_transform

    poses = {}
    if os.path.isdir(path):
        for scan in scans:
            file = os.path.join(path, _file_name(scan.name))
            if not os.path.exists(file):
                raise InputError(f"--init-poses {path}: no {os.path.basename(file)} for scan {scan.name}")
            try:
                matrix = read_transform(file).matrix
            except InputError as exc:
                raise InputError(f"--init-poses: scan {scan.name}: {exc}") from None
            poses[scan.index] = _rigid_pose(matrix, f"--init-poses {file}", scan.name)
    else:
        if not os.path.lexists(path):
            raise InputError(f"--init-poses {path}: no such file or folder")
        data, _ = read_bytes(path)  # a FIFO or a device refused, not waited on
        try:
            document = json.loads(data.decode("utf-8"))
            given = {s["name"]: s["pose"] for s in document["scans"]}
        except RecursionError:  # the parser's own stack: nested past Python's limit
            raise InputError(f"--init-poses {path}: not a register result document (nested too deep)") from None
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise InputError(f"--init-poses {path}: not a register result document with scans[].pose ({exc})") from None
        for scan in scans:
            if given.get(scan.name) is None:
                raise InputError(f"--init-poses {path}: no pose for scan {scan.name}")
            poses[scan.index] = _rigid_pose(given[scan.name], f"--init-poses {path}", scan.name)
    return [replace(s, init=poses[s.index]) for s in scans]


def _rigid_pose(value: Any, where: str, scan: str) -> Any:
    """The 4x4 rigid pose ``value`` of ``scan``, or bad input naming the file and the scan (a pose the graph
    would start from must be a rotation and a translation, in finite numbers)."""
    import numpy as np

    from ...core.geometry.orthonormal import ORTHONORMAL_TOLERANCE, nearest_similarity
    from ...core.geometry.transform import Transform
    from ...errors import InputError

    try:
        matrix = np.asarray(value, dtype=np.float64)
    except (ValueError, TypeError, OverflowError, RecursionError):
        raise InputError(f"{where}: the pose of scan {scan} is not a matrix of numbers") from None
    if matrix.shape != (4, 4):
        raise InputError(f"{where}: the pose of scan {scan} is not a 4x4 matrix (found shape {matrix.shape})")
    if not np.isfinite(matrix).all():
        raise InputError(f"{where}: the pose of scan {scan} holds NaN or infinite values")
    try:
        transform = nearest_similarity(matrix).transform
    except ValueError as exc:
        raise InputError(f"{where}: the pose of scan {scan}: {exc}") from None
    if abs(transform.scale - 1.0) > ORTHONORMAL_TOLERANCE:
        raise InputError(f"{where}: the pose of scan {scan} scales by {transform.scale:.6g}: not a rigid pose")
    return Transform(transform.rotation, transform.translation, 1.0)  # published to a few digits: rigid


def _file_name(name: str) -> str:
    return name.replace(os.sep, "_").replace("/", "_") + ".txt"


def _summary(document: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console(stderr=True, highlight=False, width=120)
    table = Table(title=f"pointalign register · reference {document['reference']}", title_justify="left")
    for column in ("scan", "points", "pose", "rotation °", "translation"):
        table.add_column(column)
    for scan in document["scans"]:
        pose = scan["pose"]
        if pose is None:
            table.add_row(scan["name"], str(scan["points"]), "[red]not connected[/]", "", "")
            continue
        import numpy as np

        from ...core.geometry.transform import Transform

        t = Transform.from_matrix(np.array(pose))
        table.add_row(
            scan["name"],
            str(scan["points"]),
            "fixed" if scan["fixed"] else "ok",
            f"{t.rotation_angle_deg:.3f}",
            f"{float(np.linalg.norm(t.translation)):.4g}",
        )
    console.print(table)
    graph = document["graph"]
    residual = graph["residual_displacement"]
    console.print(
        f"{document['pairs']['candidates']} pairs ({document['pairs']['rule']}): {graph['edges_kept']} edges kept, "
        f"{graph['edges_pruned']} pruned, {len(document['skipped'])} skipped"
        + (f"; residual displacement mean {residual['mean']:.3g}, max {residual['max']:.3g}" if residual else "")
    )


@cli.command("register", epilog=REGISTER_EXAMPLES, short_help="Many scans into one frame (pose graph, merged cloud).")
@click.argument("scans", nargs=-1, required=True, type=click.Path())
@click.option("--reference", help="The scan whose frame the poses are in (name or path; default: the first).")
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Write the merged cloud (with a scan index).")
@click.option(
    "--poses-out", type=click.Path(), help="A folder (one T_reference_scan .txt per scan) or a .json document."
)
@report_option
@json_option
@click.option(
    "--pairs",
    "pair_mode",
    type=click.Choice(["auto", "all", "sequential"], case_sensitive=False),
    default="auto",
    show_default=True,
    help="Candidate pairs: every pair up to --max-pairs then nearest by shape (auto), every pair, or each scan "
    "with the next --window scans.",
)
@click.option(
    "--window", type=click.IntRange(min=1), default=3, show_default=True, help="Neighbours per scan (sequential, auto)."
)
@click.option(
    "--max-pairs",
    type=click.IntRange(min=1),
    default=45,
    show_default=True,
    help="auto: all pairs up to this many; past it, nearest by shape, then pairs joining groups left apart.",
)
@click.option(
    "--pairs-file", type=click.Path(dir_okay=False), help="The candidate pairs: 'source target' (names) a line."
)
@click.option(
    "--init-poses",
    type=click.Path(),
    help="Initial poses (a folder of <scan>.txt, or a poses .json): the pairs that overlap, each pair's ICP start.",
)
@click.option(
    "--min-overlap",
    type=click.FloatRange(0.0, 1.0),
    default=0.25,
    show_default=True,
    help="An edge's least ICP fitness.",
)
@click.option(
    "--loop-closures",
    type=click.IntRange(min=0),
    default=4,
    show_default=True,
    help="auto: past the candidates, the pose-predicted pairs a scan takes at most, largest predicted overlap first.",
)
@click.option("--refine", is_flag=True, help="A last ICP of each scan against the merged others.")
@click.option(
    "--allow-disconnected", is_flag=True, help="List scans no edge reaches (without a pose) instead of failing."
)
@click.option("--voxel", type=DISTANCE, help="Thin the merged cloud to one point per cell of this size (D or P%).")
@click.option(
    "--feature-voxel", type=DISTANCE, help="Pairwise registration voxel, D or P% (default: the reference's automatic)."
)
@click.option(
    "--fpfh",
    type=click.Choice(["numpy", "open3d"], case_sensitive=False),
    default="numpy",
    show_default=True,
    help="FPFH engine.",
)
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="RANSAC seed.")
@click.option(
    "--max-iterations", type=click.IntRange(min=1), default=100_000, show_default=True,
    help="RANSAC samples per pair (as align); fewer make pairs that do not overlap fail sooner.",
)  # fmt: skip
@click.option(
    "--jobs", type=click.IntRange(min=1), default=1, show_default=True, help="Local worker processes for the edges."
)
@click.option("--scheduler", metavar="ADDRESS", help="Register the edges on a Dask cluster (tcp://host:8786).")
@nan_option
@overwrite_option
@verbosity_options
@click.pass_obj
def register_command(session: Session, scans: tuple[str, ...], **o: Any) -> int:
    """Register SCAN... (two or more clouds, or one .csv/.jsonl manifest) into one frame."""
    session.json, session.verbose, session.quiet = o["as_json"], o["verbose"], o["quiet"]
    from ...core.geometry.sampling import bounding_diagonal
    from ...errors import InputError
    from ...io.clouds.formats import cloud_bytes
    from ...io.transforms import format_matrix
    from ...io.writers.atomic import check_outputs, write_outputs
    from ...pipeline.many_scans.outputs import merged_cloud, to_document
    from ...pipeline.many_scans.register import register_many, require_connected
    from ...pipeline.many_scans.scan_set import (
        candidate_pairs,
        check_distinct_names,
        read_pairs_file,
        read_scan_manifest,
        read_scans,
        scans_in,
    )
    from ...pipeline.options import AlignOptions
    from ...pipeline.parallel import DaskRunner, LocalRunner

    if o["scheduler"] and o["jobs"] > 1:
        raise click.UsageError("--jobs runs local processes and --scheduler a Dask cluster: choose one")
    poses_out = o["poses_out"]
    poses_json = poses_out is not None and poses_out.lower().endswith(".json")
    inputs = [*scans, o["init_poses"], o["pairs_file"]]  # never replaced, even with --overwrite
    check_outputs([o["output"], o["report"], poses_out if poses_json else None], o["overwrite"], inputs=inputs)
    if poses_out is not None and not poses_json and os.path.exists(poses_out) and not os.path.isdir(poses_out):
        raise InputError(f"--poses-out {poses_out}: exists and is not a folder (name a folder or a .json file)")
    scans = tuple(scans_in(list(scans)))  # a folder stands for the clouds it holds
    loaded = read_scan_manifest(scans[0], o["nan"]) if _is_manifest(scans) else read_scans(list(scans), o["nan"])
    check_distinct_names(loaded, _file_name)
    if o["output"] is not None:  # a manifest's scans are inputs too
        check_outputs([o["output"]], o["overwrite"], inputs=[s.cloud.info.path for s in loaded])
    if o["init_poses"]:
        loaded = _init_poses(o["init_poses"], loaded)
    reference = _reference(loaded, o["reference"])
    if o["pairs_file"]:
        pairs, rule, more = read_pairs_file(o["pairs_file"], loaded), f"from {o['pairs_file']}", []
    else:
        pairs, rule, more = candidate_pairs(loaded, o["pair_mode"], o["window"], o["max_pairs"])
    files: list[str] = []
    if poses_out is not None and not poses_json:
        files = [os.path.join(poses_out, _file_name(s.name)) for s in loaded]
        if os.path.isdir(poses_out):
            check_outputs(files, o["overwrite"], inputs=[*inputs, *(s.cloud.info.path for s in loaded)])
    options = AlignOptions(
        pairing="features", voxel=o["feature_voxel"], fpfh=o["fpfh"], seed=o["seed"], max_iterations=o["max_iterations"]
    )
    from ..rendering.register_progress import edge_progress

    runner = DaskRunner(o["scheduler"]) if o["scheduler"] else LocalRunner(o["jobs"])
    try:
        with edge_progress(o["quiet"], len(pairs), runner, not o["scheduler"] and o["jobs"] == 1) as (shown, run):
            result = register_many(
                loaded,
                pairs,
                rule,
                options,
                reference=reference,
                min_overlap=o["min_overlap"],
                refine=o["refine"],
                runner=run,
                progress=shown,
                adaptive=o["pair_mode"] == "auto" and not o["pairs_file"],
                more=more,
                per_scan=o["loop_closures"],
            )
    finally:
        runner.close()
    require_connected(result, o["allow_disconnected"])
    document = to_document(result)
    payloads: dict[str, bytes] = {}
    merged = None
    if o["output"] or o["report"]:
        merged = merged_cloud(result, None)
    if o["output"]:
        thin = None
        if o["voxel"] is not None:
            thin = o["voxel"].resolve(bounding_diagonal(merged.points))  # type: ignore[union-attr]
        payloads[o["output"]] = cloud_bytes(o["output"], merged_cloud(result, thin) if thin else merged)  # type: ignore[arg-type]
    if poses_json:
        payloads[poses_out] = (json.dumps(document, indent=2) + "\n").encode()
    elif poses_out is not None:
        os.makedirs(poses_out, exist_ok=True)
        for scan, file in zip(loaded, files, strict=True):
            if scan.index in result.poses:
                payloads[file] = format_matrix(result.poses[scan.index]).encode()
    if o["report"]:
        from ...report.many import register_report

        payloads[o["report"]] = register_report(document, merged).encode()  # type: ignore[arg-type]
    write_outputs(payloads, o["overwrite"])
    if o["as_json"]:
        click.echo(json.dumps(document, indent=2))
    if not o["quiet"]:
        _summary(document)
    if not o["as_json"] and not poses_out and not o["output"]:
        for scan in document["scans"]:  # machine output: each scan's pose, as `align` prints its matrix
            if scan["pose"] is not None:
                click.echo(f"# {scan['name']}")
                click.echo(format_matrix(result.poses[scan["index"]]), nl=False)
    return 0
