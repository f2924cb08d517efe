"""Bytes of the files ``align`` writes, built before anything is written."""

from __future__ import annotations

from ...errors import InputError
from ...pipeline.result import AlignResult


def residuals_csv(result: AlignResult) -> bytes:
    """``index,residual,inlier`` per pair or source point (0-based; ``id`` too when the pairs carry ids);
    for correspondence fits, the residual components, w and redundancy numbers after them."""
    if result.survey is not None:
        from ...io.writers.residuals import survey_csv
        from ...pipeline.pairs.survey import point_table

        return survey_csv(
            result.residuals, result.inlier_mask, result.ids, point_table(result.survey, result.inlier_mask)
        )
    from ...io.writers.residuals import per_point_csv  # here: only --residuals-out needs it

    return per_point_csv(result.residuals, result.inlier_mask, result.ids)


def warn_unwritten(path: str, names: list[str]) -> None:
    """One line on stderr when an output format cannot hold some of the cloud's attributes."""
    if names:
        import click

        from ...io.files import extension

        click.echo(
            f"pointalign: warning: {path}: {extension(path).upper()} cannot hold {', '.join(names)}: not written "
            "(.csv keeps every attribute; .ply and .pcd every numeric one)",
            err=True,
        )


def unwritten_source_attributes(path: str, result: AlignResult) -> list[str]:
    from ...io.clouds.formats import unwritten_attributes
    from ...pipeline.out_of_core.write import stream_of, streamed_unwritten

    stream = stream_of(result.source_cloud)
    if stream is not None:  # read in chunks: the file's attributes, not the kept points'
        return streamed_unwritten(path, stream)
    return unwritten_attributes(path, result.source_cloud) if result.source_cloud is not None else []


def moved_source_bytes(path: str, result: AlignResult, precision: str = "auto") -> bytes:
    """The source cloud moved into the target frame, in the format of ``path``."""
    return moved_source(path, result, precision)[0]


def moved_source(path: str, result: AlignResult, precision: str = "auto") -> tuple[bytes, tuple[str, ...]]:
    """The bytes of the moved source cloud and notes (coordinates widened to float64, a CRS made untrue)."""
    from ...io.clouds.formats import cloud_bytes
    from ...pipeline.clouds.moving import move_cloud

    cloud = result.source_cloud
    if cloud is None:
        raise InputError("-o/--output needs SOURCE TARGET clouds")
    from ...pipeline.out_of_core.write import moved_stream, stream_of

    stream = stream_of(cloud)
    if stream is not None:  # read in chunks: moved and written in chunks
        chunk = result.pairing_detail["out_of_core"]["chunk_points"]
        moved = moved_stream(stream, result.transform, path, precision, chunk)
        return moved, moved.notes  # type: ignore[return-value]
    moved = move_cloud(cloud, result.transform, path, precision)
    return cloud_bytes(path, moved.cloud), moved.notes


def note(message: str) -> None:
    """One line on stderr for something the user should know that is not a failure."""
    import click

    click.echo(f"pointalign: note: {message}", err=True)
