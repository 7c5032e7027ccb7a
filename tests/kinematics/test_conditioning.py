"""Transmission factors: the closed form against numpy's SVD, and the workspace they define."""

import itertools

import numpy as np
import pytest

from orthopost.kinematics import (inverse, leg_directions, sym3_eigvalsh, transmission_factors)
from orthopost.machine import default_machine

from . import _eig_reference as numpy_eig
from ._oracles import L, ik, psi_svd
from .test_position import around_workspace

M = default_machine()
RNG = np.random.default_rng(20)


def psi_kappa(p):
    rho, _ = inverse(p, L)
    return transmission_factors(leg_directions(p, rho, L))


def check_against_svd(p, rtol):
    psi, kappa = psi_kappa(p)
    ref = psi_svd(p)
    np.testing.assert_allclose(psi, ref, rtol=rtol, atol=0)
    np.testing.assert_allclose(kappa, ref[:, 2] / ref[:, 0], rtol=rtol, atol=0)


def test_closed_form_psi_equals_svd_in_and_around_the_workspace():
    check_against_svd(around_workspace(50000, 21), 1e-12)


@pytest.mark.parametrize("scale", [0.0, 1e-12, 1e-9, 1e-6, 1e-3])
def test_closed_form_psi_equals_svd_near_the_isotropic_point(scale):
    check_against_svd(RNG.normal(size=(5000, 3)) * scale, 1e-12)


@pytest.mark.parametrize("scale", [0.0, 1e-8, 1e-5, 1e-2])
def test_closed_form_psi_equals_svd_near_the_diagonal(scale):
    # on the diagonal x = y = z two transmission factors are equal (symmetry):
    # the case where the plain trigonometric formula loses half the digits
    t = RNG.uniform(-130, 75, 5000)
    p = t[:, None] + RNG.normal(size=(5000, 3)) * scale
    check_against_svd(p, 1e-12)


def test_psi_is_one_at_the_isotropic_point():
    psi, kappa = psi_kappa(np.zeros((1, 3)))
    np.testing.assert_array_equal(psi, [[1.0, 1.0, 1.0]])
    np.testing.assert_array_equal(kappa, [1.0])


def test_symmetric_eigenvalues_match_numpy_including_repeated_ones():
    n = 20000
    q, _ = np.linalg.qr(RNG.normal(size=(n, 3, 3)))
    lam = RNG.normal(size=(n, 3)) * 10 ** RNG.uniform(-3, 3, size=(n, 1))
    lam[:4000, 1] = lam[:4000, 0]  # double
    lam[4000:8000, 1] = lam[4000:8000, 0] * (1 + 1e-9)  # nearly double
    lam[8000:10000] = lam[8000:10000, :1]  # triple (up to the rotation's rounding)
    a = np.einsum("nij,nj,nkj->nik", q, lam, q)
    got = np.stack(sym3_eigvalsh(a[:, 0, 0], a[:, 1, 1], a[:, 2, 2],
                                 a[:, 0, 1], a[:, 0, 2], a[:, 1, 2]), axis=1)
    ref = np.linalg.eigvalsh(a)
    scale = np.abs(a).max(axis=(1, 2))
    assert np.all(np.abs(got - ref).max(axis=1) <= 1e-14 * scale)
    # exact multiples of the identity
    assert [float(x) for x in sym3_eigvalsh(2.0, 2.0, 2.0, 0.0, 0.0, 0.0)] == [2.0, 2.0, 2.0]


def grid(lo, hi, k):
    axes = [np.linspace(lo[i], hi[i], k) for i in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


#: The machine file gives the cube's corners to 3 decimals, rounded outward
#: (73.068 vs L*sqrt(2)/6 = 73.06770, -126.557 vs -L/sqrt(6) = -126.55697), so
#: at its corners psi overshoots its bounds by up to 5e-6 relative.
BOX_ROUNDING = 1e-5


def test_psi_and_kappa_stay_within_bounds_over_the_prescribed_cube():
    lo, hi = M.prescribed_box
    p = grid(lo, hi, 21)  # 9261 points: faces, edges and corners included
    psi, kappa = psi_kappa(p)
    assert psi.min() >= M.limits.psi_min * (1 - BOX_ROUNDING)
    assert psi.max() <= M.limits.psi_max * (1 + BOX_ROUNDING)
    assert kappa.max() <= M.limits.kappa_max * (1 + 2 * BOX_ROUNDING)
    # and the bounds are reached (the cube is not smaller than it could be)
    assert psi.min() < M.limits.psi_min * (1 + BOX_ROUNDING)
    assert psi.max() > M.limits.psi_max * (1 - BOX_ROUNDING)


def test_psi_leaves_its_bounds_just_beyond_the_active_corners():
    lo, hi = M.prescribed_box
    centre = 0.5 * (lo + hi)
    corners = np.array(list(itertools.product(*zip(lo, hi))))
    pushed = centre + (corners - centre) * 1.01
    psi = psi_svd(pushed)
    kappa = psi[:, 2] / psi[:, 0]
    out = ((psi[:, 0] < M.limits.psi_min) | (psi[:, 2] > M.limits.psi_max)
           | (kappa > M.limits.kappa_max))
    # the bounds are active at the two corners on the diagonal x = y = z; the
    # six mixed corners stay inside (there the cube is limited by the others)
    diagonal = np.all(corners == lo, axis=1) | np.all(corners == hi, axis=1)
    assert list(out) == list(diagonal)
    # the closed form says the same
    psi_c, kappa_c = psi_kappa(pushed)
    out_c = ((psi_c[:, 0] < M.limits.psi_min) | (psi_c[:, 2] > M.limits.psi_max)
             | (kappa_c > M.limits.kappa_max))
    assert list(out_c) == list(out)


def bisect(f, a, b, iters=80):
    """Root of a sign change of f on [a, b]."""
    fa = f(a)
    for _ in range(iters):
        m = 0.5 * (a + b)
        if (f(m) > 0) == (fa > 0):
            a, fa = m, f(m)
        else:
            b = m
    return 0.5 * (a + b)


def test_cube_side_and_stroke_follow_from_the_psi_bounds():
    # Along the diagonal p = t(1, 1, 1), from the isotropic point outward,
    # find where the first transmission factor reaches 0.5 or 2 (SVD oracle).
    def margin(t):
        psi = psi_svd(np.array([[t, t, t]]))[0]
        return min(psi[0] - 0.5, 2.0 - psi[2])

    t_hi = bisect(margin, 0.0, 120.0)
    t_lo = bisect(margin, 0.0, -150.0)
    side = t_hi - t_lo
    assert side == pytest.approx(199.6, abs=0.05)
    # the cube [t_lo, t_hi]³ then needs, over its points (IK oracle on a grid):
    p = grid([t_lo] * 3, [t_hi] * 3, 41)
    rho = ik(p)
    stroke = rho.max() - rho.min()
    assert stroke == pytest.approx(256.5, abs=0.05)
    # the default machine's cube and strokes are these (to their 3 decimals)
    np.testing.assert_allclose(M.prescribed_box, [[t_lo] * 3, [t_hi] * 3], atol=1e-3)
    lo, hi = M.stroke
    assert np.all(lo <= rho.min() + 1e-9) and np.all(hi >= rho.max() - 1e-9)
    assert np.all(hi - lo == pytest.approx(stroke, abs=0.05))


def test_compiled_transmission_factors_equal_the_numpy_formulation():
    # transmission_factors runs compiled kernels; _eig_reference.transmission_soa is the
    # numpy closed form they replaced: the same bits on legs of the Orthoglide and on any
    # 3x3 matrices
    from orthopost.kinematics.orthoglide import _det_soa, _diag_soa, _soa

    rng = np.random.default_rng(21)
    p = rng.uniform(-300, 300, size=(20000, 3))
    rho, _ = inverse(p, 310.0)
    for N in (leg_directions(p, rho, 310.0), rng.normal(size=(20000, 3, 3))):
        psi, kappa = transmission_factors(N)
        Ns = _soa(N)
        ref_psi, ref_kappa = numpy_eig.transmission_soa(Ns, _diag_soa(Ns), _det_soa(Ns))
        np.testing.assert_array_equal(psi, ref_psi.T)
        np.testing.assert_array_equal(kappa, ref_kappa)
        assert np.isfinite(kappa).sum() > 1000


@pytest.mark.parametrize("with_det", [False, True], ids=["no-det", "det"])
def test_compiled_eigenvalues_equal_the_numpy_formulation(with_det):
    # sym3_eigvalsh runs compiled kernels: the same bits as the numpy passes they replaced,
    # on distinct, double, nearly double, triple and exactly isotropic spectra, NaN entries
    # and zero matrices (both deflation branches, r > 0 and r < 0, and the fallback)
    rng = np.random.default_rng(22)
    n = 30000
    q, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    lam = rng.normal(size=(n, 3)) * 10 ** rng.uniform(-3, 3, size=(n, 1))
    lam[:5000, 1] = lam[:5000, 0]
    lam[5000:10000, 1] = lam[5000:10000, 2] * (1 + 1e-9)
    lam[10000:12000] = lam[10000:12000, :1]
    a = np.einsum("nij,nj,nkj->nik", q, lam, q)
    a[12000:12100] = 0.0
    a[12100:12200] = np.eye(3) * 2.5
    a[12200:12300, 0, 1] = a[12200:12300, 1, 0] = np.nan
    args = (a[:, 0, 0], a[:, 1, 1], a[:, 2, 2], a[:, 0, 1], a[:, 0, 2], a[:, 1, 2])
    det = np.prod(lam, axis=1) if with_det else None
    got = sym3_eigvalsh(*args, det=det)
    ref = numpy_eig.sym3_eigvalsh(*args, det=det)
    for g, w in zip(got, ref):
        np.testing.assert_array_equal(g, w)
    # the sample reaches the deflation on both sides: r = det((A - qI)/p)/2 near +1 and -1
    with np.errstate(invalid="ignore", divide="ignore"):
        B = a - np.trace(a, axis1=1, axis2=2)[:, None, None] / 3 * np.eye(3)
        pp = np.sqrt(np.einsum("nij,nij->n", B, B) / 6)
        r = np.linalg.det(np.nan_to_num(B / pp[:, None, None])) / 2
    assert (r > 0.99).sum() > 1000 and (r < -0.99).sum() > 1000
    assert np.isnan(got[0]).sum() >= 100 and np.isfinite(got[2]).sum() > 29000
