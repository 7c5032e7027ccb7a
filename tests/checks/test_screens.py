"""The checks' compiled screens (orthopost/checks/_kernels.py) against the numpy they replaced,
written out here: the per-axis worst (np.fmax, NaN ignored, -inf if all NaN), the flags, and
the runs of each flag as orthopost._runs.runs groups them (np.flatnonzero, a stable lexsort),
on random samples with NaN rows (unreachable), NaN entries, exact ties and short segments."""

import numpy as np
import pytest

from orthopost._runs import MAX_RUNS, runs
from orthopost.checks import _kernels as K
from orthopost.checks.base import screen_buffers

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
    # segments of 1 to 40 samples, so that runs end at segment boundaries too
    segment = np.repeat(np.arange(N), RNG.integers(1, 40, N))[:N].astype(np.int32)

    def vec(lo, hi):
        a = RNG.uniform(lo, hi, size=(N, 3))
        a[~reachable] = np.nan
        a[RNG.random((N, 3)) < 0.01] = np.nan  # stray NaN entries
        return transposed(a)
    return reachable, segment, vec


def assert_runs(got, q, mask, segment, badness):
    """Code ``q`` of a screen's (runs, values, count) against _runs.runs on the numpy mask."""
    runs_, values, count = got
    first, last, worst = runs(mask, segment, badness)
    assert count[q] == len(first)
    k = min(len(first), runs_.shape[2])
    np.testing.assert_array_equal(runs_[q, 0, :k], first[:k])
    np.testing.assert_array_equal(runs_[q, 1, :k], last[:k])
    np.testing.assert_array_equal(runs_[q, 2, :k], worst[:k])
    np.testing.assert_array_equal(values[q, :k], badness[worst[:k]])
    return len(first)


def test_reach_screen(data):
    reachable, segment, vec = data
    L = 310.0
    radicand = vec(-2e4, 96100.0)
    rho, ne = vec(100.0, 400.0), vec(0.0, 1.0)
    det = RNG.uniform(-0.2, 1.0, N)
    lo, hi = np.array([126.55, 120.0, 130.0]), np.array([383.08, 390.0, 380.0])
    tol = 1e-9 * (hi - lo)
    got = screen_buffers(4)
    K.reach_screen(radicand, rho, ne, det, reachable, segment, L, lo, hi, tol, 0.3, 0.05, *got)
    with np.errstate(invalid="ignore"):
        excess = per_axis(np.sqrt(np.maximum(L * L - radicand, 0.0)) - L)
        over = per_axis(np.maximum(rho - hi, lo - rho) - tol)
        lack = per_axis(0.3 - ne)
    counts = [assert_runs(got, 0, ~reachable, segment, excess),
              assert_runs(got, 1, reachable & (over > 0), segment, over),
              assert_runs(got, 2, reachable & (lack > 0), segment, lack),
              assert_runs(got, 3, reachable & (np.abs(det) < 0.05), segment, -np.abs(det))]
    assert all(c > 0 for c in counts) and max(counts) > MAX_RUNS  # the cap is exercised


def test_conditioning_screen(data):
    reachable, segment, vec = data
    psi, alpha = vec(0.3, 2.5), vec(-0.6, 0.6)
    kappa = RNG.uniform(1.0, 6.0, N)
    r = 1.0 + 1e-9
    got = screen_buffers(3)
    K.conditioning_screen(psi, kappa, alpha, reachable, segment, 0.5, 2.0, r, 4.0 * r, 0.42 * r,
                          *got)
    with np.errstate(invalid="ignore", divide="ignore"):
        bad = np.fmax(0.5 / psi[:, 0], psi[:, 2] / 2.0)
    aw = per_axis(np.abs(alpha))
    counts = [assert_runs(got, 0, reachable & (bad > r), segment, bad),
              assert_runs(got, 1, reachable & (kappa > 4.0 * r), segment, kappa),
              assert_runs(got, 2, reachable & (aw > 0.42 * r), segment, aw)]
    assert all(c > 0 for c in counts)


def test_utilisation_and_stress_screens(data):
    reachable, segment, vec = data
    rate = vec(-1500.0, 1500.0)
    rate[::7] = rate[::7][:, [0, 0, 2]]  # ties between two actuators
    limit = np.array([1200.0, 1000.0, 1200.0])
    got = screen_buffers(1)
    K.utilisation_screen(rate, limit, reachable, segment, 1.0 + 1e-9, *got)
    util = per_axis(np.abs(rate) / limit)
    assert assert_runs(got, 0, reachable & (util > 1.0 + 1e-9), segment, util) > 0

    stress, margin = vec(0.0, 150.0), vec(0.2, 5.0)
    got = screen_buffers(2)
    K.stress_screen(stress, margin, reachable, segment, 100.0, 0.999, *got)
    s, lack = per_axis(stress), per_axis(-margin)
    assert assert_runs(got, 0, reachable & (s > 100.0), segment, s) > 0
    assert assert_runs(got, 1, reachable & (-lack < 0.999), segment, lack) > 0


def test_worst_sample_ties_and_non_finite_badness():
    # _runs.runs' rule: the first sample of largest badness, a non-finite one counting as +inf
    segment = np.zeros(12, dtype=np.int32)
    segment[6:] = 1
    reachable = np.ones(12, dtype=bool)
    kappa = np.array([5.0, 7.0, 7.0, 6.0, 1.0, 8.0, 9.0, np.inf, 9.5, np.inf, 8.0, 1.0])
    psi = np.ones((12, 3))
    alpha = np.zeros((12, 3))
    got = screen_buffers(3)
    K.conditioning_screen(psi, kappa, alpha, reachable, segment, 0.5, 2.0, 1.0, 4.0, 1.0, *got)
    runs_, values, count = got
    # runs: [0, 3] (worst 1: the first 7), [5, 5] (segment 0 ends), [6, 10] (worst 7: inf)
    assert count[1] == 3
    np.testing.assert_array_equal(runs_[1, :, :3].T, [[0, 3, 1], [5, 5, 5], [6, 10, 7]])
    np.testing.assert_array_equal(values[1, :3], [7.0, 8.0, np.inf])
    assert_runs(got, 1, kappa > 4.0, segment, kappa)


def test_diagnose_runs_words_runs_as_diagnose_does():
    # the compiled screen's runs through diagnose_runs give the diagnostics (order, samples,
    # lines, values, the "(N more ...)" suffix past MAX_RUNS) that base.diagnose gives from
    # the numpy mask through _runs.runs
    from types import SimpleNamespace

    from orthopost.checks.base import diagnose, diagnose_runs

    n = 20000
    segment = np.repeat(np.arange(n), RNG.integers(1, 6, n))[:n].astype(np.int32)
    m = int(segment[-1]) + 1
    ctx = SimpleNamespace(
        toolpath=SimpleNamespace(source=SimpleNamespace(path="t.ngc"),
                                 line=np.arange(m) + 10, column=np.ones(m, dtype=np.int64)),
        samples=SimpleNamespace(segment=segment))
    kappa = RNG.uniform(1.0, 6.0, n)
    reachable = np.ones(n, dtype=bool)
    got = screen_buffers(3)
    K.conditioning_screen(np.ones((n, 3)), kappa, np.zeros((n, 3)), reachable, segment, 0.5,
                          2.0, 1.0, 4.0, 1.0, *got)

    def describe(w, b=None):
        return f"kappa {kappa[w]:.6f}", kappa[w], 4.0, ""

    new = diagnose_runs(ctx, "CN002", got[0][1], got[1][1], got[2][1], describe)
    old = diagnose(ctx, "CN002", kappa > 4.0, kappa, describe)
    assert got[2][1] > MAX_RUNS and len(new) == MAX_RUNS
    assert new == old
    assert new[-1].message.endswith(f"({got[2][1] - MAX_RUNS} more such places not listed)")
