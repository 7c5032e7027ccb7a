"""The checks' compiled screens (orthopost/checks/_kernels.py) against the numpy expressions
they replaced, written out here: per-axis worst (np.fmax, NaN ignored, -inf if all NaN) and
the flags, on random samples with NaN rows (unreachable), NaN entries and exact ties."""

import numpy as np
import pytest

from orthopost.checks import _kernels as K

RNG = np.random.default_rng(11)
N = 5000


def per_axis(b):
    with np.errstate(invalid="ignore"):
        w = np.fmax(np.fmax(b[:, 0], b[:, 1]), b[:, 2])
    w[np.isnan(w)] = -np.inf
    return w


def transposed(a):
    """(n, 3) as the stage stores it: a transposed view of (3, n) storage."""
    return np.ascontiguousarray(a.T).T


@pytest.fixture(scope="module")
def data():
    reachable = RNG.random(N) > 0.1
    def vec(lo, hi):
        a = RNG.uniform(lo, hi, size=(N, 3))
        a[~reachable] = np.nan
        a[RNG.random((N, 3)) < 0.01] = np.nan  # stray NaN entries
        return transposed(a)
    return reachable, vec


def test_reach_screen(data):
    reachable, vec = data
    L = 310.0
    radicand = vec(-2e4, 96100.0)
    rho, ne = vec(100.0, 400.0), vec(0.0, 1.0)
    det = RNG.uniform(-0.2, 1.0, N)
    lo, hi = np.array([126.55, 120.0, 130.0]), np.array([383.08, 390.0, 380.0])
    tol = 1e-9 * (hi - lo)
    out = [np.empty(N) for _ in range(3)]
    flags = np.empty((4, N), dtype=bool)
    K.reach_screen(radicand, rho, ne, det, reachable, L, lo, hi, tol, 0.3, 0.05, *out, flags)
    with np.errstate(invalid="ignore"):
        excess = per_axis(np.sqrt(np.maximum(L * L - radicand, 0.0)) - L)
        over = per_axis(np.maximum(rho - hi, lo - rho) - tol)
        lack = per_axis(0.3 - ne)
    np.testing.assert_array_equal(out[0], excess)
    np.testing.assert_array_equal(out[1], over)
    np.testing.assert_array_equal(out[2], lack)
    np.testing.assert_array_equal(flags[0], ~reachable)
    np.testing.assert_array_equal(flags[1], reachable & (over > 0))
    np.testing.assert_array_equal(flags[2], reachable & (lack > 0))
    np.testing.assert_array_equal(flags[3], reachable & (np.abs(det) < 0.05))
    assert all(f.any() and not f.all() for f in flags)


def test_conditioning_screen(data):
    reachable, vec = data
    psi, alpha = vec(0.3, 2.5), vec(-0.6, 0.6)
    kappa = RNG.uniform(1.0, 6.0, N)
    r = 1.0 + 1e-9
    bad, aw = np.empty(N), np.empty(N)
    flags = np.empty((3, N), dtype=bool)
    K.conditioning_screen(psi, kappa, alpha, reachable, 0.5, 2.0, r, 4.0 * r, 0.42 * r, bad, aw,
                          flags)
    with np.errstate(invalid="ignore", divide="ignore"):
        want = np.fmax(0.5 / psi[:, 0], psi[:, 2] / 2.0)
    np.testing.assert_array_equal(bad, want)
    np.testing.assert_array_equal(aw, per_axis(np.abs(alpha)))
    np.testing.assert_array_equal(flags[0], reachable & (want > r))
    np.testing.assert_array_equal(flags[1], reachable & (kappa > 4.0 * r))
    np.testing.assert_array_equal(flags[2], reachable & (per_axis(np.abs(alpha)) > 0.42 * r))
    assert all(f.any() and not f.all() for f in flags)


def test_utilisation_and_stress_screens(data):
    reachable, vec = data
    rate = vec(-1500.0, 1500.0)
    rate[::7] = rate[::7][:, [0, 0, 2]]  # ties between two actuators
    limit = np.array([1200.0, 1000.0, 1200.0])
    util = np.empty(N)
    flags = np.empty((1, N), dtype=bool)
    K.utilisation_screen(rate, limit, reachable, 1.0 + 1e-9, util, flags)
    want = per_axis(np.abs(rate) / limit)
    np.testing.assert_array_equal(util, want)
    np.testing.assert_array_equal(flags[0], reachable & (want > 1.0 + 1e-9))

    stress, margin = vec(0.0, 150.0), vec(0.2, 5.0)
    s, lack = np.empty(N), np.empty(N)
    flags = np.empty((2, N), dtype=bool)
    K.stress_screen(stress, margin, reachable, 100.0, 0.999, s, lack, flags)
    np.testing.assert_array_equal(s, per_axis(stress))
    np.testing.assert_array_equal(lack, per_axis(-margin))
    np.testing.assert_array_equal(flags[0], reachable & (per_axis(stress) > 100.0))
    np.testing.assert_array_equal(flags[1], reachable & (-per_axis(-margin) < 0.999))
    assert flags.any(axis=1).all()
