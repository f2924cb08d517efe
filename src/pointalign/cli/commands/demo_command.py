"""``pointalign demo``: the main job on the bundled sample data, with what to look at."""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

import click

from ..main import GateFailed, Session, cli


def sample_folder() -> Path | None:
    """The repository's ``sample_data/`` beside ``src/`` (an editable or source install)."""
    candidate = Path(__file__).resolve().parents[3] / "sample_data"
    return candidate if (candidate / "control_points_3d.csv").is_file() else None


@cli.command(
    "demo",
    short_help="Run the main job on the bundled sample data.",
    epilog="\b\nExamples:\n  pointalign demo\n  pointalign demo --out demo_output",
)
@click.option(
    "--out",
    "out_dir",
    type=click.Path(file_okay=False),
    help="Folder for the outputs (default: a new temporary folder).",
)
@click.option("--overwrite", is_flag=True, help="Replace outputs already in --out.")
@click.option("-q", "--quiet", is_flag=True, help="Only the final line.")
@click.pass_obj
def demo_command(session: Session, out_dir: str | None, overwrite: bool, quiet: bool) -> None:
    """Align the sample survey control points (with blunders) robustly, register two partial scans
    without correspondences, check each result against the known truth, and show the files and
    commands to look at."""
    session.quiet = quiet
    import numpy as np
    from rich.console import Console

    from ...core.geometry.transform import rotation_difference_deg
    from ...io.transforms import format_matrix, read_transform
    from ...io.writers.atomic import check_outputs, write_outputs
    from ...pipeline.align import align
    from ...pipeline.options import AlignOptions, Distance
    from ...samples.data import write_sample_data
    from ..rendering.outputs import moved_source_bytes, residuals_csv
    from ..rendering.render import print_summary

    console = Console(stderr=True, highlight=False, quiet=quiet, width=None if sys.stderr.isatty() else 120)
    data = sample_folder()
    if data is None:
        data = Path(tempfile.mkdtemp(prefix="pointalign-samples-"))
        write_sample_data(str(data))
        console.print(f"[dim]sample_data/ not found beside the package: generated it in {_escaped(data)}[/]")
    out = Path(out_dir) if out_dir else Path(tempfile.mkdtemp(prefix="pointalign-demo-"))
    out.mkdir(parents=True, exist_ok=True)
    jobs = [
        ("control_points_3d", AlignOptions(ransac=True, threshold=Distance(0.05), max_rmse=Distance(0.02))),
        ("control_points_2d", AlignOptions(model="similarity", ransac=True, threshold=Distance(1.5))),
    ]
    planned = [str(out / f"{name}_{kind}") for name, _ in jobs for kind in ("T.json", "residuals.csv")]
    planned += [str(out / "scans_T.json"), str(out / "scan_a_moved.ply")]
    check_outputs(planned, overwrite)
    failures = []
    for name, options in jobs:
        pairs = data / f"{name}.csv"
        flags = f"--model {options.model} " if options.model != "rigid" else ""
        flags += f"--ransac --threshold {options.threshold}"
        if options.max_rmse is not None:
            flags += f" --max-rmse {options.max_rmse}"
        console.rule(f"[bold]{name}")
        console.print(
            f"$ pointalign align {_short(pairs)} {flags} -t {_short(out / (name + '_T.json'))} "
            f"--residuals-out {_short(out / (name + '_residuals.csv'))}"
        )
        result = align(str(pairs), None, options)
        document = result.to_dict()
        write_outputs(
            {
                str(out / f"{name}_T.json"): (json.dumps(document, indent=2) + "\n").encode(),
                str(out / f"{name}_residuals.csv"): residuals_csv(result),
            },
            overwrite,
        )
        if not quiet:
            print_summary(result, document)
        truth = read_transform(str(data / f"{name}_truth.txt"))
        angle = rotation_difference_deg(result.transform, truth)
        shift = float(abs(result.transform.translation - truth.translation).max())
        outliers = _outliers(result)
        console.print(
            f"[bold]look at:[/] the {len(outliers)} outliers RANSAC set aside ({', '.join(outliers)}), "
            f"rmse {result.stats.rmse:.4g} over the inliers; against the known truth the rotation is off by "
            f"{angle:.2e}° and the translation by {shift:.2e}."
        )
        if result.status != "ok":
            failures.append(name)
    console.rule("[bold]scans (no correspondences)")
    a, b = data / "scan_a.ply", data / "scan_b.ply"
    console.print(
        f"$ pointalign align {_short(a)} {_short(b)} -o {_short(out / 'scan_a_moved.ply')} "
        f"-t {_short(out / 'scans_T.json')}"
    )
    result = align(str(a), str(b), AlignOptions())
    document = result.to_dict()
    write_outputs(
        {
            str(out / "scans_T.json"): (json.dumps(document, indent=2) + "\n").encode(),
            str(out / "scan_a_moved.ply"): moved_source_bytes(str(out / "scan_a_moved.ply"), result),
        },
        overwrite,
    )
    if not quiet:
        print_summary(result, document)
    truth = read_transform(str(data / "scan_b_from_a_truth.txt"))
    angle = rotation_difference_deg(result.transform, truth)
    shift = float(np.linalg.norm(result.transform.translation - truth.translation))
    console.print(
        f"[bold]look at:[/] two partial scans, matched by {result.pairing_detail['matches']} FPFH correspondences, "
        f"registered with RANSAC then ICP ({result.icp.iterations if result.icp else 0} iterations); "
        f"against the truth the rotation is off by {angle:.2e}° and the translation by {shift:.2e} m; "
        f"open scan_a_moved.ply with scan_b.ply in a viewer to see them overlap."
    )
    if angle > 1.0 or shift > 0.005:
        failures.append("scans")
    console.rule()
    console.print(
        f"Outputs in {_escaped(out)}: *_T.json (the result document), *_residuals.csv (index, residual, inlier), "
        "scan_a_moved.ply (scan A in scan B's frame)."
    )
    console.print("Next: `pointalign align --help`, and the README's examples.")
    click.echo(format_matrix(read_transform(str(out / "control_points_3d_T.json")).matrix), nl=False)
    if quiet:  # the one line -q promises: the verdict and where the outputs are
        verdict = f"failed for {', '.join(failures)}" if failures else f"{len(jobs) + 1} jobs within their known truths"
        click.echo(f"pointalign demo: {verdict}; outputs in {out}", err=True)
    if failures:
        raise GateFailed(f"demo gates failed for {', '.join(failures)}")


def _outliers(result: object) -> list[str]:
    """The pairs RANSAC set aside, by their id when the file has one (CP011), else by data row (from 1)."""
    mask, ids = result.inlier_mask, result.ids  # type: ignore[attr-defined]
    rows = [i for i in range(len(mask)) if not mask[i]]
    if ids is not None:
        return [str(ids[i]) for i in rows]
    return [f"row {i + 1}" for i in rows]  # counted from 1, as the sample files' comments count them


def _short(path: Path) -> str:
    """The path as printed (relative when shorter), escaped: a path is never rich markup."""
    from rich.markup import escape

    relative = os.path.relpath(path)
    return escape(str(path) if relative.startswith("..") else relative)


def _escaped(path: Path) -> str:
    from rich.markup import escape

    return escape(str(path))
