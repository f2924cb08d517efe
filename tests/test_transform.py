import math

import numpy as np
import pytest

from pointalign.core.geometry.transform import Transform, rotation_difference_deg
from tests.conftest import random_rotation


def test_matrix_layout_and_apply(rng):
    r = random_rotation(rng, 3)
    t = Transform(r, [1.0, 2.0, 3.0], 2.0)
    m = t.matrix
    assert m.shape == (4, 4)
    assert np.allclose(m[:3, :3], 2.0 * r) and np.allclose(m[:3, 3], [1, 2, 3]) and np.allclose(m[3], [0, 0, 0, 1])
    p = rng.normal(size=(5, 3))
    homogeneous = np.hstack([p, np.ones((5, 1))]) @ m.T
    assert np.allclose(t.apply(p), homogeneous[:, :3])


def test_inverse_compose_and_frozen(rng):
    a = Transform(random_rotation(rng, 3), rng.normal(size=3), 1.7)
    b = Transform(random_rotation(rng, 3), rng.normal(size=3), 0.4)
    p = rng.normal(size=(10, 3))
    assert np.allclose(a.inverse().apply(a.apply(p)), p)
    assert np.allclose(a.compose(b).apply(p), a.apply(b.apply(p)))
    assert np.allclose(a.compose(a.inverse()).matrix, np.eye(4))
    with pytest.raises(AttributeError):
        a.scale = 3.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        a.rotation[0, 0] = 5.0


def test_from_matrix_round_trip_and_refusals(rng):
    a = Transform(random_rotation(rng, 3), rng.normal(size=3), 2.5)
    b = Transform.from_matrix(a.matrix)
    assert np.allclose(a.matrix, b.matrix) and math.isclose(b.scale, 2.5)
    reflection = np.diag([1.0, -1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="reflection"):
        Transform.from_matrix(reflection)
    shear = np.eye(4)
    shear[0, 1] = 0.5
    with pytest.raises(ValueError, match="scaled rotation"):
        Transform.from_matrix(shear)


@pytest.mark.parametrize("angle", [0.0, 1e-7, 33.0, 90.0, 179.9999, 180.0])
def test_rotation_angle_and_axis_3d(angle):
    axis = np.array([0.6, 0.7, 0.39])
    axis /= np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    th = math.radians(angle)
    r = np.eye(3) + math.sin(th) * k + (1 - math.cos(th)) * k @ k
    t = Transform(r, np.zeros(3))
    assert t.rotation_angle_deg == pytest.approx(angle, abs=1e-6)
    if angle > 1e-3:
        found = t.rotation_axis
        assert found is not None
        assert abs(abs(float(found @ axis)) - 1.0) < 1e-6


def test_rotation_difference():
    a = Transform(np.eye(2), np.zeros(2))
    th = math.radians(30)
    b = Transform(np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]]), np.zeros(2))
    assert rotation_difference_deg(a, b) == pytest.approx(30.0)
    assert b.rotation_angle_deg == pytest.approx(30.0)
