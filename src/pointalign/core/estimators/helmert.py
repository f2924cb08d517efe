"""The seven Helmert parameters of a 3-D similarity, in PROJ's two conventions.

PROJ's ``+proj=helmert`` maps ``X' = T + (1 + s 1e-6) R X`` with, under ``+exact``,
``R = Rx(rx) Ry(ry) Rz(rz)`` for ``+convention=position_vector`` and its transpose for
``coordinate_frame`` (EPSG Guidance Note 7-2, section 4.3.3, methods 1033/1032 and 1031/1053; the
exact form is PROJ's helmert.cpp ``build_rot_matrix``, checked against pyproj in the tests). The
angles here are those of the exact matrix, so PROJ with ``+exact`` reproduces the fit to rounding; for
small angles they are the familiar small-angle parameters, and position vector and coordinate frame
differ (to first order) by the sign of the rotations.

Standard deviations come from the covariance of (omega, t, s) of core.estimators.uncertainty: the Jacobian of the
angles with respect to the small-angle vector omega (``R' = exp([omega]x) R``) is taken by central
differences, which at these angles is exact to ~1e-10 relative.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry.transform import FloatArray, Transform

CONVENTIONS = ("position_vector", "coordinate_frame")
ARCSEC = math.pi / (180.0 * 3600.0)  # radians per arc-second
NAMES = ("x", "y", "z", "rx", "ry", "rz", "s")


def _angles_xyz(r: FloatArray) -> FloatArray:
    """(a, b, c) with ``r = Rx(a) Ry(b) Rz(c)``: r[0,2] = sin b, r[0,:2] = cos b (cos c, -sin c),
    r[1:,2] = cos b (-sin a, cos a)."""
    b = math.atan2(r[0, 2], math.hypot(r[0, 0], r[0, 1]))
    c = math.atan2(-r[0, 1], r[0, 0])
    a = math.atan2(-r[1, 2], r[2, 2])
    return np.array([a, b, c])


def rotation_angles(rotation: FloatArray, convention: str) -> FloatArray:
    """PROJ's exact (rx, ry, rz) in radians for a point rotation ``rotation`` (source to target)."""
    if convention not in CONVENTIONS:
        raise ValueError(f"unknown Helmert convention {convention!r}: expected one of {', '.join(CONVENTIONS)}")
    return _angles_xyz(rotation if convention == "position_vector" else rotation.T)


def _exp(omega: FloatArray) -> FloatArray:
    angle = float(np.linalg.norm(omega))
    if angle == 0.0:
        return np.eye(3)
    k = omega / angle
    skew = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * skew + (1 - math.cos(angle)) * (skew @ skew)


def parameters(transform: Transform, convention: str) -> dict[str, float]:
    """x, y, z (data units), rx, ry, rz (arc-seconds), s (ppm) of a 3-D transform."""
    if transform.dimension != 3:
        raise ValueError("Helmert parameters need a 3-D transform")
    angles = rotation_angles(transform.rotation, convention) / ARCSEC
    t = transform.translation
    values = [float(t[0]), float(t[1]), float(t[2]), *(float(a) for a in angles), (transform.scale - 1.0) * 1e6]
    return dict(zip(NAMES, values, strict=True))


def jacobian(transform: Transform, convention: str, parameter_names: tuple[str, ...]) -> FloatArray:
    """(7, u): derivatives of (x, y, z [units], rx, ry, rz [arcsec], s [ppm]) with respect to the
    fit's parameters (omega [rad], t, s) named as in core.estimators.uncertainty."""
    jac = np.zeros((7, len(parameter_names)))
    index = {name: j for j, name in enumerate(parameter_names)}
    for k, axis in enumerate("xyz"):
        if f"t{axis}" in index:
            jac[k, index[f"t{axis}"]] = 1.0
    if "s" in index:
        jac[6, index["s"]] = 1e6
    step = 1e-7
    for k, axis in enumerate("xyz"):
        name = f"r{axis}"
        if name not in index:
            continue
        e = np.zeros(3)
        e[k] = step
        plus = rotation_angles(_exp(e) @ transform.rotation, convention)
        minus = rotation_angles(_exp(-e) @ transform.rotation, convention)
        jac[3:6, index[name]] = (plus - minus) / (2 * step) / ARCSEC
    return jac


def parameter_std(
    transform: Transform, convention: str, covariance: FloatArray, parameter_names: tuple[str, ...]
) -> dict[str, float | None]:
    """Standard deviations of the seven parameters (None for those the model holds fixed, such as s of a
    rigid fit)."""
    jac = jacobian(transform, convention, parameter_names)
    std = np.sqrt(np.clip(np.diag(jac @ covariance @ jac.T), 0.0, None))
    free = np.any(jac != 0.0, axis=1)
    return {name: (float(v) if f else None) for name, v, f in zip(NAMES, std, free, strict=True)}
