"""The ``apply`` use case: move a cloud by a known transform, keeping everything it carries."""

from __future__ import annotations

from dataclasses import replace
from typing import NamedTuple

from ..errors import InputError
from ..io.clouds import cloud_bytes, read_cloud, unwritten_attributes
from ..io.transforms import read_transform_noted
from .moving import move_cloud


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
) -> Applied:
    """The bytes of ``output_path`` (the cloud of ``input_path`` moved by the transform, or its inverse),
    the names of the attributes that its format cannot hold, and notes for the user. ``covariance`` adds
    each moved point's standard deviations (sigma_x, sigma_y[, sigma_z], sigma) from a fitted result
    document."""
    transform, note = read_transform_noted(transform_path)
    if covariance and inverse:
        raise InputError("--covariance propagates the fit's uncertainty forwards (source to target): drop --inverse")
    if inverse:
        transform = transform.inverse()
    cloud = read_cloud(input_path, nan)
    if cloud.dimension != transform.dimension:
        raise InputError(
            f"{transform_path} is a {transform.dimension}-D transform but {input_path} holds {cloud.dimension}-D points"
        )
    moved = move_cloud(cloud, transform, output_path, precision)
    out = moved.cloud
    if covariance:
        from .survey import moved_point_sigmas

        sigmas = moved_point_sigmas(transform_path, out.points, cloud.points)
        out = replace(out, attributes={**out.attributes, **sigmas})
    notes = [n for n in (note, *moved.notes) if n]
    return Applied(cloud_bytes(output_path, out), unwritten_attributes(output_path, out), notes)
