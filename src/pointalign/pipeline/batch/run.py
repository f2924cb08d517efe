"""Batch: a manifest of alignments (CSV with a header, or JSON Lines), each row run on its own.

``run_row`` never raises: every outcome (ok, gate failed, error of any kind) becomes a record with
the row's result document and exit code, so one bad row never stops the others, and a row gives the
same record whether it runs in this process, in a pool of processes or on a Dask worker.
"""

from __future__ import annotations

import os
import traceback
from typing import Any

from ...errors import (
    NOT_ENOUGH_MEMORY,
    DegenerateError,
    InputError,
    NoConsensusError,
    NotConvergedError,
    PointAlignError,
    one_line,
    suggestion,
)
from ...io.manifest import Row
from ..options import AlignOptions, Distance

PATH_FIELDS = ("source", "target", "pairs", "output", "transform_out", "residuals_out", "init", "expect")
OUTPUT_FIELDS = ("output", "transform_out", "residuals_out")
_BOOLEAN = {
    "true": True,
    "yes": True,
    "1": True,
    "on": True,
    "false": False,
    "no": False,
    "0": False,
    "off": False,
    "": False,
}
_OPTION_TYPES = AlignOptions.types()


def _option(key: str, value: Any) -> Any:
    """A manifest cell as the AlignOptions field ``key`` wants it."""
    kind = str(_OPTION_TYPES[key])
    if isinstance(value, str):
        value = value.strip()
    if "Distance" in kind:
        return None if value in ("", None) else Distance.parse(value, key)
    if kind == "bool":
        if isinstance(value, bool):
            return value
        if str(value).lower() not in _BOOLEAN:
            raise InputError(f"{key}: expected true or false, got {value!r}")
        return _BOOLEAN[str(value).lower()]
    if value in ("", None):
        return None
    if kind.startswith("str") and not isinstance(value, str):
        raise InputError(f"expected text, got {value!r}")
    if kind == "int":
        if isinstance(value, bool) or (isinstance(value, float) and not value.is_integer()):
            raise InputError(f"expected a whole number, got {value!r}")
        return int(value)
    if "float" in kind:
        return float(value)
    if key == "columns":
        if not isinstance(value, str | list):
            raise InputError(f"expected column names or numbers (a list, or text with commas), got {value!r}")
        return tuple(str(c).strip() for c in (value.split(",") if isinstance(value, str) else value) if str(c).strip())
    return value


def row_options(row: Row, base: str, defaults: dict[str, Any]) -> tuple[dict[str, str], AlignOptions]:
    """(paths, options) of a row: paths resolved against the manifest's folder, options over ``defaults``."""
    paths = {}
    settings = dict(defaults)
    for key, value in row.values.items():
        if key in PATH_FIELDS:
            if value not in ("", None):
                text = os.path.expanduser(str(value).strip())
                paths[key] = text if os.path.isabs(text) else os.path.join(base, text)
        elif key in _OPTION_TYPES:
            try:
                converted = _option(key, value)
            except (ValueError, TypeError, OverflowError, InputError) as exc:
                raise InputError(f"row {row.index} ({row.name}): {key}: {exc}") from None
            if converted is not None:
                settings[key] = converted
        elif key == "no_icp":
            settings["icp"] = not _option("icp", value)
        elif value not in ("", None):
            known = [*PATH_FIELDS, *_OPTION_TYPES, "name", "no_icp"]
            raise InputError(f"row {row.index} ({row.name}): unknown field {key!r}{suggestion(key, known)}")
    for key in ("init", "expect"):
        if key in paths:
            settings[key] = paths.pop(key)
    if settings.get("threshold") is not None and "ransac" not in row.values and "ransac" not in defaults:
        settings["ransac"] = True
    if ("pairs" in paths) == ("source" in paths or "target" in paths):
        raise InputError(f"row {row.index} ({row.name}): give either pairs, or source and target")
    if "source" in paths and "target" not in paths:
        raise InputError(f"row {row.index} ({row.name}): source without target")
    settings.setdefault("exact_residuals", "residuals_out" in paths)  # only the residuals file shows far points
    return paths, AlignOptions(**settings)


def check_distinct_outputs(manifest: str, rows: list[Row], others: list[str | None]) -> None:
    """Refuse, before any row runs, two rows (or a row and the batch's own --results/--junit/--report) that
    name the same output file: the second would fail or replace the first's. Rows that cannot be read are
    left to fail on their own."""
    base = os.path.dirname(os.path.abspath(manifest))
    owners = {os.path.realpath(p): "the batch's own outputs" for p in others if p}
    for row in rows:
        try:
            paths, _ = row_options(row, base, {})
        except InputError:
            continue
        for key in OUTPUT_FIELDS:
            if key in paths and "\0" not in paths[key]:  # a NUL byte: the row fails on its own
                real = os.path.realpath(paths[key])
                if real in owners:
                    raise InputError(
                        f"{manifest}: line {row.line}: row {row.index} ({row.name}) names {paths[key]} as its {key}, "
                        f"as does {owners[real]}"
                    )
                owners[real] = f"row {row.index} ({row.name})"


def check_regular_inputs(row: Row, base: str) -> None:
    """Refuse a row whose input is a FIFO, a device or a socket before anything opens it: reading one
    blocks (a FIFO without a writer) or never ends, and would hold the whole batch."""
    import stat

    from ...io.files import special_kind

    for key, value in row.values.items():
        if key in PATH_FIELDS and key not in OUTPUT_FIELDS and isinstance(value, str) and value.strip():
            text = os.path.expanduser(value.strip())
            path = text if os.path.isabs(text) else os.path.join(base, text)
            try:
                mode = os.stat(path).st_mode
            except (OSError, ValueError):
                continue  # missing or unnamable: the reader says so
            kind = None if stat.S_ISDIR(mode) else special_kind(mode)
            if kind is not None:
                raise InputError(f"{key} {path}: not a regular file ({kind})")


def exit_code(exc: BaseException) -> int:
    if isinstance(exc, (DegenerateError, NoConsensusError, NotConvergedError)):
        return 1
    if isinstance(exc, (PointAlignError, MemoryError)):  # out of memory: the machine's limit, not a bug
        return 2
    return 70


def run_row(
    row: Row, base: str, defaults: dict[str, Any], overwrite: bool = False, skip_existing: bool = False
) -> dict[str, Any]:
    """Run one row; a record {row, name, status, exit_code, result} whatever happens."""
    from ...io.clouds.formats import cloud_bytes
    from ...io.transforms import matrix_bytes
    from ...io.writers.atomic import check_outputs, write_outputs
    from ...io.writers.residuals import per_point_csv
    from ..align import align
    from ..result import error_document

    record: dict[str, Any] = {"row": row.index, "name": row.name}
    try:
        from ..trajectories.batch_rows import is_trajectory_row, run_trajectory_row

        check_regular_inputs(row, base)
        if is_trajectory_row(row.values, base):  # an estimate and its ground truth (TUM, KITTI, EuRoC)
            return {**record, **run_trajectory_row(row.values, base, defaults, overwrite, skip_existing)}
        paths, options = row_options(row, base, defaults)
        outputs = [paths[k] for k in OUTPUT_FIELDS if k in paths]
        if skip_existing and outputs and all(os.path.exists(p) for p in outputs):
            document = {"schema": "pointalign.result/1", "status": "skipped", "outputs": outputs}
            return {**record, "status": "skipped", "exit_code": 0, "result": document}
        inputs = [paths.get(k) for k in ("source", "target", "pairs")] + [options.refinement.init, options.gates.expect]
        check_outputs(outputs, overwrite, make_folders=True, inputs=inputs)
        if "pairs" in paths:
            result = align(paths["pairs"], None, options)
        else:
            result = align(paths["source"], paths["target"], options)
        document = result.to_dict()
        payloads: dict[str, bytes] = {}
        if "transform_out" in paths:
            payloads[paths["transform_out"]] = matrix_bytes(paths["transform_out"], result.transform.matrix, document)
        if "residuals_out" in paths:
            payloads[paths["residuals_out"]] = per_point_csv(result.residuals, result.inlier_mask, result.ids)
        if "output" in paths:
            cloud = result.source_cloud
            if cloud is None:
                raise InputError(f"row {row.index} ({row.name}): output needs source and target clouds")
            from ..clouds.moving import move_cloud
            from ..out_of_core.write import moved_stream, stream_of

            stream = stream_of(cloud)  # read out of core: moved and written chunk by chunk
            if stream is not None:
                chunk = options.streaming.chunk_points
                payloads[paths["output"]] = moved_stream(stream, result.transform, paths["output"], "auto", chunk)  # type: ignore[assignment]
            else:
                moved = move_cloud(cloud, result.transform, paths["output"]).cloud  # float64 if float32 cannot hold it
                payloads[paths["output"]] = cloud_bytes(paths["output"], moved)
        write_outputs(payloads, overwrite)
        status = result.status
        failed_gate = not all(g.passed for g in result.gates)
        return {**record, "status": status, "exit_code": 3 if failed_gate else 0, "result": document}
    except Exception as exc:  # one bad row never stops the others: every failure is a record
        if isinstance(exc, MemoryError):
            exc = InputError(NOT_ENOUGH_MEMORY)
        kind = getattr(exc, "kind", "internal")
        message = one_line(str(exc))
        document = error_document(kind, message)
        if not isinstance(exc, PointAlignError):  # a bug: one line to read, the traceback kept beside it
            document["error"]["message"] = f"internal error ({type(exc).__name__}: {message}); please report it"
            document["error"]["traceback"] = traceback.format_exc()
        return {**record, "status": "error", "exit_code": exit_code(exc), "result": document}
