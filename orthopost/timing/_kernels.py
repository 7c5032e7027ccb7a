"""Compiled loops of the time law (orthopost._jit rules: imported lazily, no I/O).

Each kernel is the per-sample arithmetic of a numpy form that the time law used before
(docs/time-law.md §7), fused into one loop over the samples, with the same operations in the
same order: the results are the same to the last bit (tests/timing/test_kernels.py compares
them with the numpy forms kept there).  Minimum and maximum follow numpy's
``np.minimum`` / ``np.maximum`` (a NaN operand gives NaN), comparisons numpy's (NaN is never
lower).

Kernels that are independent per sample take a range ``lo, hi`` so that the caller can run
them on both cores from threads (they release the GIL).  Sequential recurrences (the passes'
cumulative sums and minima) run on one core.

Units as in the calling modules: mm, s, mm²/s² for squared speeds, mm/s² for accelerations.
Per-axis arrays are component-first, ``(q, n)``.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel

_POOL = None
_CALLED: set = set()


def threads() -> int:
    """Threads the per-sample kernels may use: numba's thread count
    (:func:`orthopost._jit.set_threads`), at most the CPUs."""
    import numba

    return max(1, int(numba.get_num_threads()))


def split(fn, n: int, *args, grain: int = 1 << 16):
    """Run ``fn(lo, hi, *args)`` over ``[0, n)`` in :func:`threads` contiguous ranges, on
    threads (the kernels release the GIL); ranges of fewer than ``grain`` items are not
    split.  Returns the list of the calls' results, in range order."""
    global _POOL
    t = min(threads(), max(n // grain, 1))
    compiled = hasattr(fn, "py_func")  # a kernel (a closure is never kept: it holds arrays)
    if t <= 1 or (compiled and fn not in _CALLED):  # a kernel's first call compiles here
        if compiled:
            _CALLED.add(fn)
        return [fn(0, n, *args)]
    import os

    if _POOL is None or _POOL[1] < t or _POOL[2] != os.getpid():  # (a forked child has none)
        from concurrent.futures import ThreadPoolExecutor

        _POOL = (ThreadPoolExecutor(max_workers=t, thread_name_prefix="orthopost-timing"), t,
                 os.getpid())
    bounds = [n * i // t for i in range(t + 1)]
    futures = [_POOL[0].submit(fn, bounds[i], bounds[i + 1], *args) for i in range(t)]
    return [f.result() for f in futures]

#: |a| below this means the axis does not move along the path (constraints._A_TINY).
A_TINY = 1e-12


@kernel
def _minimum(a, b):
    """np.minimum of two floats (NaN propagates)."""
    if a <= b or a != a:
        return a
    return b


@kernel
def _maximum(a, b):
    """np.maximum of two floats (NaN propagates)."""
    if a >= b or a != a:
        return a
    return b


@kernel
def _term(a, b, a_max):
    """bound_terms of one axis at one point: (alpha, beta) of ``a`` (-), ``b`` (1/mm),
    ``a_max`` (mm/s²)."""
    inv = abs(a)
    if not inv > A_TINY:
        alpha = np.inf
        inv = 0.0
    else:
        inv = 1.0 / inv
        alpha = a_max * inv
    beta = b * inv
    if a < 0:
        beta = -beta
    return alpha, beta


@kernel
def _fold(i, acc, dec, alpha, beta, x):
    """Constraint row ``i`` folded into the bounds ``(acc, dec)`` (mm/s²) at the squared
    speed ``x`` (mm²/s²): the row allows ``alpha - max(beta x, 0)`` of acceleration and
    ``alpha + min(beta x, 0)`` of deceleration (constraints.evaluate_bounds), the lower is
    kept; row 0 starts them.  Scalars only, so the call costs nothing (no array to count)."""
    w = beta * x
    ai = alpha - _maximum(w, 0.0)
    di = alpha + _minimum(w, 0.0)
    if i == 0:
        return ai, di
    return _minimum(acc, ai), _minimum(dec, di)


@kernel
def sample_bounds_range(lo, hi, a, b, rho, ds, v_max, a_max, at, chords, discrete,
                        vel, vel_axis, b_seen, curv, curv_axis, f2, seg, free, top):
    """constraints.sample_bounds on samples ``lo .. hi-1`` (and the steps ending there).

    Parameters
    ----------
    a, b : (q, n) float64, dq/ds (-) and d²q/ds² (1/mm)
    rho : (q, n) float64, mm (read only if ``chords``)
    ds : (n-1,) float64, mm
    v_max, a_max : (q,) float64, mm/s and mm/s²
    at : (J,) int64, sorted: the junction samples (their discrete curvature is not used)
    chords, discrete : bool, check the chords (``rho`` given, n >= 2) / the discrete
        curvature (also n >= 3)

    Outputs (written on the range): vel, curv (n,) mm²/s²; vel_axis, curv_axis (n,) int8;
    b_seen (q, n) 1/mm (only if ``discrete``).  Each chord is computed once (the one
    before the range too).  If ``f2`` (m,) mm²/s², the squared feed cap of every segment,
    has entries: ``free = min(feed, vel)`` and ``top = min(free, curv)`` (n,) mm²/s², with
    ``feed`` the lower cap of the two steps meeting at a sample (a step is of the segment
    ``seg`` (n,) of the sample it arrives at; the only step at either end).  The acceleration terms are not stored: :func:`terms_range`
    and :func:`lazy_bounds_range` derive them from ``a``, ``b_seen`` and the chords.
    """
    q, n = a.shape
    ch_prev = np.zeros(q)
    ch_cur = np.zeros(q)
    steep_f = 1 + 1e-4
    flat = np.empty(q)
    for i in range(q):
        d = v_max[i] / abs(0.0)
        flat[i] = d * d
    vc_prev, vax_prev = np.inf, 0
    nj = at.shape[0]
    p = np.searchsorted(at, lo)
    for k in range(max(lo - 1, 0), hi):
        # the chords of step k, and the velocity cap² of those steeper than a at both
        # ends (by 1e-4; the others cap nothing) with its axis
        vc_cur, vax_cur = np.inf, 0
        if chords and k <= n - 2:
            for i in range(q):
                c = (rho[i, k + 1] - rho[i, k]) / ds[k]
                if not math.isfinite(c):
                    c = 0.0
                ch_cur[i] = c
                steep = _maximum(abs(a[i, k]), abs(a[i, k + 1])) * steep_f
                if abs(c) > steep:
                    d = v_max[i] / abs(c)
                    d = d * d
                else:  # a chord that is not steep caps nothing: v_max / 0
                    d = flat[i]
                if i == 0:
                    vc_cur = d
                elif d < vc_cur:
                    vc_cur, vax_cur = d, i
        if k < lo:  # the step before the range
            for i in range(q):
                ch_prev[i] = ch_cur[i]
            vc_prev, vax_prev = vc_cur, vax_cur
            continue
        # velocity caps: (v_max / |a|)², lowest axis (a strictly lower one wins)
        best = np.inf
        ax = 0
        for i in range(q):
            d = v_max[i] / abs(a[i, k])
            d = d * d
            if i == 0:
                best = d
            elif d < best:
                best, ax = d, i
        if chords:
            # a steep step caps both its ends: first the step leaving the sample, then
            # the one arriving
            if k <= n - 2 and vc_cur < best:
                best, ax = vc_cur, vax_cur
            if k >= 1 and vc_prev < best:
                best, ax = vc_prev, vax_prev
        vel[k] = best
        vel_axis[k] = ax
        # the curvature as the samples see it, and its cap
        while p < nj and at[p] < k:
            p += 1
        junction = p < nj and at[p] == k
        inner = discrete and k >= 1 and k <= n - 2 and not junction
        mean = (ds[k - 1] + ds[k]) * 0.5 if inner else 1.0
        best = np.inf
        ax = 0
        for i in range(q):
            bk = b[i, k]
            if inner:
                bd = (ch_cur[i] - ch_prev[i]) / mean
                if abs(bd) > abs(bk):
                    bk = bd
            if discrete:
                b_seen[i, k] = bk
            d = a_max[i] / abs(bk)
            if i == 0:
                best = d
            elif d < best:
                best, ax = d, i
        curv[k] = best
        curv_axis[k] = ax
        if f2.shape[0]:
            if k == 0:
                f = f2[seg[1]]
            elif k == n - 1:
                f = f2[seg[n - 1]]
            else:
                f = _minimum(f2[seg[k]], f2[seg[k + 1]])
            fr = _minimum(f, vel[k])
            free[k] = fr
            top[k] = _minimum(fr, best)
        for i in range(q):
            ch_prev[i] = ch_cur[i]
        vc_prev, vax_prev = vc_cur, vax_cur


@kernel
def _low3(d0, d1, d2):
    """The lowest of three values and its index (a strictly lower one wins, NaN never does
    after the first), as the axis loops of :func:`sample_bounds_range` pick them."""
    best, ax = d0, 0
    if d1 < best:
        best, ax = d1, 1
    if d2 < best:
        best, ax = d2, 2
    return best, ax


@kernel
def _steep_cap(c, a_k, a_k1, v_max, flat, steep_f):
    """Velocity cap² (mm²/s²) of one axis' chord slope ``c``: ``(v_max / |c|)²`` where the
    chord is steeper than ``a`` at both ends (by ``steep_f``), else ``flat``."""
    steep = _maximum(abs(a_k), abs(a_k1)) * steep_f
    if abs(c) > steep:
        d = v_max / abs(c)
        return d * d
    return flat


@kernel
def _vel_cap(v_max, a):
    d = v_max / abs(a)
    return d * d


@kernel
def _seen(bk, inner, c, c_prev, mean):
    """The curvature the samples see: the chords' turn over the mean step where it is larger
    in magnitude (``inner``), else ``bk``."""
    if inner:
        bd = (c - c_prev) / mean
        if abs(bd) > abs(bk):
            return bd
    return bk


@kernel
def sample_bounds3_range(lo, hi, a, b, rho, ds, v_max, a_max, at, chords, discrete,
                         vel, vel_axis, b_seen, curv, curv_axis, f2, seg, free, top):
    """:func:`sample_bounds_range` for three axes (the actuators), the axis loops written
    out: the same operations in the same order, the same arguments and outputs."""
    n = a.shape[1]
    steep_f = 1 + 1e-4
    w0, w1, w2 = v_max[0], v_max[1], v_max[2]
    g0, g1, g2 = a_max[0], a_max[1], a_max[2]
    f_0 = w0 / abs(0.0)
    f_1 = w1 / abs(0.0)
    f_2 = w2 / abs(0.0)
    flat0, flat1, flat2 = f_0 * f_0, f_1 * f_1, f_2 * f_2
    c0 = c1 = c2 = 0.0  # the chords of the current step
    q0 = q1 = q2 = 0.0  # and of the one before
    vc_prev, vax_prev = np.inf, 0
    nj = at.shape[0]
    p = np.searchsorted(at, lo)
    for k in range(max(lo - 1, 0), hi):
        vc_cur, vax_cur = np.inf, 0
        if chords and k <= n - 2:
            dk = ds[k]
            c0 = _chord(rho[0, k], rho[0, k + 1], dk)
            c1 = _chord(rho[1, k], rho[1, k + 1], dk)
            c2 = _chord(rho[2, k], rho[2, k + 1], dk)
            vc_cur, vax_cur = _low3(_steep_cap(c0, a[0, k], a[0, k + 1], w0, flat0, steep_f),
                                    _steep_cap(c1, a[1, k], a[1, k + 1], w1, flat1, steep_f),
                                    _steep_cap(c2, a[2, k], a[2, k + 1], w2, flat2, steep_f))
        if k < lo:  # the step before the range
            q0, q1, q2 = c0, c1, c2
            vc_prev, vax_prev = vc_cur, vax_cur
            continue
        best, ax = _low3(_vel_cap(w0, a[0, k]), _vel_cap(w1, a[1, k]), _vel_cap(w2, a[2, k]))
        if chords:
            if k <= n - 2 and vc_cur < best:
                best, ax = vc_cur, vax_cur
            if k >= 1 and vc_prev < best:
                best, ax = vc_prev, vax_prev
        vel[k] = best
        vel_axis[k] = ax
        while p < nj and at[p] < k:
            p += 1
        junction = p < nj and at[p] == k
        inner = discrete and k >= 1 and k <= n - 2 and not junction
        mean = (ds[k - 1] + ds[k]) * 0.5 if inner else 1.0
        b0 = _seen(b[0, k], inner, c0, q0, mean)
        b1 = _seen(b[1, k], inner, c1, q1, mean)
        b2 = _seen(b[2, k], inner, c2, q2, mean)
        if discrete:
            b_seen[0, k], b_seen[1, k], b_seen[2, k] = b0, b1, b2
        best, ax = _low3(g0 / abs(b0), g1 / abs(b1), g2 / abs(b2))
        curv[k] = best
        curv_axis[k] = ax
        if f2.shape[0]:
            if k == 0:
                f = f2[seg[1]]
            elif k == n - 1:
                f = f2[seg[n - 1]]
            else:
                f = _minimum(f2[seg[k]], f2[seg[k + 1]])
            fr = _minimum(f, vel[k])
            free[k] = fr
            top[k] = _minimum(fr, best)
        q0, q1, q2 = c0, c1, c2
        vc_prev, vax_prev = vc_cur, vax_cur


@kernel
def step_bounds_range(lo, hi, x_hat, t_alpha, t_beta, at, l_alpha, l_beta, has_step,
                      s_alpha, s_beta, acc, dec):
    """Acceleration / deceleration bounds (mm/s²) of steps ``lo .. hi-1`` at the estimate
    ``x_hat`` (n,) (planner.step_bounds): the lower of the terms at both ends (the
    leaving terms at the junctions ``at`` (J,) int64, sorted: column ``j`` of
    ``l_alpha`` / ``l_beta`` for the step leaving ``at[j]``; the last listing of a sample
    wins) and, if ``has_step``, of the step's own terms at the larger estimate of its two
    ends.  Each sample's terms are evaluated once.

    The evaluation (constraints.evaluate_bounds) is :func:`_fold`, which takes scalars: a
    helper taking arrays would cost reference counting on every call.
    """
    q = t_alpha.shape[0]
    nj = at.shape[0]
    p = np.searchsorted(at, lo)
    a1 = d1 = 0.0
    for k in range(lo - 1, hi):
        a0, d0 = a1, d1
        # the terms of sample k + 1 at its estimate
        x = x_hat[k + 1]
        for i in range(q):
            a1, d1 = _fold(i, a1, d1, t_alpha[i, k + 1], t_beta[i, k + 1], x)
        a1 = _maximum(a1, 0.0)
        d1 = _maximum(d1, 0.0)
        if k < lo:
            continue
        while p < nj and at[p] < k:
            p += 1
        if p < nj and at[p] == k:  # a junction: the leaving terms
            while p + 1 < nj and at[p + 1] == k:
                p += 1
            x = x_hat[k]
            for i in range(q):
                a0, d0 = _fold(i, a0, d0, l_alpha[i, p], l_beta[i, p], x)
            a0 = _maximum(a0, 0.0)
            d0 = _maximum(d0, 0.0)
        ac = _minimum(a0, a1)
        de = _minimum(d0, d1)
        if has_step:
            x = _maximum(x_hat[k], x_hat[k + 1])
            a2 = d2 = 0.0
            for i in range(q):
                a2, d2 = _fold(i, a2, d2, s_alpha[i, k], s_beta[i, k], x)
            ac = _minimum(ac, _maximum(a2, 0.0))
            de = _minimum(de, _maximum(d2, 0.0))
        acc[k] = ac
        dec[k] = de


@kernel
def terms_range(lo, hi, a, b, rho, ds, a_max, s_at, s_amax, st_at, st_amax, has_step,
                t_alpha, t_beta, s_alpha, s_beta):
    """The acceleration terms (constraints.bound_terms) of samples ``lo .. hi-1`` and of
    the steps ending there, stored: ``t_alpha``, ``t_beta`` (q, n) from ``a``, ``b``
    (q, n); if ``has_step``, ``s_alpha``, ``s_beta`` (q, n-1) from each step's chord of
    ``rho`` (q, n) over ``ds`` and ``b`` at its end.  The limit is ``a_max`` (q,) mm/s²,
    or column ``j`` of ``s_amax`` (q, J) at sample ``s_at[j]`` and of ``st_amax`` (q, K) at
    step ``st_at[j]`` (both sorted, unique)."""
    q, n = a.shape
    p = np.searchsorted(s_at, lo)
    ps = np.searchsorted(st_at, max(lo - 1, 0))
    for k in range(lo, hi):
        js = -1
        if p < s_at.shape[0] and s_at[p] == k:
            js = p
            p += 1
        jt = -1
        st = k - 1
        if has_step and k >= 1 and ps < st_at.shape[0] and st_at[ps] == st:
            jt = ps
            ps += 1
        for i in range(q):
            am = a_max[i] if js < 0 else s_amax[i, js]
            al, be = _term(a[i, k], b[i, k], am)
            t_alpha[i, k] = al
            t_beta[i, k] = be
            if has_step and k >= 1:
                c = (rho[i, k] - rho[i, st]) / ds[st]
                if not math.isfinite(c):
                    c = 0.0
                am = a_max[i] if jt < 0 else st_amax[i, jt]
                al, be = _term(c, b[i, k], am)
                s_alpha[i, st] = al
                s_beta[i, st] = be


@kernel
def _row(a, b, a_max, x):
    """One axis' row of :func:`_fold` from its raw coefficients: :func:`_term` of ``a``,
    ``b``, ``a_max``, then ``(alpha - max(beta x, 0), alpha + min(beta x, 0))`` at ``x``."""
    alpha, beta = _term(a, b, a_max)
    w = beta * x
    return alpha - _maximum(w, 0.0), alpha + _minimum(w, 0.0)


@kernel
def _rows3(a0, a1, a2, b0, b1, b2, e0, e1, e2, x):
    """Three axes folded (:func:`_fold` in axis order, then clipped at 0): the bounds
    (acc, dec) mm/s² of coefficients ``a_i``, ``b_i``, limits ``e_i`` at ``x``.  Scalars
    only (a helper taking arrays would cost reference counting on every call)."""
    u0, v0 = _row(a0, b0, e0, x)
    u1, v1 = _row(a1, b1, e1, x)
    u2, v2 = _row(a2, b2, e2, x)
    return (_maximum(_minimum(_minimum(u0, u1), u2), 0.0),
            _maximum(_minimum(_minimum(v0, v1), v2), 0.0))


@kernel
def _chord(r0, r1, ds):
    """The chord slope ``(r1 - r0) / ds`` (-), 0 where not finite."""
    c = (r1 - r0) / ds
    if not math.isfinite(c):
        c = 0.0
    return c


@kernel
def _lazy_bounds(lo, hi, x_hat, a, b, rho, ds, a_max, s_at, s_amax, st_at, st_amax, has_step,
                 at, l_alpha, l_beta, acc, dec, same, skip, prev_acc, prev_dec):
    ns, nt, nj = s_at.shape[0], st_at.shape[0], at.shape[0]
    q = a.shape[0]
    three = q == 3  # the actuators: the axes written out (the same operations in order)
    m0 = m1 = m2 = 0.0
    if three:
        m0, m1, m2 = a_max[0], a_max[1], a_max[2]
    p = np.searchsorted(at, lo)
    p1 = np.searchsorted(s_at, lo)
    ps = np.searchsorted(st_at, lo)
    a0 = d0 = a1 = d1 = a_k = d_k = 0.0
    have = False  # (a_k, d_k) are sample k's terms at x_hat[k]
    for k in range(lo, hi):
        if skip and same[k] and same[k + 1]:
            # both ends' estimates are those the bounds prev_* were evaluated at
            acc[k] = prev_acc[k]
            dec[k] = prev_dec[k]
            have = False
            continue
        while p < nj and at[p] < k:
            p += 1
        junction = p < nj and at[p] == k
        # the terms of samples k (unless a junction or known) and k + 1 at their estimates
        for s1 in range(k, k + 2):
            if s1 == k and (junction or have):
                continue
            while p1 < ns and s_at[p1] < s1:
                p1 += 1
            js = p1 if p1 < ns and s_at[p1] == s1 else -1
            x = x_hat[s1]
            if three:
                e0, e1, e2 = m0, m1, m2
                if js >= 0:
                    e0, e1, e2 = s_amax[0, js], s_amax[1, js], s_amax[2, js]
                a1, d1 = _rows3(a[0, s1], a[1, s1], a[2, s1], b[0, s1], b[1, s1], b[2, s1],
                                e0, e1, e2, x)
            else:
                for i in range(q):
                    am = a_max[i] if js < 0 else s_amax[i, js]
                    al, be = _term(a[i, s1], b[i, s1], am)
                    a1, d1 = _fold(i, a1, d1, al, be, x)
                a1 = _maximum(a1, 0.0)
                d1 = _maximum(d1, 0.0)
            if s1 == k:
                a0, d0 = a1, d1
        if junction:  # the leaving terms
            while p + 1 < nj and at[p + 1] == k:
                p += 1
            x = x_hat[k]
            for i in range(q):
                a0, d0 = _fold(i, a0, d0, l_alpha[i, p], l_beta[i, p], x)
            a0 = _maximum(a0, 0.0)
            d0 = _maximum(d0, 0.0)
        elif have:
            a0, d0 = a_k, d_k
        have = True
        a_k, d_k = a1, d1  # sample k + 1's, for the next step
        ac = _minimum(a0, a1)
        de = _minimum(d0, d1)
        if has_step:
            while ps < nt and st_at[ps] < k:
                ps += 1
            jt = ps if ps < nt and st_at[ps] == k else -1
            x = _maximum(x_hat[k], x_hat[k + 1])
            dk = ds[k]
            if three:
                e0, e1, e2 = m0, m1, m2
                if jt >= 0:
                    e0, e1, e2 = st_amax[0, jt], st_amax[1, jt], st_amax[2, jt]
                a2, d2 = _rows3(_chord(rho[0, k], rho[0, k + 1], dk),
                                _chord(rho[1, k], rho[1, k + 1], dk),
                                _chord(rho[2, k], rho[2, k + 1], dk),
                                b[0, k + 1], b[1, k + 1], b[2, k + 1], e0, e1, e2, x)
            else:
                a2 = d2 = 0.0
                for i in range(q):
                    am = a_max[i] if jt < 0 else st_amax[i, jt]
                    al, be = _term(_chord(rho[i, k], rho[i, k + 1], dk), b[i, k + 1], am)
                    a2, d2 = _fold(i, a2, d2, al, be, x)
                a2 = _maximum(a2, 0.0)
                d2 = _maximum(d2, 0.0)
            ac = _minimum(ac, a2)
            de = _minimum(de, d2)
        acc[k] = ac
        dec[k] = de


@kernel
def lazy_bounds_range(lo, hi, x_hat, a, b, rho, ds, a_max, s_at, s_amax, st_at, st_amax,
                      has_step, at, l_alpha, l_beta, acc, dec, same, skip, prev_acc, prev_dec):
    """:func:`step_bounds_range` with the terms derived on the way, as :func:`terms_range`
    would store them (same arithmetic), instead of read: bounds (mm/s²) of the steps
    ``lo .. hi-1`` at the estimate ``x_hat`` (n,) into ``acc``, ``dec``.

    If ``skip``: a step both of whose ends are marked in ``same`` (n,) bool (their
    estimate is the one ``prev_acc``, ``prev_dec`` (n-1,) were evaluated at, bit for bit)
    takes those bounds instead of evaluating them again (they are a function of the two
    estimates alone); ``prev_*`` may be ``acc``, ``dec`` themselves."""
    _lazy_bounds(lo, hi, x_hat, a, b, rho, ds, a_max, s_at, s_amax, st_at, st_amax, has_step,
                 at, l_alpha, l_beta, acc, dec, same, skip, prev_acc, prev_dec)


@kernel
def estimate_range(lo, hi, top, prev_x, relax, first, x_hat, touch, t1, t2, old, same):
    """The estimate on samples ``lo .. hi-1`` (of (n,) mm²/s²) into ``x_hat``: ``top`` if
    ``first``, else ``prev_x + relax (top - prev_x)``; returns the largest of
    ``min(top, x_hat)`` there (if ``first``: of ``top``, NaN if one is NaN; else NaN is
    never the largest and the result is at least 0).  The largest of the ranges' results
    is that of the whole (a maximum does not depend on the order).

    If not ``first``: ``same[k]`` (n,) bool is whether the estimate equals ``old[k]``, the
    previous iterate's (read before ``x_hat[k]`` is written: ``old`` may be ``x_hat``).

    If ``touch``: ``t1``, ``t2`` (n,), the rows the sequential passes write next (the
    iterate's ``x`` and ``dt``), are zeroed on the range, so that their fresh pages are
    mapped here, on every thread, rather than inside the one-core passes."""
    if touch:
        for k in range(lo, hi):
            t1[k] = 0.0
            t2[k] = 0.0
    cap_max = 0.0
    if first:
        cap_max = top[lo]
        for k in range(lo, hi):
            x_hat[k] = top[k]
            cap_max = _maximum(cap_max, top[k])
        return cap_max
    for k in range(lo, hi):
        h = (top[k] - prev_x[k]) * relax
        h = h + prev_x[k]
        same[k] = h == old[k]
        x_hat[k] = h
        c = _minimum(top[k], h)
        if c > cap_max:
            cap_max = c
    return cap_max


@kernel
def step_time(ds, x0, x1, acc, dec, f0, f1):
    """Duration (s) of one step (planner "Time"): end speeds² ``x0``, ``x1``, bounds
    ``acc``, ``dec``, speed caps² ``f0``, ``f1`` of its ends (for a step between stops)."""
    return _step_time(ds, x0, x1, math.sqrt(x0), math.sqrt(x1), acc, dec, f0, f1)


@kernel
def _step_time(ds, x0, x1, v0, v1, acc, dec, f0, f1):
    """:func:`step_time` with the end speeds ``v0 = sqrt(x0)``, ``v1 = sqrt(x1)`` given
    (a sequential pass computes each sample's once)."""
    dx = x1 - x0
    a = acc if dx >= 0 else dec
    vhi = _maximum(v0, v1)
    if not vhi > 0:
        a = _minimum(acc, dec)
        vc = math.sqrt(_minimum(f0, f1))
        if vc * vc < a * ds:
            return ds / vc + vc / a
        return 2.0 * math.sqrt(ds / a)
    t_c = (2.0 * ds) / (v0 + v1)
    den = a * 2.0 * ds
    r = abs(dx) / den
    r = _minimum(r, 1.0)
    if not a > 0:
        r = 1.0
    return r * t_c + (1.0 - r) * (ds / vhi)


@kernel
def passes(ds, top, x_hat, cap_max, acc, dec, free, stop, timed, x, xb, dt, t_region):
    """The backward and forward passes (planner equations (2) and (3)) below
    ``min(top, x_hat)`` into ``x`` (n,), with ``xb`` (n,) as scratch, sequentially
    (the cumulative sums and minima in order, increments clipped at ``cap_max``).

    If ``timed``: the step times into ``dt`` (n-1,) s and their sum per stretch into
    ``t_region`` (a stop sample ``stop`` (n,) bool starts a stretch; a step belongs to the
    stretch of its first sample), in step order.
    """
    n = top.shape[0]
    # G (in x): cumulative sum of the deceleration increments
    g = 0.0
    x[0] = 0.0
    for k in range(n - 1):
        g = g + _minimum(dec[k] * 2.0 * ds[k], cap_max)
        x[k + 1] = g
    # backward: reversed cumulative minimum of cap + G, minus G
    m = np.inf
    for k in range(n - 1, -1, -1):
        t = _minimum(top[k], x_hat[k]) + x[k]
        m = _minimum(t, m) if k < n - 1 else t
        xb[k] = m - x[k]
    # forward: H + cumulative minimum of xb - H, within the caps and >= 0
    h = 0.0
    m = np.inf
    before = 1 if stop[0] else 0
    reg = 0
    v_prev = 0.0  # sqrt(x[k - 1])
    for k in range(n):
        if k:
            h = h + _minimum(acc[k - 1] * 2.0 * ds[k - 1], cap_max)
        t = xb[k] - h
        m = t if k == 0 else _minimum(m, t)
        v = m + h
        v = _minimum(v, _minimum(top[k], x_hat[k]))
        xk = _maximum(v, 0.0)
        x[k] = xk
        if timed:
            vk = math.sqrt(xk)
            if k:
                s = k - 1
                d = _step_time(ds[s], x[s], xk, v_prev, vk, acc[s], dec[s], free[s], free[k])
                dt[s] = d
                t_region[reg] += d
            v_prev = vk
        if k and stop[k]:
            before += 1
        reg = max(before - 1, 0) if k else 0


@kernel
def step_times_range(lo, hi, ds, x, acc, dec, free, dt):
    """:func:`step_time` of steps ``lo .. hi-1`` into ``dt`` (n-1,) s."""
    for k in range(lo, hi):
        dt[k] = step_time(ds[k], x[k], x[k + 1], acc[k], dec[k], free[k], free[k + 1])


@kernel
def merge(take, stop, dst, src):
    """Copy the ``src`` iterate (a (r, n) block: x, x_hat (n,), then rows whose first n-1
    entries are per step: dt, acc, dec) into ``dst`` on the stretches where ``take``
    (per stretch)."""
    r = src.shape[0]
    n = stop.shape[0]
    before = 1 if stop[0] else 0
    for k in range(n):
        if k and stop[k]:
            before += 1
        reg = max(before - 1, 0) if k else 0
        if take[reg]:
            dst[0, k] = src[0, k]
            dst[1, k] = src[1, k]
            if k < n - 1:
                for i in range(2, r):
                    dst[i, k] = src[i, k]


@kernel
def rates_range(lo, hi, a, b, x, v, dt, at, a_out, b_out, ds_mean, reach, rd, rdd):
    """laws._actuator_rates on samples ``lo .. hi-1``: rho_dot ``a v`` (mm/s) into ``rd``
    and rho_ddot (mm/s²) into ``rdd`` (both (q, n)), the larger in magnitude of the
    arriving and the leaving step's ``a u + b x``.

    At the junctions ``at`` (J,) int64 (sorted, unique) the leaving step has its own
    coefficients ``a_out``, ``b_out`` (q, J); where a junction is passed at speed (``x > 0``,
    not the first sample) its direction change ``(a_out - a) x / ds_mean`` (``ds_mean``
    (J,) mm) is added to the mean of the two sides instead, and ``rho_dot`` is the larger
    in magnitude of both sides'.  NaN where not ``reach`` (n,) bool.  ``b`` may be ``rdd``
    itself: each sample's ``b`` is read before its rate is written.
    """
    q, n = a.shape
    nj = at.shape[0]
    p = np.searchsorted(at, lo)
    for k in range(lo, hi):
        u_prev = 0.0 if k == 0 else (v[k] - v[k - 1]) / dt[k - 1]
        u_next = 0.0 if k == n - 1 else (v[k + 1] - v[k]) / dt[k]
        while p < nj and at[p] < k:
            p += 1
        junction = p < nj and at[p] == k
        if junction:
            xa = x[k]
            blended = xa > 0 and k > 0
        for i in range(q):
            ai = a[i, k]
            r_in = ai * v[k]
            bx = b[i, k] * x[k]
            arrive = 0.0 if k == 0 else ai * u_prev + bx
            if not junction:
                leave = 0.0 if k == n - 1 else ai * u_next + bx
                rd[i, k] = r_in
                rdd[i, k] = arrive if abs(arrive) >= abs(leave) else leave
                continue
            ao = a_out[i, p]
            leave = 0.0 if k == n - 1 else ao * u_next + b_out[i, p] * xa
            val = arrive if abs(arrive) >= abs(leave) else leave
            if blended:
                turn = (ao - ai) * xa / ds_mean[p]
                val = turn + 0.5 * (arrive + leave)
            rdd[i, k] = val
            r_out = ao * v[k]
            rd[i, k] = r_out if abs(r_out) > abs(r_in) else r_in
        if not reach[k]:
            for i in range(q):
                rd[i, k] = np.nan
                rdd[i, k] = np.nan


@kernel
def _rate_ddot(ai, bi, u_prev, u_next, x, first, last):
    """rho_ddot of one axis at a sample that is no junction: the larger in magnitude of
    the arriving and the leaving step's ``a u + b x`` (0 beyond the ends)."""
    bx = bi * x
    arrive = 0.0 if first else ai * u_prev + bx
    leave = 0.0 if last else ai * u_next + bx
    return arrive if abs(arrive) >= abs(leave) else leave


@kernel
def rates3_range(lo, hi, a, b, x, v, dt, at, a_out, b_out, ds_mean, reach, rd, rdd):
    """:func:`rates_range` for three axes: the same operations and outputs, the axes
    written out and each step's ``u`` computed once (the leaving ``u`` of a sample is the
    arriving one of the next)."""
    n = a.shape[1]
    nj = at.shape[0]
    p = np.searchsorted(at, lo)
    u_next = 0.0
    if lo >= 1 and lo <= n - 1:
        u_next = (v[lo] - v[lo - 1]) / dt[lo - 1]
    for k in range(lo, hi):
        u_prev = 0.0 if k == 0 else u_next
        u_next = 0.0 if k == n - 1 else (v[k + 1] - v[k]) / dt[k]
        while p < nj and at[p] < k:
            p += 1
        first, last = k == 0, k == n - 1
        if not reach[k]:
            for i in range(3):
                rd[i, k] = np.nan
                rdd[i, k] = np.nan
            continue
        if not (p < nj and at[p] == k):
            vk, xk = v[k], x[k]
            a0, a1, a2 = a[0, k], a[1, k], a[2, k]
            r0 = _rate_ddot(a0, b[0, k], u_prev, u_next, xk, first, last)
            r1 = _rate_ddot(a1, b[1, k], u_prev, u_next, xk, first, last)
            r2 = _rate_ddot(a2, b[2, k], u_prev, u_next, xk, first, last)
            rd[0, k], rd[1, k], rd[2, k] = a0 * vk, a1 * vk, a2 * vk
            rdd[0, k], rdd[1, k], rdd[2, k] = r0, r1, r2
            continue
        xa = x[k]
        blended = xa > 0 and k > 0
        for i in range(3):
            ai = a[i, k]
            r_in = ai * v[k]
            bx = b[i, k] * x[k]
            arrive = 0.0 if first else ai * u_prev + bx
            ao = a_out[i, p]
            leave = 0.0 if last else ao * u_next + b_out[i, p] * xa
            val = arrive if abs(arrive) >= abs(leave) else leave
            if blended:
                turn = (ao - ai) * xa / ds_mean[p]
                val = turn + 0.5 * (arrive + leave)
            rdd[i, k] = val
            r_out = ao * v[k]
            rd[i, k] = r_out if abs(r_out) > abs(r_in) else r_in


@kernel
def fd_scan(lo, hi, rho, dt, lims, limit, collect, peaks, idx, axis, util, value, count):
    """Finite differences of rho(t) (verify.finite_differences) scanned on samples /
    steps ``lo .. hi-1``: per rate (0 velocity on steps, 1 acceleration at samples,
    2 jerk on steps) and axis the peak |rate| (NaN ignored, into ``peaks`` (3, q), start
    at -inf), and where ``collect[r]``, every entry beyond ``lims[r] * limit`` (any axis):
    its index, worst axis, its |rate| / limit and |rate| into row ``r`` of ``idx``,
    ``axis``, ``util``, ``value`` ((3, cap)); ``count`` (3,) counts them (beyond ``cap``
    they are counted, not stored).  One pass: each velocity and acceleration is
    computed once (and those just before the range).

    rho (q, n) mm; dt (n-1,) s; lims (3, q): mm/s, mm/s², mm/s³.
    """
    q, n = rho.shape
    cap = idx.shape[1]
    v_prev = np.zeros(q)
    v_cur = np.zeros(q)
    a_prev = np.zeros(q)
    a_cur = np.zeros(q)
    r = np.empty((3, q))  # |rate| of this round's entries
    at = np.empty(3, dtype=np.int64)  # their index, -1 = none
    if lo >= 1:
        for i in range(q):
            v_prev[i] = (rho[i, lo] - rho[i, lo - 1]) / dt[lo - 1]
        if lo >= 2 and lo - 1 <= n - 2:  # acceleration at sample lo - 1
            tau = (dt[lo - 2] + dt[lo - 1]) * 0.5
            for i in range(q):
                v0 = (rho[i, lo - 1] - rho[i, lo - 2]) / dt[lo - 2]
                a_prev[i] = (v_prev[i] - v0) / tau
    last = min(hi, n - 1)  # samples lo .. last: the one after the range for the jerk
    for k in range(lo, last + 1):
        at[0] = at[1] = at[2] = -1
        if k <= n - 2:  # velocity on step k
            for i in range(q):
                v_cur[i] = (rho[i, k + 1] - rho[i, k]) / dt[k]
                r[0, i] = abs(v_cur[i])
            if k < hi:
                at[0] = k
        if k >= 1 and k <= n - 2:  # acceleration at sample k
            tau = (dt[k - 1] + dt[k]) * 0.5
            for i in range(q):
                a_cur[i] = (v_cur[i] - v_prev[i]) / tau
        else:
            for i in range(q):
                a_cur[i] = 0.0
        if k < hi:
            at[1] = k
            for i in range(q):
                r[1, i] = abs(a_cur[i])
        s = k - 1  # jerk on step s (0 on the first and the last)
        if s >= lo and s <= n - 2:
            at[2] = s
            if s >= 1 and s <= n - 3:
                tau3 = (dt[s - 1] + dt[s] + dt[s + 1]) / 3.0
                for i in range(q):
                    r[2, i] = abs((a_cur[i] - a_prev[i]) / tau3)
            else:
                for i in range(q):
                    r[2, i] = 0.0
        for kind in range(3):
            if at[kind] < 0:
                continue
            bad = False
            for i in range(q):
                ri = r[kind, i]
                if ri == ri:  # fmax: NaN ignored
                    if not peaks[kind, i] >= ri:
                        peaks[kind, i] = ri
                if ri > lims[kind, i] * limit:
                    bad = True
            if bad and collect[kind]:
                c = count[kind]
                if c < cap:
                    best = -np.inf
                    bi = 0
                    for i in range(q):
                        u = r[kind, i] / lims[kind, i]
                        if not math.isfinite(u):
                            u = -np.inf
                        if u > best:
                            best, bi = u, i
                    idx[kind, c] = at[kind]
                    axis[kind, c] = bi
                    util[kind, c] = r[kind, bi] / lims[kind, bi]
                    value[kind, c] = r[kind, bi]
                count[kind] = c + 1
        for i in range(q):
            v_prev[i] = v_cur[i]
            a_prev[i] = a_cur[i]


@kernel
def _peak(pk, r):
    """fmax of a running peak and a rate (NaN ignored), as :func:`fd_scan` keeps them."""
    if r == r and not pk >= r:
        return r
    return pk


@kernel
def _collect(kind, at, r0, r1, r2, lims, idx, axis, util, value, count):
    """:func:`fd_scan`'s record of an entry beyond the limit (rate ``kind`` at index ``at``,
    |rate| ``r0 .. r2`` of the three axes): its worst axis, |rate| / limit and |rate|."""
    c = count[kind]
    if c < idx.shape[1]:
        best = -np.inf
        bi = 0
        for i in range(3):
            ri = r0 if i == 0 else (r1 if i == 1 else r2)
            u = ri / lims[kind, i]
            if not math.isfinite(u):
                u = -np.inf
            if u > best:
                best, bi = u, i
        rb = r0 if bi == 0 else (r1 if bi == 1 else r2)
        idx[kind, c] = at
        axis[kind, c] = bi
        util[kind, c] = rb / lims[kind, bi]
        value[kind, c] = rb
    count[kind] = c + 1


@kernel
def fd_scan3(lo, hi, rho, dt, lims, limit, collect, peaks, idx, axis, util, value, count):
    """:func:`fd_scan` for three axes: the same rates by the same operations, the same
    outputs, the axes written out (an entry beyond the limit is rare: it is recorded by
    :func:`_collect`)."""
    n = rho.shape[1]
    l00, l01, l02 = lims[0, 0] * limit, lims[0, 1] * limit, lims[0, 2] * limit
    l10, l11, l12 = lims[1, 0] * limit, lims[1, 1] * limit, lims[1, 2] * limit
    l20, l21, l22 = lims[2, 0] * limit, lims[2, 1] * limit, lims[2, 2] * limit
    c0, c1, c2 = collect[0], collect[1], collect[2]
    p00, p01, p02 = peaks[0, 0], peaks[0, 1], peaks[0, 2]
    p10, p11, p12 = peaks[1, 0], peaks[1, 1], peaks[1, 2]
    p20, p21, p22 = peaks[2, 0], peaks[2, 1], peaks[2, 2]
    vp0 = vp1 = vp2 = 0.0  # velocity on the step before
    ap0 = ap1 = ap2 = 0.0  # acceleration at the sample before
    vc0 = vc1 = vc2 = 0.0
    if lo >= 1:
        d = dt[lo - 1]
        vp0 = (rho[0, lo] - rho[0, lo - 1]) / d
        vp1 = (rho[1, lo] - rho[1, lo - 1]) / d
        vp2 = (rho[2, lo] - rho[2, lo - 1]) / d
        if lo >= 2 and lo - 1 <= n - 2:  # acceleration at sample lo - 1
            d2 = dt[lo - 2]
            tau = (d2 + d) * 0.5
            ap0 = (vp0 - (rho[0, lo - 1] - rho[0, lo - 2]) / d2) / tau
            ap1 = (vp1 - (rho[1, lo - 1] - rho[1, lo - 2]) / d2) / tau
            ap2 = (vp2 - (rho[2, lo - 1] - rho[2, lo - 2]) / d2) / tau
    last = min(hi, n - 1)  # samples lo .. last: the one after the range for the jerk
    for k in range(lo, last + 1):
        if k <= n - 2:  # velocity on step k
            d = dt[k]
            vc0 = (rho[0, k + 1] - rho[0, k]) / d
            vc1 = (rho[1, k + 1] - rho[1, k]) / d
            vc2 = (rho[2, k + 1] - rho[2, k]) / d
            if k < hi:
                r0, r1, r2 = abs(vc0), abs(vc1), abs(vc2)
                p00, p01, p02 = _peak(p00, r0), _peak(p01, r1), _peak(p02, r2)
                if c0 and (r0 > l00 or r1 > l01 or r2 > l02):
                    _collect(0, k, r0, r1, r2, lims, idx, axis, util, value, count)
        if k >= 1 and k <= n - 2:  # acceleration at sample k
            tau = (dt[k - 1] + dt[k]) * 0.5
            ac0 = (vc0 - vp0) / tau
            ac1 = (vc1 - vp1) / tau
            ac2 = (vc2 - vp2) / tau
        else:
            ac0 = ac1 = ac2 = 0.0
        if k < hi:
            r0, r1, r2 = abs(ac0), abs(ac1), abs(ac2)
            p10, p11, p12 = _peak(p10, r0), _peak(p11, r1), _peak(p12, r2)
            if c1 and (r0 > l10 or r1 > l11 or r2 > l12):
                _collect(1, k, r0, r1, r2, lims, idx, axis, util, value, count)
        s = k - 1  # jerk on step s (0 on the first and the last)
        if s >= lo and s <= n - 2:
            if s >= 1 and s <= n - 3:
                tau3 = (dt[s - 1] + dt[s] + dt[s + 1]) / 3.0
                r0 = abs((ac0 - ap0) / tau3)
                r1 = abs((ac1 - ap1) / tau3)
                r2 = abs((ac2 - ap2) / tau3)
            else:
                r0 = r1 = r2 = 0.0
            p20, p21, p22 = _peak(p20, r0), _peak(p21, r1), _peak(p22, r2)
            if c2 and (r0 > l20 or r1 > l21 or r2 > l22):
                _collect(2, s, r0, r1, r2, lims, idx, axis, util, value, count)
        vp0, vp1, vp2 = vc0, vc1, vc2
        ap0, ap1, ap2 = ac0, ac1, ac2
    peaks[0, 0], peaks[0, 1], peaks[0, 2] = p00, p01, p02
    peaks[1, 0], peaks[1, 1], peaks[1, 2] = p10, p11, p12
    peaks[2, 0], peaks[2, 1], peaks[2, 2] = p20, p21, p22


@kernel
def per_segment(x, step_seg, acc, dec, ds, free, peak, where, one_step):
    """laws._per_segment in one pass over the steps: per segment (``step_seg`` (n-1,),
    the segment of each step, runs of equal values) its peak speed (mm/s) into ``peak``,
    the sample where the first step reaching it reaches it (the step's faster end) into
    ``where``, and whether that step is a one-step move between stops (its own peak:
    ``min(sqrt(a ds), v_c)`` with ``a = min(acc, dec)`` and ``v_c`` its speed cap) into
    ``one_step``.  ``x`` (n,) mm²/s² (the speeds are its square roots, as np.sqrt);
    ``free`` (n,) mm²/s²."""
    n1 = step_seg.shape[0]
    best = 0.0
    bk = 0
    v1 = math.sqrt(x[0])
    for k in range(n1 + 1):
        if k == n1 or (k and step_seg[k] != step_seg[k - 1]):  # the run before k ends
            s = step_seg[k - 1]
            peak[s] = best
            va, vb = math.sqrt(x[bk]), math.sqrt(x[bk + 1])
            where[s] = bk + 1 if vb >= va else bk
            one_step[s] = not (_maximum(va, vb) > 0)
            if k == n1:
                break
        v0 = v1
        v1 = math.sqrt(x[k + 1])
        vp = _maximum(v0, v1)
        if not vp > 0:
            a = _minimum(acc[k], dec[k])
            vc = math.sqrt(_minimum(free[k], free[k + 1]))
            vp = _minimum(math.sqrt(a * ds[k]), vc)
        if k == 0 or step_seg[k] != step_seg[k - 1]:
            best, bk = vp, k
        elif vp > best:
            best, bk = vp, k


@kernel
def times(x, dt, dwell, step_seg, speed, t, seg_time):
    """The plan's clock in one pass: ``speed`` (n,) mm/s = sqrt(x) (as np.sqrt), the
    arrival times ``t`` (n,) s (0, then the cumulative sum of each step's motion time
    ``dt`` (n-1,) s plus the dwell ``dwell`` (n,) s at its first sample, in order, as
    np.cumsum), and each segment's motion time into ``seg_time`` (m,) s, zeroed by the
    caller (the steps' ``dt`` summed in order per ``step_seg`` (n-1,), as np.bincount).
    Returns the cycle time ``t[-1] + dwell[-1]`` (s).  ``speed`` or ``t`` may be ``x``."""
    n = x.shape[0]
    m = seg_time.shape[0]
    acc = 0.0
    for k in range(n):
        speed[k] = math.sqrt(x[k])
    for k in range(n - 1):
        d = dt[k]
        s = step_seg[k]
        if s < m:
            seg_time[s] += d
        if k == 0:
            acc = d + dwell[0]
        else:
            acc = acc + (d + dwell[k])
        t[k + 1] = acc
    t[0] = 0.0
    return t[n - 1] + dwell[n - 1]


@kernel
def steady_low(seg, vel, vel_axis, curv, curv_axis, vel_code, acc_code, low, code):
    """laws._steady_low in one pass over the samples: per segment (``seg`` (n,), runs of
    equal values) the lowest ``min(vel, curv)`` (mm²/s²) into ``low`` and the constraint
    code of its first sample reaching it into ``code`` (the velocity code of its axis
    where ``vel <= curv``, else the acceleration code)."""
    n = seg.shape[0]
    best = 0.0
    bk = 0
    for k in range(n + 1):
        if k == n or (k and seg[k] != seg[k - 1]):
            s = seg[k - 1]
            low[s] = best
            if vel[bk] <= curv[bk]:
                code[s] = vel_code[vel_axis[bk]]
            else:
                code[s] = acc_code[curv_axis[bk]]
            if k == n:
                break
        c = _minimum(vel[k], curv[k])
        if k == 0 or seg[k] != seg[k - 1]:
            best, bk = c, k
        elif c < best:
            best, bk = c, k


# -- junctions (timing/corners.py, laws._problem): one pass over the J junctions ----------
@kernel
def corner_caps(jump, a_max, ds_mean, b_blend, stop, share, sampled, a, at, a_out,
                cap, a_left, passed):
    """corners.corner_caps and, if ``sampled`` (the safe law), laws._problem's stop where
    passing is slower than stopping, per junction.

    jump (q, J) -; a_max (q,) mm/s²; ds_mean (J,) mm; b_blend (q, J) 1/mm; stop (J,) bool;
    share: corner share of each limit; a (q, n), at (J,), a_out (q, J): the slopes the path
    acceleration is bounded by (read only if ``sampled``).

    Outputs: cap (J,) mm²/s² (0 at stops), a_left (q, J) mm/s² (what the corner leaves its
    two steps), passed (J,) bool.  The arithmetic of the numpy forms, in their order: a
    junction is slow when ``cap < (1 - 1e-9) a_path ds_mean`` with ``a_path`` the lowest
    ``a_max / max(|a|, |a_out|)``; it is then an exact stop that leaves ``a_max``.
    """
    q = jump.shape[0]
    for p in range(jump.shape[1]):
        dm = ds_mean[p]
        c_s = 0.0
        c_b = 0.0
        for i in range(q):
            jp = jump[i, p]
            r = (share * a_max[i]) * dm / jp if jp > 0 else np.inf
            bb = b_blend[i, p]
            rb = a_max[i] / bb if bb > 0 else np.inf
            if i == 0:
                c_s, c_b = r, rb
            else:
                c_s = _minimum(c_s, r)
                c_b = _minimum(c_b, rb)
        c = 0.0 if stop[p] else _minimum(c_s, c_b)
        fin = math.isfinite(c)
        for i in range(q):
            used = jump[i, p] * c / dm if fin else 0.0
            a_left[i, p] = _maximum(a_max[i] - used, 0.0)
        ok = not stop[p]
        if sampled and ok:
            k = at[p]
            a_path = 0.0
            for i in range(q):
                sl = _maximum(abs(a[i, k]), abs(a_out[i, p]))
                r = a_max[i] / sl if sl > 0 else np.inf
                a_path = r if i == 0 else _minimum(a_path, r)
            if c < (1.0 - 1e-9) * a_path * dm:  # a tie passes
                c = 0.0
                for i in range(q):
                    a_left[i, p] = a_max[i]
                ok = False
        cap[p] = c
        passed[p] = ok


@kernel
def junction_caps(at, a_out, b_out, b, a_left, corner, passed, sampled, v_max, f2, seg,
                  vel, vel_axis, curv, curv_axis, free, top):
    """laws._problem's caps at the junctions, in place on the (n,) arrays of
    sample_bounds_range: the leaving side's velocity cap where lower (``(v_max / |a_out|)²``,
    a strictly lower axis wins), the curvature cap of both sides with what the corner
    leaves (``min(a_left / |b|, a_left / |b_out|)``, the lowest, its first axis; NaN counts
    as lowest, as np.argmin), ``free`` and ``top`` again from them, then ``top`` at most the
    corner's cap there and 0 at the end sample; if ``sampled``, the two neighbours of a
    passed corner at most its cap too.

    at (J,) int64 sorted, unique, ``at <= n - 2``; a_out, b_out (q, J); b (q, n) 1/mm (the
    curvature the samples show); a_left (q, J) mm/s²; corner (J,) mm²/s²; passed (J,)
    bool; v_max (q,) mm/s; f2 (m,) mm²/s², the segments' squared feed caps, seg (n,)."""
    q = a_out.shape[0]
    nj = at.shape[0]
    n = top.shape[0]
    for p in range(nj):
        k = at[p]
        best = np.inf
        ax = 0
        for i in range(q):
            d = v_max[i] / abs(a_out[i, p])
            d = d * d
            if i == 0:
                best = d
            elif d < best:
                best, ax = d, i
        if best < vel[k]:
            vel[k] = best
            vel_axis[k] = ax
        cb = np.inf
        ax = 0
        for i in range(q):
            c = _minimum(a_left[i, p] / abs(b[i, k]), a_left[i, p] / abs(b_out[i, p]))
            if i == 0:
                cb = c
            elif not math.isnan(cb) and (c < cb or math.isnan(c)):
                cb, ax = c, i
        curv[k] = cb
        curv_axis[k] = ax
        if k == 0:
            f = f2[seg[1]]
        elif k == n - 1:
            f = f2[seg[n - 1]]
        else:
            f = _minimum(f2[seg[k]], f2[seg[k + 1]])
        fr = _minimum(f, vel[k])
        free[k] = fr
        top[k] = _minimum(_minimum(fr, cb), corner[p])
    top[n - 1] = _minimum(top[n - 1], 0.0)
    if sampled:
        for p in range(nj):
            if not passed[p]:
                continue
            k = at[p]
            c = corner[p]
            if k >= 1:
                top[k - 1] = _minimum(top[k - 1], c)
            if k + 1 < n:
                top[k + 1] = _minimum(top[k + 1], c)


@kernel
def corner_steps(at, a_left, a_max):
    """The steps next to the junctions and their acceleration limits (laws._problem's
    ``steps``, ``a_step``): the sorted, unique steps ``at`` and ``at - 1`` (``at > 0``),
    each with ``min(a_max, a_left)`` of every junction it is next to.

    at (J,) int64 sorted, unique; a_left (q, J) mm/s²; a_max (q,) mm/s².
    Returns steps (K,) int64 and a_steps (q, K) mm/s²."""
    q = a_left.shape[0]
    nj = at.shape[0]
    steps = np.empty(2 * nj, dtype=np.int64)
    a_st = np.empty((q, 2 * nj))
    m = 0
    for p in range(nj):
        k = at[p]
        for s in (k - 1, k):
            if s < 0:
                continue
            if m == 0 or steps[m - 1] != s:
                steps[m] = s
                for i in range(q):
                    a_st[i, m] = _minimum(a_max[i], a_left[i, p])
                m += 1
            else:
                for i in range(q):
                    a_st[i, m - 1] = _minimum(a_st[i, m - 1], a_left[i, p])
    return steps[:m].copy(), a_st[:, :m].copy()


@kernel
def terms_of(a, b, a_max, alpha, beta):
    """constraints.bound_terms of the columns of ``a``, ``b`` (q, k) with the limits
    ``a_max`` (q, k) mm/s², into ``alpha`` (mm/s²), ``beta`` (1/mm) (q, k)."""
    q, k = a.shape
    for j in range(k):
        for i in range(q):
            al, be = _term(a[i, j], b[i, j], a_max[i, j])
            alpha[i, j] = al
            beta[i, j] = be


@kernel
def junction_samples(seg, s):
    """corners.find_junctions' scan: the junctions ``at`` (J,) int64 -- sample 0 and every
    sample ``1 <= k <= n-2`` whose leaving step is of another segment (``seg`` (n,)) -- and
    the mean length (J,) mm of their two steps (``s`` (n,) mm; the leaving one at 0)."""
    n = seg.shape[0]
    m = 1
    for k in range(1, n - 1):
        if seg[k] != seg[k + 1]:
            m += 1
    at = np.empty(m, dtype=np.int64)
    ds_mean = np.empty(m)
    at[0] = 0
    ds_mean[0] = s[1] - s[0]
    p = 1
    for k in range(1, n - 1):
        if seg[k] != seg[k + 1]:
            at[p] = k
            ds_mean[p] = 0.5 * ((s[k] - s[k - 1]) + (s[k + 1] - s[k]))
            p += 1
    return at, ds_mean


@kernel
def codes_at(idx, f2, fcode, seg, vel, vel_axis, curv, curv_axis, c_at, c_val, vel_code,
             acc_code, corner_code, stops, x, top, x_hat, a, b, a_max, s_at, s_amax,
             code, held):
    """laws._codes_at with lazy terms, at the samples ``idx`` (k,) int64: the constraint
    code (int8) into ``code`` and whether a cap (not a ramp) holds the sample into ``held``.

    The lowest cap among the feed (``f2`` (m,) mm²/s², its code ``fcode`` (m,), the
    segments ``seg`` (n,); the lower of the two steps there), ``vel``, ``curv`` (n,)
    mm²/s² (axes ``vel_axis``, ``curv_axis``: codes ``vel_code``, ``acc_code`` (q,)) and
    the corners (``c_val`` at the sorted samples ``c_at``, else inf): its code, the first
    lowest winning, NaN counting as lowest (np.argmin); ``corner_code`` at the exact
    ``stops`` (sorted).  At its cap (``x >= top (1 - 1e-6)``) that code; else at the
    estimate (``x >= x_hat (1 - 1e-6)``) the acceleration code of the axis with the
    largest ``|beta|`` (np.argmax); else (a ramp) of the axis whose acceleration bound
    (rising: ``x`` above the sample before) or deceleration bound at ``x_hat`` is the
    lowest (constraints.evaluate_bounds with its axes).  The terms are bound_terms of
    ``a``, ``b`` (q, n) with ``a_max`` (q,), or column ``j`` of ``s_amax`` at ``s_at[j]``.
    """
    q = a.shape[0]
    n = seg.shape[0]
    nc, nst, ns = c_at.shape[0], stops.shape[0], s_at.shape[0]
    # positions in the three sorted lists, walked forward while ``idx`` does not decrease
    # (the per-block samples do; otherwise found again by bisection): the first entry
    # >= k, as np.searchsorted finds it
    pc = pst = ps = 0
    prev = -1
    for r in range(idx.shape[0]):
        k = idx[r]
        if k < prev:
            pc = np.searchsorted(c_at, k)
            pst = np.searchsorted(stops, k)
            ps = np.searchsorted(s_at, k)
        prev = k
        while pc < nc and c_at[pc] < k:
            pc += 1
        while pst < nst and stops[pst] < k:
            pst += 1
        while ps < ns and s_at[ps] < k:
            ps += 1
        kk = min(k + 1, n - 1)
        if k == 0:
            f = f2[seg[min(1, n - 1)]]
            fc = fcode[seg[min(1, n - 1)]]
        else:
            f = _minimum(f2[seg[k]], f2[seg[kk]])
            if k == n - 1:
                f = f2[seg[n - 1]]
            fc = fcode[seg[k]]
        cn = c_val[pc] if pc < nc and c_at[pc] == k else np.inf
        # np.argmin over (feed, vel, curv, corner): the first lowest, NaN first of all
        best = f
        which = 0
        for w in range(1, 4):
            c = vel[k] if w == 1 else (curv[k] if w == 2 else cn)
            if not math.isnan(best) and (c < best or math.isnan(c)):
                best, which = c, w
        if which == 0:
            cd = fc
        elif which == 1:
            cd = vel_code[vel_axis[k]]
        elif which == 2:
            cd = acc_code[curv_axis[k]]
        else:
            cd = corner_code
        if pst < nst and stops[pst] == k:
            cd = corner_code
        xi = x[k]
        at_top = xi >= top[k] * (1.0 - 1e-6)
        at_hat = (not at_top) and xi >= x_hat[k] * (1.0 - 1e-6)
        held[r] = at_top or at_hat
        if not at_top:
            js = ps if ps < ns and s_at[ps] == k else -1
            xh = x_hat[k]
            rising = k > 0 and x[k] > x[max(k - 1, 0)]
            bb = 0.0
            ax = 0
            for i in range(q):
                am = a_max[i] if js < 0 else s_amax[i, js]
                al, be = _term(a[i, k], b[i, k], am)
                if at_hat:  # np.argmax of |beta|: the first largest, NaN first of all
                    ab = abs(be)
                    if i == 0:
                        bb = ab
                    elif not math.isnan(bb) and (ab > bb or math.isnan(ab)):
                        bb, ax = ab, i
                else:  # the lowest bound, a strictly lower axis winning
                    if rising:
                        v = al - _maximum(be, 0.0) * xh
                    else:
                        v = al - _maximum(-be, 0.0) * xh
                    if i == 0:
                        bb = v
                    elif v < bb:
                        bb, ax = v, i
            cd = acc_code[ax]
        code[r] = cd


# -- the jerk law's pre-filter motion (timing/_fir.py) -----------------------------------
@kernel
def fir_pieces(s, x, ds, acc, dec, free_sqr, hold, T_step, margin, dur, v0, a, s0, t0):
    """_fir.Pieces in one pass: per sample ``k`` four pieces of constant acceleration (a
    hold of ``hold[k]`` s at ``s[k]``, then step ``k``'s ramp up, cruise and ramp down), as
    the numpy form computed them: ``dur`` (s), ``v0`` (mm/s, speed at the start), ``a``
    (mm/s²), ``s0`` (mm, position at the start) and ``t0`` (s, start time: the cumulative
    sum of ``dur``, in order), each (4n,).

    s, x (n,) mm and mm²/s²; ds, acc, dec (n-1,) mm and mm/s²; free_sqr (n,) mm²/s²;
    hold (n,) s; T_step (n-1,) s, the filter window of each step; ``margin`` the plateau
    margin (_fir.PLATEAU_MARGIN).  A step between two stops (``max(v) > 0`` false) runs
    up, holds its plateau of at least ``T (1 + margin)`` (or its speed cap) and runs down.
    """
    n = x.shape[0]
    for k in range(n):
        b = 4 * k
        dur[b] = hold[k]
        v0[b] = 0.0
        a[b] = 0.0
        s0[b] = s[k]
        if k == n - 1:
            for j in range(1, 4):
                dur[b + j] = 0.0
                v0[b + j] = 0.0
                a[b + j] = 0.0
                s0[b + j] = s[k] if n > 1 else 0.0
            break
        va = math.sqrt(x[k])
        vb = math.sqrt(x[k + 1])
        dx = x[k + 1] - x[k]
        up = dx >= 0
        a_sel = acc[k] if up else dec[k]
        d = ds[k]
        share = _minimum(abs(dx) / (2.0 * a_sel * d), 1.0) if a_sel > 0 else 1.0
        vsum = va + vb
        t_ramp = share * 2.0 * d / vsum if vsum > 0 else 0.0
        vhi = _maximum(va, vb)
        t_cru = (1.0 - share) * d / vhi if vhi > 0 else 0.0
        a_r = dx / (2.0 * share * d) if share > 0 else 0.0
        d1 = t_ramp if up else 0.0
        d3 = 0.0 if up else t_ramp
        a1 = a_r if up else 0.0
        a3 = 0.0 if up else a_r
        vm = vb if up else va
        rest = not (vhi > 0)
        v_start = va * 1.0
        if rest:  # a one-step move between stops: up, plateau of >= T, down
            ar = _minimum(acc[k], dec[k])
            vc = math.sqrt(_minimum(free_sqr[k], free_sqr[k + 1]))
            Tp = T_step[k] * (1.0 + margin)
            vp = 0.5 * ar * (-Tp + math.sqrt(Tp * Tp + 4.0 * d / ar))  # plateau lasts T
            vm_r = _minimum(vc, vp)
            d1 = vm_r / ar
            d3 = d1
            t_cru = (d - vm_r * vm_r / ar) / vm_r
            a1, a3, vm = ar, -ar, vm_r
            v_start = va * 0.0
        dur[b + 1], dur[b + 2], dur[b + 3] = d1, t_cru, d3
        a[b + 1], a[b + 2], a[b + 3] = a1, 0.0, a3
        v0[b + 1], v0[b + 2], v0[b + 3] = v_start, vm, vm
        s0[b + 1] = s[k]
        s2 = s[k] + v_start * d1 + 0.5 * a1 * d1 * d1
        s0[b + 2] = s2
        s0[b + 3] = s2 + vm * t_cru
    m = 4 * n
    t0[0] = 0.0
    if m > 1:
        acc_t = dur[0]
        t0[1] = acc_t
        for i in range(2, m):
            acc_t = acc_t + dur[i - 1]
            t0[i] = acc_t


@kernel
def range_min(values, lo, hi, out):
    """_fir.range_min: ``min(values[lo[k] : hi[k] + 1])`` (NaN if one is NaN, as
    np.minimum) into ``out`` for every query ``k`` (``0 <= lo <= hi < n``), by the same
    levels of doubling windows: ``m[i] = min(values[i : i + span])``, each query answered
    by the two windows of its level that cover it."""
    n = values.shape[0]
    q = lo.shape[0]
    m = values.copy()
    longest = 1
    for k in range(q):
        longest = max(longest, hi[k] - lo[k] + 1)
    span = 1
    while True:
        for k in range(q):
            length = hi[k] - lo[k] + 1
            if length >= span and length < 2 * span:
                out[k] = _minimum(m[lo[k]], m[hi[k] - span + 1])
        if 2 * span > longest:
            break
        for i in range(n - span):
            m[i] = _minimum(m[i], m[i + span])
        span *= 2
