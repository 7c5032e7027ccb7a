"""The compiled per-junction passes (timing/_kernels.py) against the numpy forms they replaced.

Each reference below is the numpy code the time law ran before (laws._problem,
corners.find_junctions / corner_caps, laws._actuator_rates, laws._law's clock), written out
here as the oracle: the kernels must give the same bits (NaN where NaN) on random data with
the awkward cases in it (zero and non-finite coefficients, exact stops, consecutive
junctions, zero-length steps), beside the whole-plan comparison with the numpy law in
test_kernels.py.
"""

import numpy as np
import pytest

from orthopost import tolerances
from orthopost.timing import _kernels as K
from orthopost.timing.constraints import bound_terms, velocity_caps


def _same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    assert a.dtype == b.dtype or a.dtype.kind == b.dtype.kind
    assert np.array_equal(a, b, equal_nan=True), np.argwhere(~((a == b) | (np.isnan(a) & np.isnan(b))))[:5]


def _ro(a):
    """A read-only view (the law passes its read-only inputs so: one compiled signature)."""
    a = np.ascontiguousarray(a).view()
    a.flags.writeable = False
    return a


def _segments(rng, n):
    """Segment numbers (n,) int32 in runs, some one sample long (consecutive junctions)."""
    runs = rng.choice([1, 1, 2, 3, 7, 20], size=n)
    return np.repeat(np.arange(n, dtype=np.int32), runs)[:n]


def _junctions(seg):
    n = len(seg)
    inner = np.flatnonzero(seg[1:-1] != seg[2:]) + 1 if n > 2 else np.zeros(0, np.int64)
    return np.concatenate(([0], inner)).astype(np.int64)


@pytest.mark.parametrize("seed", range(4))
def test_junction_samples(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 3000))
    seg = _segments(rng, n)
    s = np.cumsum(rng.choice([0.0, 0.01, 0.3, 1.7], size=n))
    at, ds_mean = K.junction_samples(seg, s)
    ref = _junctions(seg)
    _same(at, ref)
    prev = np.maximum(ref - 1, 0)
    ds_at = s[ref + 1] - s[ref]
    before = s[prev + 1] - s[prev]
    _same(ds_mean, np.where(ref == 0, ds_at, 0.5 * (before + ds_at)))


def _ref_corner_caps(jump, a_max, ds_mean, b_blend, stop, a, at, a_out, sampled):
    share = tolerances.CORNER_SHARE
    am = a_max[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        smp = np.where(jump > 0, share * am * ds_mean / jump, np.inf).min(axis=0)
        blended = np.where(b_blend > 0, am / b_blend, np.inf).min(axis=0)
    cap = np.where(stop, 0.0, np.minimum(smp, blended))
    with np.errstate(invalid="ignore"):
        used = np.where(np.isfinite(cap), jump * cap / ds_mean, 0.0)
    a_left = np.maximum(am - used, 0.0)
    passed = ~stop
    if sampled:
        with np.errstate(divide="ignore", invalid="ignore"):
            slope = np.maximum(np.abs(a[:, at]), np.abs(a_out))
            a_path = np.min(np.where(slope > 0, a_max[:, None] / slope, np.inf), axis=0)
        slow = passed & (cap < (1.0 - 1e-9) * a_path * ds_mean)
        cap = np.where(slow, 0.0, cap)
        a_left = np.where(slow, np.broadcast_to(a_max[:, None], a_left.shape), a_left)
        passed = passed & ~slow
    return cap, a_left, passed


def _coefficients(rng, shape, zero=0.1, bad=0.0):
    x = rng.normal(0, 1.5, shape)
    x[rng.random(shape) < zero] = 0.0
    if bad:
        x[rng.random(shape) < bad] = rng.choice([np.inf, -np.inf, np.nan])
    return x


@pytest.mark.parametrize("sampled", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_corner_caps(seed, sampled):
    rng = np.random.default_rng(10 + seed)
    n = 4000
    at = _junctions(_segments(rng, n))
    J = len(at)
    q = 3
    jump = np.abs(_coefficients(rng, (q, J), zero=0.3))
    jump[0, rng.random(J) < 0.02] = np.nan
    b_blend = np.abs(_coefficients(rng, (q, J), zero=0.6))
    ds_mean = rng.choice([0.0, 0.05, 0.5, 2.0], size=J, p=[0.05, 0.35, 0.4, 0.2])
    stop = rng.random(J) < 0.3
    a = _coefficients(rng, (q, n), zero=0.1)
    a_out = _coefficients(rng, (q, J), zero=0.1)
    a_max = np.array([3e4, 4e4, 5e4]) * (1 - 1e-6)
    cap, a_left, passed = np.empty(J), np.empty((q, J)), np.empty(J, dtype=bool)
    K.corner_caps(jump, a_max, ds_mean, b_blend, stop, float(tolerances.CORNER_SHARE), sampled,
                  _ro(a), at, a_out, cap, a_left, passed)
    with np.errstate(invalid="ignore"):
        ref = _ref_corner_caps(jump, a_max, ds_mean, b_blend, stop, a, at, a_out, sampled)
    for got, want in zip((cap, a_left, passed), ref):
        _same(got, want)
    if sampled:  # the slow-corner rule really turned some passed corners into stops
        assert np.count_nonzero(passed) < np.count_nonzero(~stop)


def _ref_junction_caps(at, a_out, b_out, b, a_left, corner, passed, sampled, v_max, f2, seg,
                       vel, vel_axis, curv, curv_axis, free, top):
    n = len(top)
    v_out, v_ax = velocity_caps(a_out, v_max)
    lower = v_out < vel[at]
    vel[at[lower]], vel_axis[at[lower]] = v_out[lower], v_ax[lower]
    with np.errstate(divide="ignore", invalid="ignore"):
        c_both = np.minimum(a_left / np.abs(b[:, at]), a_left / np.abs(b_out))
    curv[at] = c_both.min(axis=0)
    curv_axis[at] = np.argmin(c_both, axis=0)
    nxt = np.minimum(at + 1, n - 1)  # constraints.feed_sqr_at
    f = np.minimum(f2[seg[at]], f2[seg[nxt]])
    f = np.where(at == 0, f2[seg[min(1, n - 1)]], f)
    f = np.where(at == n - 1, f2[seg[n - 1]], f)
    free[at] = np.minimum(f, vel[at])
    top[at] = np.minimum(free[at], curv[at])
    c_at, c_val = np.append(at, n - 1), np.append(corner, 0.0)
    top[c_at] = np.minimum(top[c_at], c_val)
    if sampled:
        for nb in (at - 1, at + 1):
            ok = (nb >= 0) & (nb < n) & passed
            np.minimum.at(top, nb[ok], corner[ok])


@pytest.mark.parametrize("sampled", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_junction_caps(seed, sampled):
    rng = np.random.default_rng(20 + seed)
    n = 5000
    seg = _segments(rng, n)
    at = _junctions(seg)
    J, q = len(at), 3
    m = int(seg.max()) + 1
    a_out = _coefficients(rng, (q, J), zero=0.1)
    b_out = _coefficients(rng, (q, J), zero=0.3)
    b = _coefficients(rng, (q, n), zero=0.3)
    a_left = np.abs(_coefficients(rng, (q, J), zero=0.2))  # 0 / 0 = NaN where b is 0 too
    corner = np.abs(rng.normal(0, 400, J))
    corner[rng.random(J) < 0.3] = 0.0
    passed = (corner > 0) & (rng.random(J) < 0.8)
    v_max = np.array([500.0, 600.0, 700.0])
    f2 = rng.uniform(10, 3e5, m)
    arrays = [np.abs(rng.normal(0, 2e5, n)), rng.integers(0, 3, n).astype(np.int8),
              np.abs(rng.normal(0, 2e5, n)), rng.integers(0, 3, n).astype(np.int8),
              np.abs(rng.normal(0, 2e5, n)), np.abs(rng.normal(0, 2e5, n))]
    got = [x.copy() for x in arrays]
    want = [x.copy() for x in arrays]
    K.junction_caps(at, a_out, b_out, _ro(b), a_left, corner, passed, sampled, v_max, f2, seg, *got)
    with np.errstate(divide="ignore", invalid="ignore"):
        _ref_junction_caps(at, a_out, b_out, b, a_left, corner, passed, sampled, v_max, f2, seg,
                           *want)
    for g, w in zip(got, want):
        _same(g, w)
    assert np.isnan(got[2]).any()  # the NaN case was drawn
    assert got[5][-1] == 0.0  # the end at rest


@pytest.mark.parametrize("seed", range(3))
def test_corner_steps_and_leaving_terms(seed):
    rng = np.random.default_rng(30 + seed)
    n = 3000
    at = _junctions(_segments(rng, n))
    J, q = len(at), 3
    a_max = np.array([3e4, 4e4, 5e4])
    a_left = np.abs(_coefficients(rng, (q, J), zero=0.2)) * 3e4
    steps, a_steps = K.corner_steps(at, a_left, a_max)
    inner = at > 0
    ref = np.sort(np.concatenate((at, at[inner] - 1)))
    ref = ref[np.concatenate(([True], ref[1:] != ref[:-1]))]
    a_ref = np.repeat(a_max[:, None], len(ref), axis=1)
    i_at, i_before = np.searchsorted(ref, at), np.searchsorted(ref, at[inner] - 1)
    a_ref[:, i_at] = np.minimum(a_ref[:, i_at], a_left)
    a_ref[:, i_before] = np.minimum(a_ref[:, i_before], a_left[:, inner])
    _same(steps, ref)
    _same(a_steps, a_ref)
    assert len(steps) < J + np.count_nonzero(inner)  # steps shared by two junctions were drawn

    a_out = _coefficients(rng, (q, J), zero=0.1)
    a_out[0, :5] = 1e-13  # below constraints._A_TINY: the axis does not move
    b_out = _coefficients(rng, (q, J), zero=0.2, bad=0.01)
    alpha, beta = np.empty((q, J)), np.empty((q, J))
    K.terms_of(a_out, b_out, a_left, alpha, beta)
    with np.errstate(divide="ignore", invalid="ignore"):
        ref_t = bound_terms(a_out, b_out, a_left)
    _same(alpha, ref_t.alpha)
    _same(beta, ref_t.beta)


def _ref_rates(a, b, x, v, dt, at, a_out, b_out, ds_mean, reach):
    """laws._actuator_rates before the kernel took in the junctions (all numpy)."""
    q, n = a.shape
    u_prev = np.zeros(n)
    u_prev[1:] = (v[1:] - v[:-1]) / dt
    u_next = np.zeros(n)
    u_next[:-1] = (v[1:] - v[:-1]) / dt
    rd = a * v
    arrive = a * u_prev + b * x
    arrive[:, 0] = 0.0
    leave = a * u_next + b * x
    leave[:, -1] = 0.0
    rdd = np.where(np.abs(arrive) >= np.abs(leave), arrive, leave)
    b_at = b[:, at]
    xa, va = x[at], v[at]
    ua = np.zeros(len(at))
    inner = at < n - 1
    ua[inner] = (v[at[inner] + 1] - va[inner]) / dt[at[inner]]
    up = np.zeros(len(at))
    later = at > 0
    up[later] = (va[later] - v[at[later] - 1]) / dt[at[later] - 1]
    blended = (xa > 0) & later
    for i in range(q):
        ai = a[i, at]
        arr = ai * up
        arr += b_at[i] * xa
        arr[~later] = 0.0
        lv = a_out[i] * ua + b_out[i] * xa
        lv[~inner] = 0.0
        val = np.where(np.abs(arr) >= np.abs(lv), arr, lv)
        turn = (a_out[i, blended] - ai[blended]) * xa[blended] / ds_mean[blended]
        val[blended] = turn + 0.5 * (arr[blended] + lv[blended])
        rdd[i, at] = val
        r_out = a_out[i] * va
        rd[i, at] = np.where(np.abs(r_out) > np.abs(rd[i, at]), r_out, rd[i, at])
    rd[:, ~reach] = np.nan
    rdd[:, ~reach] = np.nan
    return rd, rdd


@pytest.mark.parametrize("kernel", ["rates_range", "rates3_range"])  # axis loops, written out
@pytest.mark.parametrize("seed", range(3))
def test_rates_with_junctions(seed, kernel):
    rng = np.random.default_rng(40 + seed)
    n = 150_001  # split on two threads
    at = _junctions(_segments(rng, n))
    J, q = len(at), 3
    a = _coefficients(rng, (q, n))
    b = _coefficients(rng, (q, n), zero=0.3)
    x = np.abs(rng.normal(0, 1e4, n))
    x[rng.random(n) < 0.05] = 0.0  # stops: some junctions are not blended
    v = np.sqrt(x)
    dt = rng.uniform(1e-4, 2e-3, n - 1)
    a_out = _coefficients(rng, (q, J))
    b_out = _coefficients(rng, (q, J), zero=0.3)
    ds_mean = rng.uniform(0.01, 1.0, J)
    reach = rng.random(n) > 0.001
    want = _ref_rates(a, b, x, v, dt, at, a_out, b_out, ds_mean, reach)
    for alias in (False, True):  # rho_ddot written over b, as the law does
        rd, rdd = np.empty((q, n)), (b.copy() if alias else np.empty((q, n)))
        bb = _ro(rdd if alias else b.copy())
        K.split(getattr(K, kernel), n, _ro(a), bb, x, v, dt, at, a_out, b_out, ds_mean,
                _ro(reach), rd, rdd)
        _same(rd, want[0])
        _same(rdd, want[1])


@pytest.mark.parametrize("seed", range(3))
def test_times(seed):
    rng = np.random.default_rng(50 + seed)
    n = int(rng.integers(2, 5000))
    seg = _segments(rng, n)
    m = int(seg.max()) + 1
    x = np.abs(rng.normal(0, 1e4, n))
    dt = rng.uniform(1e-5, 1e-2, n - 1)
    dwell = np.where(rng.random(n) < 0.02, rng.uniform(0, 2, n), 0.0)
    speed, t, seg_time = np.empty(n), np.empty(n), np.zeros(m)
    cycle = K.times(x, dt, dwell, seg[1:], speed, t, seg_time)
    _same(speed, np.sqrt(x))
    ref = np.empty(n)
    ref[0] = 0.0
    np.add(dt, dwell[:-1], out=ref[1:])
    np.cumsum(ref[1:], out=ref[1:])
    _same(t, ref)
    _same(seg_time, np.bincount(seg[1:], weights=dt, minlength=m)[:m])
    assert cycle == ref[-1] + dwell[-1]


class _Terms:
    """Lazy terms behind an interface that is not LazyTerms: laws._codes_at then takes its
    numpy path (the one the jerk law's stored terms take), the oracle of the kernel's."""

    def __init__(self, terms):
        self._t = terms

    def take(self, idx):
        return self._t.take(idx)


@pytest.mark.parametrize("mode", ["safe", "programmed"])
@pytest.mark.parametrize("seed,blend", [(2, "G64 P0.01"), (6, "G61"), (8, "")])
def test_codes_at_kernel_equals_numpy(seed, blend, mode):
    from dataclasses import replace

    from orthopost.densify import densify
    from orthopost.gcode import interpret
    from orthopost.kinematics import evaluate
    from orthopost.machine import default_machine
    from orthopost.timing import laws
    from orthopost.timing.corners import find_junctions
    from orthopost.timing.planner import solve
    from tests.conftest import gen_hsm

    text = gen_hsm().generate(300, seed=seed).replace("G90 G94 G17 G21",
                                                       f"G90 G94 G17 G21 {blend}")
    m = default_machine()
    tp = interpret(text, file="c.ngc")
    smp = densify(tp, max_step=0.1)
    j = evaluate(smp, m)
    jn = find_junctions(tp, smp)
    act = laws._Actuators(j, m)
    model = act if mode == "safe" else laws._Cartesian(smp, m)
    prob, axes, caps = laws._problem(tp, smp, m, model, jn)
    prof = solve(prob)
    idx = np.unique(np.concatenate((jn.at, np.arange(0, len(smp), 7))))  # every kind of sample
    stops = jn.at[jn.stop]
    code, held = laws._codes_at(idx, prob, prof, axes, caps, prof.x, stops)
    ref_code, ref_held = laws._codes_at(idx, replace(prob, terms=_Terms(prob.terms)), prof,
                                        axes, caps, prof.x, stops)
    _same(code, ref_code)
    _same(held, ref_held)
    assert len(np.unique(code)) >= 3 and held.any() and not held.all()  # caps, ramps, corners
    # samples in any order, repeated (the kernel walks sorted lists forward, and finds its
    # place again where the samples go back)
    perm = np.random.default_rng(seed).permutation(np.concatenate((idx, idx[::5])))
    code, held = laws._codes_at(perm, prob, prof, axes, caps, prof.x, stops)
    pos = np.searchsorted(idx, perm)
    _same(code, ref_code[pos])
    _same(held, ref_held[pos])


def _ref_pieces(s, x, ds, acc, dec, free_sqr, hold, T_step):
    """_fir.Pieces' arrays as its numpy form built them: dur, v0, acc, s0, t0 (4n,)."""
    from orthopost.timing._fir import PLATEAU_MARGIN

    n = len(x)
    v = np.sqrt(x)
    D, V, A, S = (np.zeros((n, 4)) for _ in range(4))
    D[:, 0] = hold
    S[:, 0] = s
    if n > 1:
        v0, v1 = v[:-1], v[1:]
        dx = x[1:] - x[:-1]
        up = dx >= 0
        a_sel = np.where(up, acc, dec)
        with np.errstate(divide="ignore", invalid="ignore"):
            share = np.where(a_sel > 0, np.minimum(np.abs(dx) / (2.0 * a_sel * ds), 1.0), 1.0)
            vsum = v0 + v1
            t_ramp = np.where(vsum > 0, share * 2.0 * ds / vsum, 0.0)
            vhi = np.maximum(v0, v1)
            t_cru = np.where(vhi > 0, (1.0 - share) * ds / vhi, 0.0)
            a_r = np.where(share > 0, dx / (2.0 * share * ds), 0.0)
        d1 = np.where(up, t_ramp, 0.0)
        d3 = np.where(up, 0.0, t_ramp)
        a1 = np.where(up, a_r, 0.0)
        a3 = np.where(up, 0.0, a_r)
        vm = np.where(up, v1, v0)
        rest = ~(vhi > 0)
        if rest.any():
            a = np.minimum(acc[rest], dec[rest])
            d = ds[rest]
            vc = np.sqrt(np.minimum(free_sqr[:-1][rest], free_sqr[1:][rest]))
            with np.errstate(divide="ignore", invalid="ignore"):
                Tp = T_step[rest] * (1.0 + PLATEAU_MARGIN)
                vp = 0.5 * a * (-Tp + np.sqrt(Tp * Tp + 4.0 * d / a))
                vm_r = np.minimum(vc, vp)
                d1[rest] = d3[rest] = vm_r / a
                t_cru[rest] = (d - vm_r * vm_r / a) / vm_r
            a1[rest], a3[rest], vm[rest] = a, -a, vm_r
        D[:-1, 1], D[:-1, 2], D[:-1, 3] = d1, t_cru, d3
        A[:-1, 1], A[:-1, 3] = a1, a3
        V[:-1, 1], V[:-1, 2], V[:-1, 3] = v0 * (~rest), vm, vm
        S[:-1, 1] = s[:-1]
        S[:-1, 2] = s[:-1] + V[:-1, 1] * d1 + 0.5 * a1 * d1 * d1
        S[:-1, 3] = S[:-1, 2] + vm * t_cru
        S[-1, 1:] = s[-1]
    dur = D.ravel()
    t0 = np.zeros(4 * n)
    np.cumsum(dur[:-1], out=t0[1:])
    return dur, V.ravel(), A.ravel(), S.ravel(), t0


@pytest.mark.parametrize("seed", range(4))
def test_fir_pieces(seed):
    from orthopost.timing._fir import Pieces

    rng = np.random.default_rng(60 + seed)
    n = [1, 2, 3000, 20000][seed]
    s = np.cumsum(rng.choice([0.0, 0.02, 0.5], size=n))
    ds = np.diff(s)
    x = np.abs(rng.normal(0, 3e4, n))
    x[rng.random(n) < 0.2] = 0.0  # stops, and one-step moves between them
    acc = np.abs(rng.normal(0, 2e4, n - 1))
    dec = np.abs(rng.normal(0, 2e4, n - 1))
    acc[rng.random(n - 1) < 0.05] = 0.0
    free = np.abs(rng.normal(0, 5e4, n))
    hold = np.where(rng.random(n) < 0.1, rng.uniform(0, 0.05, n), 0.0)
    T_step = rng.uniform(0.005, 0.05, n - 1)
    pc = Pieces(s, x, ds, acc, dec, free, hold, T_step)
    with np.errstate(invalid="ignore", divide="ignore"):
        ref = _ref_pieces(s, x, ds, acc, dec, free, hold, T_step)
    for got, want in zip((pc.dur, pc.v0, pc.acc, pc.s0, pc.t0), ref):
        _same(got, want)
    _same(pc.arrive, ref[4][::4])
    if n > 100:  # one-step moves between stops were drawn
        assert np.any((x[:-1] == 0) & (x[1:] == 0))


@pytest.mark.parametrize("seed", range(3))
def test_range_min_equals_the_slices(seed):
    from orthopost.timing._fir import range_min

    rng = np.random.default_rng(70 + seed)
    n = int(rng.integers(1, 3000))
    values = rng.normal(0, 1, n)
    values[rng.random(n) < 0.002] = np.nan
    lo = rng.integers(-5, n + 5, 4000)
    width = rng.choice([0, 1, 2, 3, 17, 300, 5000], size=4000)
    got = range_min(values, lo, lo + width)
    lo_c = np.clip(lo, 0, n - 1)
    hi_c = np.clip(np.maximum(lo + width, lo_c), 0, n - 1)
    want = np.array([np.min(values[a:b + 1]) for a, b in zip(lo_c, hi_c)])  # NaN if one is
    _same(got, want)
