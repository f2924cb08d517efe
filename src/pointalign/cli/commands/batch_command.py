"""``pointalign batch``: many alignments from a manifest, on local processes or a Dask cluster."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable, Iterator
from typing import Any

import click

from ..main import Session, cli
from ..parsing.options import gate_options, overwrite_option, report_option, verbosity_options

BATCH_EXAMPLES = """
\b
Examples:
  pointalign batch scans.csv --results results.jsonl --junit junit.xml
  pointalign batch scans.jsonl --jobs 4 --report batch.html --max-rmse 0.002
  pointalign batch scans.csv --scheduler tcp://10.0.0.5:8786 --results r.jsonl
  pointalign batch scans.csv --skip-existing    # resume: skip rows done
  pointalign batch scans.csv --jobs 2 --row-timeout 600   # 10 min a row

\b
A manifest row (CSV header or JSON Lines keys): source, target (or pairs),
optional output, transform_out, residuals_out, name, and any align option
(model, ransac, threshold, pairing, voxel, icp_method, max_rmse, expect,
max_rotation_error, ...). Paths are relative to the manifest.
"""


def _local(
    rows: list[Any], arguments: tuple[Any, ...], jobs: int, row_timeout: float | None = None
) -> Iterator[tuple[int, dict[str, Any]]]:
    from ...pipeline.batch.run import run_row

    if jobs > 1 or row_timeout is not None:  # worker processes: one that dies or hangs costs only its row
        from ...pipeline.batch.workers import run_in_workers

        yield from run_in_workers(rows, arguments, jobs, row_timeout)
        return
    for i, row in enumerate(rows):
        yield i, run_row(row, *arguments)


def _dask(rows: list[Any], arguments: tuple[Any, ...], address: str) -> Iterator[tuple[int, dict[str, Any]]]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        from ...errors import MissingDependencyError

        raise MissingDependencyError("--scheduler needs Dask: pip install 'pointalign[distributed]'") from None
    from ...errors import InputError
    from ...pipeline.batch.run import run_row

    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise InputError(f"--scheduler {address}: cannot reach the Dask scheduler ({exc})") from None
    try:
        futures = [
            client.submit(run_row, row, *arguments, pure=False, key=f"pointalign-row-{row.index}-{os.getpid()}")
            for row in rows
        ]
        index = {future.key: i for i, future in enumerate(futures)}
        for future in as_completed(futures):
            yield index[future.key], future.result()
    finally:
        client.close()


def _summary(records: list[dict[str, Any]], quiet: bool) -> None:
    if quiet:
        return
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    console = Console(stderr=True, highlight=False, width=None if sys.stderr.isatty() else 120)
    table = Table(title="pointalign batch", title_justify="left")
    for column in ("#", "name", "status", "rmse", "inliers", "rotation °", "message"):
        table.add_column(column, overflow="fold")
    colours = {"ok": "green", "gate_failed": "red", "error": "magenta", "skipped": "dim", "unverified": "yellow"}
    for record in records:
        doc = record["result"]
        residuals, inliers, transform = doc.get("residuals") or {}, doc.get("inliers") or {}, doc.get("transform") or {}
        message = (doc.get("error") or {}).get("message", "")
        if record["status"] == "gate_failed":
            from ...pipeline.gates import Gate, gate_summary

            message = gate_summary(tuple(Gate(**g) for g in doc.get("gates", [])))
        table.add_row(
            str(record["row"]),
            escape(record["name"]),  # user text, not markup
            f"[{colours[record['status']]}]{record['status']}[/]",
            f"{residuals['rmse']:.4g}" if residuals.get("rmse") is not None else "",
            f"{inliers['ratio']:.1%}" if "ratio" in inliers else "",
            f"{transform['rotation_angle_deg']:.3f}" if "rotation_angle_deg" in transform else "",
            escape(message[:300]),
        )
    from ..rendering.console import print_renderables

    print_renderables(table)  # off a terminal: no folding at 120 columns, no padded lines
    counts: dict[str, int] = {}
    for record in records:
        counts[record["status"]] = counts.get(record["status"], 0) + 1
    console.print(", ".join(f"{n} {status}" for status, n in sorted(counts.items())) + f" of {len(records)} rows")


def _line(record: dict[str, Any]) -> str:
    return json.dumps({"row": record["row"], "name": record["name"], **record["result"]})


def _run(
    runner: Callable[..., Iterator[tuple[int, dict[str, Any]]]], rows: list[Any], quiet: bool, log: Any, *args: Any
) -> list[dict[str, Any]]:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from ...io.writers.atomic import keep_created

    records: list[dict[str, Any] | None] = [None] * len(rows)
    console = Console(stderr=True, quiet=quiet)
    columns = (
        TextColumn("[progress.description]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=console, transient=True) as progress:
        task = progress.add_task("aligning", total=len(rows))
        for i, record in runner(rows, *args):
            records[i] = record
            log.add(i, _line(record))  # on disk now: a batch killed later keeps this row
            keep_created()  # and the files the row wrote
            progress.advance(task)
    return [r for r in records if r is not None]


@cli.command("batch", epilog=BATCH_EXAMPLES, short_help="Many alignments from a CSV/JSONL manifest.")
@click.argument("manifest", type=click.Path(dir_okay=False))
@click.option(
    "--results",
    type=click.Path(dir_okay=False),
    help="Write one result document per row (JSON Lines). Each row is also appended to RESULTS.partial as it "
    "finishes, so a killed batch keeps its finished rows (stopped by SIGTERM or Ctrl-C: they are in RESULTS).",
)
@click.option("--junit", type=click.Path(dir_okay=False), help="Write a JUnit XML file, one test case per row.")
@report_option
@click.option("--jobs", type=click.IntRange(min=1), default=1, show_default=True, help="Local worker processes.")
@click.option("--scheduler", metavar="ADDRESS", help="Run on a Dask distributed cluster (e.g. tcp://host:8786).")
@click.option("--skip-existing", is_flag=True, help="Skip rows whose declared outputs all exist (resume a batch).")
@click.option(
    "--row-timeout",
    type=click.FloatRange(min=0.0, min_open=True, max=1e9),
    metavar="S",
    help="Stop a row that runs longer than S seconds (its record says so, exit code 1); rows run in worker processes. "
    "No default: without it a row that never ends (a hung network mount, a stuck sensor stream) holds the batch.",
)
@gate_options
@overwrite_option
@verbosity_options
@click.pass_obj
def batch_command(
    session: Session,
    manifest: str,
    results: str | None,
    junit: str | None,
    report: str | None,  # type: ignore[no-untyped-def]
    jobs: int,
    scheduler: str | None,
    skip_existing: bool,
    row_timeout: float | None,
    max_rmse,
    max_p95,
    min_inlier_ratio,
    overwrite: bool,
    verbose: int,
    quiet: bool,
) -> int:
    """Run every row of MANIFEST; exit with the worst row's code (0 < 3 < 1 < 2 < 70 by severity)."""
    session.verbose, session.quiet = verbose, quiet
    from ...io.manifest import read_manifest
    from ...io.writers.atomic import check_outputs, keep_created, write_outputs
    from ...io.writers.junit import junit_xml

    if scheduler and jobs > 1:
        raise click.UsageError("--jobs runs local processes and --scheduler a Dask cluster: choose one")
    if manifest == "-":  # its rows' relative paths need a folder to be relative to
        raise click.UsageError("MANIFEST '-' (standard input) is not supported: name the manifest file")
    check_outputs([results, junit, report], overwrite, stdout=True, inputs=[manifest])  # one may be standard output
    rows = read_manifest(manifest)
    from ...pipeline.batch.run import check_distinct_outputs

    check_distinct_outputs(manifest, rows, [results, junit, report])
    defaults = {
        k: v
        for k, v in {"max_rmse": max_rmse, "max_p95": max_p95, "min_inlier_ratio": min_inlier_ratio}.items()
        if v is not None
    }
    arguments = (os.path.dirname(os.path.abspath(manifest)), defaults, overwrite, skip_existing)
    from ...errors import Terminated
    from ...io.writers.results_log import ResultsLog, partial_path

    if partial_path(results):  # the rows' file while the batch runs: checked as any output
        check_outputs([partial_path(results)], overwrite, inputs=[manifest])
    log = ResultsLog(results, overwrite)
    try:
        if scheduler:
            records = _run(_dask, rows, quiet, log, arguments, scheduler)
        else:
            records = _run(_local, rows, quiet, log, arguments, jobs, row_timeout)
    except BaseException as exc:  # stopped (SIGTERM, Ctrl-C) or failed: the rows that had finished are kept
        if results and log.lines:
            log.close(lambda: write_outputs({results: log.text()}, overwrite))
            keep_created()  # the finished rows stand
            if not quiet and isinstance(exc, (KeyboardInterrupt, Terminated)):
                click.echo(f"pointalign: {len(log.lines)} of {len(rows)} rows had finished: in {results}", err=True)
        else:
            log.close()
        raise
    payloads: dict[str, bytes] = {}
    if results:
        payloads[results] = log.text()
    if junit:
        payloads[junit] = junit_xml(records, os.path.basename(manifest))
    if report:
        from ...report import batch_report

        payloads[report] = batch_report(
            records,
            f"pointalign batch {manifest}",
            manifest=rows,
            manifest_folder=arguments[0],
            report_folder=None if report == "-" else os.path.dirname(os.path.abspath(report)),
        ).encode()
    log.close(lambda: write_outputs(payloads, overwrite))
    _summary(records, quiet)
    return max(records, key=lambda r: _SEVERITY[r["exit_code"]])["exit_code"]


# The batch's exit code is its worst row's: an internal error outranks bad input, which outranks a
# failed alignment, which outranks a failed gate (as the contract orders its codes 70 > 2 > 1 > 3 > 0).
_SEVERITY = {0: 0, 3: 1, 1: 2, 2: 3, 70: 4}
