"""The ``apply`` use case: move a cloud by a known transform, keeping everything it carries."""

from __future__ import annotations

from dataclasses import replace
from typing import NamedTuple

from ..errors import InputError
from ..io.clouds.formats import cloud_bytes, read_cloud, unwritten_attributes
from ..io.transforms import read_transform_noted
from .clouds.moving import move_cloud


class Applied(NamedTuple):
    payload: bytes  # the bytes of the output file
    unwritten: list[str]  # attributes its format cannot hold
    notes: list[str]  # what the user should know: a projected rotation, coordinates widened to float64


def apply_transform(
    transform_path: str,
    input_path: str,
    output_path: str,
    inverse: bool = False,
    nan: str = "error",
    precision: str = "auto",
    covariance: bool = False,
    out_of_core: tuple[str, int | None, int] = ("auto", None, 1_000_000),
) -> Applied:
    """The bytes of ``output_path`` (the cloud of ``input_path`` moved by the transform, or its inverse),
    the names of the attributes that its format cannot hold, and notes for the user. ``covariance`` adds
    each moved point's standard deviations (sigma_x, sigma_y[, sigma_z], sigma) from a fitted result
    document. ``out_of_core`` is (mode, memory budget, points per chunk): pipeline.out_of_core.registration."""
    transform, note = read_transform_noted(transform_path)
    if covariance and inverse:
        raise InputError("--covariance propagates the fit's uncertainty forwards (source to target): drop --inverse")
    if inverse:
        transform = transform.inverse()
    streamed = _streamed(transform_path, transform, input_path, output_path, (nan, precision, covariance), out_of_core)
    if streamed is not None:
        return streamed._replace(notes=[n for n in (note, *streamed.notes) if n])
    cloud = read_cloud(input_path, nan)
    if cloud.dimension != transform.dimension:
        raise InputError(
            f"{transform_path} is a {transform.dimension}-D transform but {input_path} holds {cloud.dimension}-D points"
        )
    moved = move_cloud(cloud, transform, output_path, precision)
    out = moved.cloud
    if covariance:
        from .pairs.survey import moved_point_sigmas

        sigmas = moved_point_sigmas(transform_path, out.points, cloud.points)
        out = replace(out, attributes={**out.attributes, **sigmas})
    notes = [n for n in (note, *moved.notes) if n]
    return Applied(cloud_bytes(output_path, out), unwritten_attributes(output_path, out), notes)


def _streamed(transform_path, transform, input_path, output_path, settings, out_of_core):  # type: ignore[no-untyped-def]
    """The input moved and written chunk by chunk when it is read out of core (its points times
    IN_MEMORY_BYTES_PER_POINT beyond the budget, or ``always``), else None."""
    from ..io.clouds.streaming.open_stream import open_stream, streamable
    from ..io.clouds.streaming.stream_types import NotStreamable
    from .out_of_core.registration import DEFAULT_MEMORY_BUDGET, IN_MEMORY_BYTES_PER_POINT, OUT_OF_CORE_MODES
    from .out_of_core.write import moved_stream, streamed_unwritten

    mode, budget, chunk = out_of_core
    nan, precision, covariance = settings
    if mode not in OUT_OF_CORE_MODES:
        raise InputError(f"--out-of-core must be one of {', '.join(OUT_OF_CORE_MODES)}, got {mode!r}")
    if mode == "never" or (mode == "auto" and not streamable(input_path)):
        return None
    try:
        stream = open_stream(input_path, nan)
    except NotStreamable:
        if mode == "always":
            raise
        return None
    if mode == "auto" and stream.count * IN_MEMORY_BYTES_PER_POINT <= (budget or DEFAULT_MEMORY_BUDGET):
        return None
    if covariance:
        raise InputError(f"{input_path}: --covariance needs the whole cloud in memory (--out-of-core never)")
    if transform.dimension != 3:
        raise InputError(f"{transform_path} is a {transform.dimension}-D transform but {input_path} holds 3-D points")
    moved = moved_stream(stream, transform, output_path, precision, chunk)
    return Applied(moved, streamed_unwritten(output_path, stream), list(moved.notes))  # type: ignore[arg-type]
