"""Inverse and direct kinematics against the sphere geometry and each other."""

import numpy as np
import pytest

from orthopost.kinematics import direct, inverse
from orthopost.machine import default_machine

from ._oracles import L, ik

M = default_machine()


def around_workspace(n, seed, grow=0.2):
    """Random points in the prescribed cube grown by ``grow`` of its side on every face."""
    lo, hi = M.prescribed_box
    pad = grow * (hi - lo)
    return np.random.default_rng(seed).uniform(lo - pad, hi + pad, size=(n, 3))


def test_inverse_puts_every_carriage_on_its_sphere_ahead_of_the_tool():
    p = around_workspace(20000, 1)
    rho, rad = inverse(p, L)
    carriages = rho[:, :, None] * np.eye(3)[None]  # (n, leg, xyz)
    dist = np.linalg.norm(carriages - p[:, None, :], axis=2)
    np.testing.assert_allclose(dist, L, rtol=0, atol=1e-10)
    assert np.all(rho - p > 0)
    np.testing.assert_allclose(rho, ik(p), rtol=0, atol=1e-10)
    # the radicand, written out: L² minus the squares of the two other coordinates
    np.testing.assert_allclose(rad[:, 0], L**2 - p[:, 1] ** 2 - p[:, 2] ** 2, rtol=1e-13)


def test_inverse_at_the_isotropic_point_is_L():
    rho, rad = inverse(np.zeros((1, 3)), L)
    np.testing.assert_array_equal(rho, [[L, L, L]])
    np.testing.assert_array_equal(rad, [[L**2] * 3])


def test_inverse_is_nan_per_leg_outside_its_domain():
    # y² + z² > L² for leg x only
    p = np.array([[0.0, 250.0, 200.0]])
    rho, rad = inverse(p, L)
    assert rad[0, 0] < 0 and np.isnan(rho[0, 0])
    assert rad[0, 1] > 0 and rad[0, 2] > 0 and np.all(np.isfinite(rho[0, 1:]))


def test_direct_of_inverse_round_trips_within_1e_9_mm():
    p = around_workspace(200000, 2)
    rho, rad = inverse(p, L)
    assert np.all(rad > 0)
    q, ok = direct(rho, L)
    assert ok.all()
    assert np.abs(q - p).max() <= 1e-9


def test_inverse_of_direct_round_trips_over_the_strokes():
    lo, hi = M.stroke
    rho = np.random.default_rng(3).uniform(lo, hi, size=(100000, 3))
    p, ok = direct(rho, L)
    # every combination of strokes has a working-mode pose for this machine
    assert ok.all()
    back, _ = inverse(p, L)
    assert np.abs(back - rho).max() <= 1e-9


def test_direct_picks_the_origin_side_root_not_its_mirror():
    p = around_workspace(5000, 4)
    rho, _ = inverse(p, L)
    q, _ = direct(rho, L)
    # the platform lies on the origin side of the plane through the carriages
    assert np.all((q / rho).sum(axis=1) < 1)
    # the mirror image of q in that plane is the other intersection of the three spheres
    nrm = 1.0 / rho
    unit = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
    d = ((q * nrm).sum(axis=1) - 1) / np.linalg.norm(nrm, axis=1)  # signed distance
    mirror = q - 2 * d[:, None] * unit
    dist = np.linalg.norm(rho[:, :, None] * np.eye(3)[None] - mirror[:, None, :], axis=2)
    np.testing.assert_allclose(dist, L, atol=1e-8)
    assert np.all(np.linalg.norm(mirror - p, axis=1) > 1.0)


def test_direct_reports_no_pose_where_the_spheres_do_not_meet():
    # carriages so far out that the three spheres of radius L have no common point
    rho = np.array([[1000.0, 1000.0, 1000.0], [L, L, L], [-5.0, L, L]])
    p, ok = direct(rho, L)
    assert list(ok) == [False, True, False]
    assert np.all(np.isnan(p[0])) and np.all(np.isnan(p[2]))
    np.testing.assert_allclose(p[1], 0.0, atol=1e-12)


def test_direct_exists_exactly_where_the_quadratic_has_roots_and_then_round_trips():
    # joint coordinates far beyond any stroke, from nearly 0 to over 2 L
    rho = np.random.default_rng(6).uniform(1.0, 700.0, size=(200000, 3))
    p, ok = direct(rho, L)
    # the discriminant of B w² + w/2 + (A - L²), written out here
    B = (1 / (4 * rho**2)).sum(axis=1)
    A = (rho**2 / 4).sum(axis=1)
    disc = 0.25 - 4 * B * (A - L**2)
    assert 0.2 < ok.mean() < 0.8
    np.testing.assert_array_equal(ok, disc >= 0)
    assert np.all(np.isnan(p[~ok]))
    back, _ = inverse(p[ok], L)
    assert np.abs(back - rho[ok]).max() <= 1e-9


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((4, 2)), np.zeros((2, 3, 1))])
def test_shapes_are_validated(bad):
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        inverse(bad, L)
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        direct(bad, L)


def test_compiled_inverse_and_legs_equal_the_numpy_formulation():
    # inverse() and leg_directions() run compiled kernels; orthoglide._inverse_soa and
    # _legs_soa are the same formulas in numpy on component-first arrays: the same bits,
    # NaN legs included (points inside and outside the IK domain)
    from orthopost.kinematics import leg_directions
    from orthopost.kinematics.orthoglide import _inverse_soa, _legs_soa

    p = np.random.default_rng(8).uniform(-330, 330, size=(20000, 3))
    rho, rad = inverse(p, L)
    with np.errstate(invalid="ignore"):
        ref_rho, ref_rad, _ = _inverse_soa(np.ascontiguousarray(p.T), L)
    np.testing.assert_array_equal(rho, ref_rho.T)
    np.testing.assert_array_equal(rad, ref_rad.T)
    assert 0 < np.isnan(rho).any(axis=1).sum() < len(p)
    N = leg_directions(p, rho, L)
    ref = _legs_soa(np.ascontiguousarray(p.T), ref_rho - p.T, L)
    np.testing.assert_array_equal(N, np.moveaxis(ref, -1, 0))


def test_compiled_path_derivatives_equal_the_numpy_formulation():
    from orthopost.kinematics import leg_directions, path_derivatives
    from orthopost.kinematics.orthoglide import (_diag_soa, _joint_acceleration_soa,
                                                 _joint_velocity_soa, _soa)

    rng = np.random.default_rng(9)
    p = rng.uniform(-330, 330, size=(20000, 3))
    rho, _ = inverse(p, L)
    N = leg_directions(p, rho, L)
    t, c = rng.normal(size=p.shape), rng.normal(size=p.shape) * 1e-2
    d1, d2 = path_derivatives(N, t, c, L)
    Ns, T, C = _soa(N), _soa(t), _soa(c)
    ne = _diag_soa(Ns)
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = _joint_velocity_soa(Ns, T, ne)
        r2 = _joint_acceleration_soa(Ns, T, C, r1, ne, L)
    np.testing.assert_array_equal(d1, r1.T)
    np.testing.assert_array_equal(d2, r2.T)
    assert np.isnan(d1).any() and np.isfinite(d1).sum() > 10000  # NaN legs and real values
