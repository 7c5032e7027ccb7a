"""Parallelogram angles and bar loads against hand calculations and brute force."""

import math

import numpy as np
import pytest

from orthopost.kinematics import (bar_loads, couple_force, euler_buckling_load, inverse,
                                  leg_directions, leg_forces, parallelogram_angles,
                                  worst_leg_force)
from orthopost.machine import default_machine

from ._oracles import L, legs
from .test_position import around_workspace

M = default_machine()


def test_seed_example_103_N_and_0_7_MPa():
    # seed paper §4: C = 10 N·m, d = 100 mm, alpha = 14° -> 103 N; S = 144 mm² -> 0.7 MPa
    bars, d = M.bars, M.geometry.parallelogram_spacing
    assert (bars.design_torque, d, bars.section_area) == (10000.0, 100.0, 144.0)
    f_b = couple_force(math.radians(14.0), bars.design_torque, d)
    assert f_b == pytest.approx(10000.0 / (100.0 * math.cos(math.radians(14.0))))
    assert round(float(f_b)) == 103
    assert round(float(f_b) / bars.section_area, 1) == 0.7


def test_euler_load_of_the_default_bar():
    # 12 x 12 mm aluminium bar, 310 mm, pin-ended: pi² · 70000 MPa · 1728 mm⁴ / 310²
    expected = math.pi**2 * 70000.0 * 12.0**4 / 12.0 / 310.0**2
    assert euler_buckling_load(M.bars.youngs_modulus, M.bars.second_moment, L) == pytest.approx(
        expected, rel=1e-12)
    assert expected == pytest.approx(12423, abs=1)


def test_leg_forces_balance_the_tool_force():
    p = around_workspace(500, 30)
    N = legs(p)
    f = np.random.default_rng(31).normal(size=(500, 3)) * 100
    F = leg_forces(N, f)
    np.testing.assert_allclose((F[:, :, None] * N).sum(axis=1), f, atol=1e-9)


def test_worst_leg_force_is_the_maximum_over_force_directions():
    p = around_workspace(200, 32)
    N = legs(p)
    worst = worst_leg_force(N, 200.0)
    # brute force: 20000 directions on the sphere, plus the oracle's maximizer
    rng = np.random.default_rng(33)
    dirs = rng.normal(size=(20000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    ninv = np.linalg.inv(N)  # F = N⁻ᵀ f
    brute = np.abs(np.einsum("nji,kj->nki", ninv, 200.0 * dirs)).max(axis=1)
    assert np.all(brute <= worst * (1 + 1e-12))
    assert np.all(brute >= worst * (1 - 1e-3))
    np.testing.assert_allclose(worst, 200.0 * np.linalg.norm(ninv, axis=1), rtol=1e-12)


def test_bar_loads_at_the_isotropic_point_by_hand():
    # N = I: the tool force goes entirely into one leg, F = |f| = 200 N, half per
    # bar; the couple is C / d = 100 N (alpha = 0)
    N = legs(np.zeros((1, 3)))
    alpha = parallelogram_angles(N, M.revolute_axes)
    np.testing.assert_array_equal(alpha, [[0.0, 0.0, 0.0]])
    force, stress, margin = bar_loads(N, alpha, M)
    np.testing.assert_allclose(force, [[200.0] * 3], rtol=1e-14)
    np.testing.assert_allclose(stress, [[200.0 / 144.0] * 3], rtol=1e-14)
    np.testing.assert_allclose(margin, [[math.pi**2 * 70000 * 1728 / 310**2 / 200.0] * 3],
                               rtol=1e-12)


def test_bar_loads_compose_the_leg_share_and_the_couple():
    p = around_workspace(300, 34)
    N = legs(p)
    alpha = parallelogram_angles(N, M.revolute_axes)
    force, stress, margin = bar_loads(N, alpha, M)
    share = 0.5 * 200.0 * np.linalg.norm(np.linalg.inv(N), axis=1)
    couple = 10000.0 / (100.0 * np.cos(alpha))
    np.testing.assert_allclose(force, share + couple, rtol=1e-12)
    np.testing.assert_allclose(stress, force / 144.0, rtol=1e-14)


def test_parallelogram_angle_near_and_far_corner():
    # alpha_i = asin(n_i . u_i) with u_x = e_y, u_y = e_z, u_z = e_x: for leg x
    # n_x . e_y = -y / L, so |alpha| depends on one coordinate only.  Near
    # corner: (+73.07)³ in K, the corner toward the carriages (largest rho_i
    # reach, +e_i side); far corner: (-126.56)³, away from them.
    lo, hi = M.prescribed_box
    rho, _ = inverse(np.array([hi, lo]), L)
    N = leg_directions(np.array([hi, lo]), rho, L)
    alpha = np.degrees(parallelogram_angles(N, M.revolute_axes))
    near = math.degrees(math.asin(hi[0] / L))
    far = math.degrees(math.asin(-lo[0] / L))
    np.testing.assert_allclose(np.abs(alpha[0]), near, rtol=1e-12)
    np.testing.assert_allclose(np.abs(alpha[1]), far, rtol=1e-12)
    assert round(near, 1) == 13.6 and round(far, 1) == 24.1
    # the seed's 14° design limit holds at the near corner only
    assert np.all(np.abs(alpha[0]) < 14.0) and np.all(np.abs(alpha[1]) > 14.0)
    # the sign: moving the tool toward -e_y tilts leg x's parallelogram positively
    assert np.all(alpha[1] > 0) and np.all(alpha[0] < 0)
