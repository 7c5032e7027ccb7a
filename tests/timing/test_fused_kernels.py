"""The time law's written-out and incremental kernels against the forms they replaced.

* ``sample_bounds3_range`` (three axes written out) against ``sample_bounds_range`` (the
  axis loops, still used for other axis counts, and through the whole-plan comparison
  with the numpy law in test_kernels.py) and, without chords, against the numpy
  ``velocity_caps`` / ``curvature_caps``;
* ``lazy_bounds_range``, three axes or two, with and without reusing the bounds of
  unchanged estimates (``skip``), against the numpy ``bound_terms`` / ``evaluate_bounds``
  of every sample, leaving side and step, combined as planner.step_bounds describes.

Random data with the awkward cases: zero, tiny and negative slopes, NaN positions
(unreachable samples: their chords are not finite), zero-length steps, consecutive
junctions, per-sample and per-step limits, estimates at 0.
"""

import numpy as np
import pytest

from orthopost.timing import _kernels as K
from orthopost.timing.constraints import (AffineBounds, bound_terms, chord_at, curvature_caps,
                                          evaluate_bounds, velocity_caps)


def _same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    assert np.array_equal(a, b, equal_nan=True), np.argwhere(
        ~((a == b) | (np.isnan(a) & np.isnan(b))))[:5]


def _ro(a):
    a = np.ascontiguousarray(a).view()
    a.flags.writeable = False
    return a


def _inputs(rng, q, n):
    a = rng.normal(size=(q, n))
    a[rng.random((q, n)) < 0.05] = 0.0
    a[rng.random((q, n)) < 0.03] = 1e-13  # below A_TINY: the axis does not move
    b = rng.normal(scale=0.05, size=(q, n))
    b[rng.random((q, n)) < 0.05] = 0.0
    rho = np.cumsum(rng.normal(scale=0.1, size=(q, n)), axis=1) + 300.0
    rho[:, rng.random(n) < 0.02] = np.nan  # unreachable samples
    ds = rng.choice([0.0, 1e-6, 0.05, 0.1, 0.1, 0.1], size=n - 1)
    v_max = rng.uniform(100.0, 500.0, size=q)
    a_max = rng.uniform(1e3, 1e4, size=q)
    runs = rng.choice([1, 1, 2, 5, 9, 30], size=n)
    seg = np.repeat(np.arange(n, dtype=np.int32), runs)[:n]
    inner = np.flatnonzero(seg[1:-1] != seg[2:]) + 1
    at = np.concatenate(([0], inner)).astype(np.int64)
    return a, b, rho, ds, v_max, a_max, at, seg


@pytest.mark.parametrize("seed", range(6))
def test_sample_bounds_three_axes_written_out(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 4000))
    a, b, rho, ds, v_max, a_max, at, seg = _inputs(rng, 3, n)
    f2 = rng.uniform(10.0, 1e5, size=int(seg.max()) + 1)
    for chords, discrete in ((True, True), (True, False), (False, False)):
        got, ref = [], []
        for fn, out in ((K.sample_bounds3_range, got), (K.sample_bounds_range, ref)):
            vel, curv, free, top = (np.full(n, -1.0) for _ in range(4))
            vax, cax = np.full(n, -1, np.int8), np.full(n, -1, np.int8)
            b_seen = np.full((3, n), -1.0)
            mid = n // 2  # two ranges, as on two threads: the chord before a range counts
            for lo, hi in ((0, mid), (mid, n)):
                fn(lo, hi, _ro(a), _ro(b), _ro(rho), ds, v_max, a_max, at, chords, discrete,
                   vel, vax, b_seen, curv, cax, f2, seg, free, top)
            out.extend((vel, vax, b_seen, curv, cax, free, top))
        for g, r in zip(got, ref):
            _same(g, r)
        if not chords:  # the numpy forms of the caps
            vc, vx = velocity_caps(a, v_max)
            cc, cx = curvature_caps(b, a_max)
            _same(got[0], vc)
            _same(got[1], vx)
            _same(got[3], cc)
            _same(got[4], cx)


def _numpy_bounds(x_hat, a, b, rho, ds, a_max, s_at, s_amax, st_at, st_amax, at, leave):
    """planner.step_bounds in numpy: the lower of both ends' terms (the leaving terms at
    junctions, the last listing winning) and the step's own (its chord, at the larger
    estimate), each evaluated by constraints.evaluate_bounds."""
    q, n = a.shape
    am = np.repeat(a_max[:, None], n, axis=1)
    am[:, s_at] = s_amax
    acc_s, dec_s = evaluate_bounds(bound_terms(a, b, am), x_hat)
    start_a, start_d = acc_s[:-1].copy(), dec_s[:-1].copy()
    inner = at < n - 1
    if inner.any():
        la, ld = evaluate_bounds(leave.take(np.flatnonzero(inner)), x_hat[at[inner]])
        start_a[at[inner]] = la
        start_d[at[inner]] = ld
    acc = np.minimum(start_a, acc_s[1:])
    dec = np.minimum(start_d, dec_s[1:])
    if rho is not None:
        steps = np.arange(n - 1)
        sm = np.repeat(a_max[:, None], n - 1, axis=1)
        sm[:, st_at] = st_amax
        with np.errstate(divide="ignore", invalid="ignore"):
            terms = bound_terms(chord_at(rho, ds, steps), b[:, 1:], sm)
        sa, sd = evaluate_bounds(terms, np.maximum(x_hat[:-1], x_hat[1:]))
        acc, dec = np.minimum(acc, sa), np.minimum(dec, sd)
    return acc, dec


@pytest.mark.parametrize("q", [3, 2])
@pytest.mark.parametrize("seed", range(4))
def test_lazy_bounds_and_their_reuse(q, seed):
    rng = np.random.default_rng(10 * seed + q)
    n = int(rng.integers(3, 4000))
    a, b, rho, ds, v_max, a_max, at, seg = _inputs(rng, q, n)
    s_at = np.unique(rng.choice(n, size=n // 20))
    s_amax = rng.uniform(0.0, 1e4, size=(q, len(s_at)))
    st_at = np.unique(rng.choice(n - 1, size=n // 20))
    st_amax = rng.uniform(0.0, 1e4, size=(q, len(st_at)))
    leave = bound_terms(rng.normal(size=(q, len(at))), rng.normal(scale=0.05, size=(q, len(at))),
                        a_max)
    x1 = rng.uniform(0.0, 1e5, size=n)
    x1[rng.random(n) < 0.1] = 0.0
    has_step = q == 3  # the actuators' chords; the Cartesian law has none
    lazy = (_ro(a), _ro(b), _ro(rho if has_step else a), ds, a_max, s_at,
            s_amax if len(s_at) else np.zeros((q, 1)), st_at,
            st_amax if len(st_at) else np.zeros((q, 1)), has_step)
    none = np.zeros(1, dtype=bool)

    def bounds(x_hat, same=None, prev=None, inplace=False):
        acc, dec = np.full(n - 1, -1.0), np.full(n - 1, -1.0)
        skip = same is not None
        if inplace:  # into the rows that hold the previous bounds (the solver's later iterates)
            acc, dec = prev[0].copy(), prev[1].copy()
            prev = (acc, dec)
        mid = int(rng.integers(0, n - 1))
        for lo, hi in ((0, mid), (mid, n - 1)):  # two ranges, as on two threads
            K.lazy_bounds_range(lo, hi, x_hat, *lazy, at, leave.alpha, leave.beta, acc, dec,
                                same if skip else none, skip,
                                *(prev if skip else (acc, dec)))
        return acc, dec

    rho_np = rho if has_step else None
    p1 = bounds(x1)
    ref1 = _numpy_bounds(x1, a, b, rho_np, ds, a_max, s_at, s_amax, st_at, st_amax, at, leave)
    _same(p1[0], ref1[0])
    _same(p1[1], ref1[1])
    # the next estimate: some samples move (NaN one of them), the rest keep their bits
    x2 = x1.copy()
    moved = rng.random(n) < rng.choice([0.02, 0.4, 0.9])
    x2[moved] = x2[moved] * 0.5 + 1.0
    x2[rng.integers(n)] = np.nan
    same = x2 == x1
    ref2 = _numpy_bounds(x2, a, b, rho_np, ds, a_max, s_at, s_amax, st_at, st_amax, at, leave)
    for inplace in (False, True):  # separate rows, or the same ones
        got = bounds(x2, same, p1, inplace)
        _same(got[0], ref2[0])
        _same(got[1], ref2[1])
    got = bounds(x2)  # without reuse
    _same(got[0], ref2[0])
    _same(got[1], ref2[1])


@pytest.mark.parametrize("q", [3, 2])  # fd_scan3 (written out) and fd_scan (axis loops)
@pytest.mark.parametrize("n", [2, 3, 4, 5, 9000])
def test_scan_rates_against_numpy_finite_differences(q, n):
    from orthopost.timing.verify import finite_differences, scan_rates

    rng = np.random.default_rng(n + q)
    rho = np.cumsum(rng.normal(0, 0.05, (q, n)), axis=1)
    rho[0, n // 2] = np.nan  # unreachable: no violation, ignored by the peaks
    dt = rng.uniform(1e-4, 2e-3, n - 1)
    lims = tuple(np.array(v[:q]) for v in ([40.0, 50.0, 60.0], [4e4, 5e4, 6e4],
                                           [1e8, 2e8, 3e8]))
    collect = (True, False, True)
    got = scan_rates(rho, dt, lims, 1.005, collect=collect)
    with np.errstate(invalid="ignore"):
        rates = finite_differences(rho, dt)
    for (peak, idx, axis, util, value), rate, lim, want in zip(got, rates, lims, collect):
        r = np.abs(rate)
        with np.errstate(invalid="ignore"):
            ref = np.fmax.reduce(r, axis=1) / lim if r.shape[1] else np.full(q, -np.inf)
            np.testing.assert_array_equal(peak, np.where(np.isfinite(ref), ref, 0.0))
            bad = np.flatnonzero((r > lim[:, None] * 1.005).any(axis=0))
        if not want:
            assert len(idx) == 0
            continue
        np.testing.assert_array_equal(idx, bad)
        u = np.where(np.isfinite(r[:, bad] / lim[:, None]), r[:, bad] / lim[:, None], -np.inf)
        np.testing.assert_array_equal(axis, np.argmax(u, axis=0))
        np.testing.assert_array_equal(value, r[axis, bad])
        np.testing.assert_array_equal(util, r[axis, bad] / lim[axis])
