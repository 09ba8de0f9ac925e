"""The vectorised ZYX Euler angles of fxt_offboard.base.rotations agree with the scalar ones."""

from __future__ import annotations

import math

import numpy as np

from fxt_offboard.base.rotations import euler_zyx_from_quat, euler_zyx_from_quat_array, quat_from_euler_zyx


def test_the_array_euler_angles_are_the_scalar_ones_row_by_row():
    # Given random unit quaternions, both signs, and the gimbal-lock poses (pitch +-90 deg, where
    # rounding can push R31 just past +-1)
    rng = np.random.default_rng(11)
    q = rng.normal(size=(400, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    lock = [quat_from_euler_zyx(0.3, s * math.pi / 2, -1.2) for s in (1.0, -1.0)]
    q = np.vstack([q, -q[:5], lock])
    # When converted row by row and all at once
    one = np.array([euler_zyx_from_quat(tuple(r)) for r in q.tolist()])
    many = euler_zyx_from_quat_array(q)
    # Then the two agree to the last bits, and the angles are in range
    assert many.shape == (len(q), 3)
    assert np.max(np.abs(many - one)) < 1e-12
    assert np.all(np.abs(many[:, 1]) <= math.pi / 2) and np.all(np.isfinite(many))
    # and the round trip through quat_from_euler_zyx gives the angles back
    rpy = np.array([0.4, -0.7, 2.5])
    assert np.allclose(euler_zyx_from_quat_array(np.array([quat_from_euler_zyx(*rpy)]))[0], rpy, atol=1e-12)


def test_a_non_finite_quaternion_gives_non_finite_angles():
    q = np.array([[1.0, 0.0, 0.0, 0.0], [math.nan] * 4])
    e = euler_zyx_from_quat_array(q)
    assert np.all(e[0] == 0.0) and np.all(np.isnan(e[1]))
