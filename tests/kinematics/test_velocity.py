"""J⁻¹, joint velocities and accelerations against finite differences of the IK."""

import numpy as np

from orthopost.kinematics import (inverse, inverse_jacobian, joint_acceleration, joint_velocity,
                                  leg_directions, parallel_measure, path_derivatives,
                                  serial_measure)

from ._oracles import L, ik
from .test_position import around_workspace


def legs_at(p):
    rho, _ = inverse(p, L)
    return leg_directions(p, rho, L)


def test_inverse_jacobian_equals_central_differences_of_the_ik():
    p = around_workspace(2000, 10)
    jinv = inverse_jacobian(legs_at(p))
    h = 1e-4  # mm: truncation ~h² rho''' ~ 1e-10, rounding ~1e-16 * 300 / h ~ 1e-10
    fd = np.empty_like(jinv)
    for j in range(3):
        step = np.zeros(3)
        step[j] = h
        fd[:, :, j] = (ik(p + step) - ik(p - step)) / (2 * h)
    np.testing.assert_allclose(jinv, fd, rtol=0, atol=1e-8)


def test_jacobian_is_identity_at_the_isotropic_point():
    N = legs_at(np.zeros((1, 3)))
    np.testing.assert_array_equal(inverse_jacobian(N)[0], np.eye(3))
    np.testing.assert_array_equal(serial_measure(N), [[1.0, 1.0, 1.0]])
    np.testing.assert_array_equal(parallel_measure(N), [1.0])


def test_leg_vectors_are_unit_and_the_measures_are_their_geometry():
    p = around_workspace(1000, 11)
    N = legs_at(p)
    np.testing.assert_allclose(np.linalg.norm(N, axis=2), 1.0, atol=1e-14)
    np.testing.assert_allclose(parallel_measure(N), np.linalg.det(N), atol=1e-13)
    # n_x . e_x = sqrt(L² - y² - z²) / L
    np.testing.assert_allclose(serial_measure(N)[:, 0],
                               np.sqrt(L**2 - p[:, 1] ** 2 - p[:, 2] ** 2) / L, rtol=1e-13)


def test_measures_vanish_at_the_singularities():
    # serial: leg x perpendicular to e_x (y² + z² = L²)
    N = legs_at(np.array([[0.0, L * 0.6, L * 0.8]]))
    assert abs(serial_measure(N)[0, 0]) < 1e-7
    # parallel: the platform in the plane through the three carriages; from
    # the isotropic pose along the diagonal that is p = t(1,1,1) with
    # rho = t + sqrt(L² - 2t²) and 3t = rho, i.e. t = L / sqrt(6)
    t = L / np.sqrt(6)
    N = legs_at(np.array([[t, t, t]]))
    assert abs(parallel_measure(N)[0]) < 1e-12


def helix(t):
    """A curved, accelerating test path (mm, s) and its analytic derivatives."""
    r, w, vz = 40.0, 1.5 + 0.5 * t, 25.0
    th = 1.5 * t + 0.25 * t**2  # w = dth/dt
    c, s = np.cos(th), np.sin(th)
    p = np.stack([-20 + r * c, -30 + r * s, -60 + vz * t + 5 * t**2], axis=1)
    v = np.stack([-r * s * w, r * c * w, vz + 10 * t], axis=1)
    a = np.stack([-r * c * w**2 - r * s * 0.5, -r * s * w**2 + r * c * 0.5,
                  np.full_like(t, 10.0)], axis=1)
    return p, v, a


def test_joint_velocity_and_acceleration_match_differences_in_time():
    t = np.linspace(0.0, 3.0, 301)
    h = 1e-4  # s
    p, v, a = helix(t)
    N = legs_at(p)
    rd = joint_velocity(N, v)
    rdd = joint_acceleration(N, v, a, L)
    r_plus, r0, r_minus = ik(helix(t + h)[0]), ik(p), ik(helix(t - h)[0])
    fd1 = (r_plus - r_minus) / (2 * h)
    fd2 = (r_plus - 2 * r0 + r_minus) / h**2
    np.testing.assert_allclose(rd, fd1, rtol=0, atol=1e-5 * np.abs(fd1).max())
    np.testing.assert_allclose(rdd, fd2, rtol=0, atol=1e-4 * np.abs(fd2).max())
    # the given rho_dot path gives the same result
    np.testing.assert_allclose(joint_acceleration(N, v, a, L, rho_dot=rd), rdd, rtol=1e-14)


def test_path_derivatives_match_differences_along_arc_length():
    # a circle of radius R in a tilted plane, parametrized by arc length s
    R = 50.0
    u = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    w = np.array([0.0, 0.6, 0.8]) - np.dot([0.0, 0.6, 0.8], u) * u
    w /= np.linalg.norm(w)
    c0 = np.array([-30.0, -20.0, -25.0])

    def point(s):
        th = s / R
        return c0 + R * (np.cos(th)[:, None] * u + np.sin(th)[:, None] * w)

    s = np.linspace(0, 2 * np.pi * R, 400)
    th = s / R
    tangent = -np.sin(th)[:, None] * u + np.cos(th)[:, None] * w
    curvature = -(np.cos(th)[:, None] * u + np.sin(th)[:, None] * w) / R
    d1, d2 = path_derivatives(legs_at(point(s)), tangent, curvature, L)
    h = 1e-3
    rp, r0, rm = ik(point(s + h)), ik(point(s)), ik(point(s - h))
    np.testing.assert_allclose(d1, (rp - rm) / (2 * h), rtol=0, atol=1e-7)
    np.testing.assert_allclose(d2, (rp - 2 * r0 + rm) / h**2, rtol=0, atol=1e-5)
