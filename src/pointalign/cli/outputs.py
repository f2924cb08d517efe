"""Bytes of the files ``align`` writes, built before anything is written."""

from __future__ import annotations

from ..errors import InputError
from ..io.residuals import per_point_csv
from ..pipeline.result import AlignResult


def residuals_csv(result: AlignResult) -> bytes:
    """``index,residual,inlier`` per pair or source point (0-based; ``id`` too when the pairs carry ids);
    for correspondence fits, the residual components, w and redundancy numbers after them."""
    if result.survey is not None:
        from ..io.residuals import survey_csv
        from ..pipeline.survey import point_table

        return survey_csv(
            result.residuals, result.inlier_mask, result.ids, point_table(result.survey, result.inlier_mask)
        )
    return per_point_csv(result.residuals, result.inlier_mask, result.ids)


def warn_unwritten(path: str, names: list[str]) -> None:
    """One line on stderr when an output format cannot hold some of the cloud's attributes."""
    if names:
        import click

        from ..io.files import extension

        click.echo(
            f"pointalign: warning: {path}: {extension(path).upper()} cannot hold {', '.join(names)}: not written "
            "(.csv keeps every attribute; .ply and .pcd every numeric one)",
            err=True,
        )


def unwritten_source_attributes(path: str, result: AlignResult) -> list[str]:
    from ..io.clouds import unwritten_attributes

    return unwritten_attributes(path, result.source_cloud) if result.source_cloud is not None else []


def moved_source_bytes(path: str, result: AlignResult) -> bytes:
    """The source cloud moved into the target frame, in the format of ``path``."""
    from ..io.clouds import cloud_bytes

    cloud = result.source_cloud
    if cloud is None:
        raise InputError("-o/--output needs SOURCE TARGET clouds")
    moved = cloud.moved(result.transform.apply(cloud.points), result.transform.rotation)
    return cloud_bytes(path, moved)
