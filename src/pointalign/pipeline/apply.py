"""The ``apply`` use case: move a cloud by a known transform, keeping everything it carries."""

from __future__ import annotations

from dataclasses import replace

from ..errors import InputError
from ..io.clouds import cloud_bytes, read_cloud, unwritten_attributes
from ..io.transforms import read_transform


def apply_transform(
    transform_path: str,
    input_path: str,
    output_path: str,
    inverse: bool = False,
    nan: str = "error",
    covariance: bool = False,
) -> tuple[bytes, list[str]]:
    """The bytes of ``output_path`` (the cloud of ``input_path`` moved by the transform, or its inverse),
    and the names of the attributes that its format cannot hold. ``covariance`` adds each moved point's
    standard deviations (sigma_x, sigma_y[, sigma_z], sigma) from a fitted result document."""
    transform = read_transform(transform_path)
    if covariance and inverse:
        raise InputError("--covariance propagates the fit's uncertainty forwards (source to target): drop --inverse")
    if inverse:
        transform = transform.inverse()
    cloud = read_cloud(input_path, nan)
    if cloud.dimension != transform.dimension:
        raise InputError(
            f"{transform_path} is a {transform.dimension}-D transform but {input_path} holds {cloud.dimension}-D points"
        )
    moved = cloud.moved(transform.apply(cloud.points), transform.rotation)
    if covariance:
        from .survey import moved_point_sigmas

        moved = replace(
            moved, attributes={**moved.attributes, **moved_point_sigmas(transform_path, moved.points, cloud.points)}
        )
    return cloud_bytes(output_path, moved), unwritten_attributes(output_path, moved)
