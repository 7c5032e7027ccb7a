"""Compiled kernels of the joint-space program: a joint chord's deviation from the path,
the greedy point selection, and the replay's points (numba, :mod:`orthopost._jit`).

Imported lazily by :mod:`orthopost.outputs._selection` and :mod:`orthopost.outputs.replay`
(never at ``import orthopost``).

The arithmetic is that of the numpy formulas they replace
(:func:`orthopost.outputs.replay.chord_distance` and its ``_direct_chunk``,
``_line_distance_soa``, ``_arc_distance_soa``), operation for operation in the same
order, so that the deviations -- and with them the selection's decisions and the
program's bytes -- are the same (the transcendental functions ``atan2``, ``sin`` and
``cos`` come from the C library rather than numpy's SIMD loops and may differ in the
last bit; a test compares the two on random chords and the program tests compare the
bytes with the numpy writer's).

Array forms: joint coordinates ``R`` are component-first (3, c) float64 mm; the
segments are the row-major packs of :class:`~orthopost.outputs.replay.PathGeometry`
(``line_pack`` (m, 7), ``arc_pack`` (m, 15)) and ``kind`` (m,) int8.
"""

from __future__ import annotations

import itertools
import math
import os

import numpy as np

from .._jit import kernel

_ARC = 2  # SegmentKind.ARC (checked against the enum by the tests)
_TWO_PI = 2.0 * np.pi
_INV_TWO_PI = 1.0 / _TWO_PI


def readonly(a):
    """``a`` as a read-only C-contiguous array (a view when it is one already)."""
    a = np.ascontiguousarray(a)
    if a.flags.writeable:
        a = a.view()
        a.flags.writeable = False
    return a


def entry(*inputs):
    """Wrap a kernel so that its array arguments at the positions ``inputs`` (read, never
    written) are passed read-only and C-contiguous: one compiled signature per kernel,
    whatever the caller's arrays (a Result's read-only arrays, a chunk's views, arrays
    made here), so that no run compiles a kernel again half-way."""
    import functools

    def wrap(disp):
        @functools.wraps(disp.py_func)
        def call(*args):
            args = list(args)
            for i in inputs:
                args[i] = readonly(args[i])
            return disp(*args)

        call.dispatcher = disp
        return call

    return wrap


def inline(fn):
    """A device function of the kernels, compiled inline into each kernel that calls it
    (a call costs reference counts and the arrays' structs: 4x the time of a line's
    distance); the shared options of :func:`orthopost._jit.kernel`."""
    import numba

    from .._jit import OPTIONS

    return numba.njit(inline="always", **OPTIONS)(fn)


@kernel
def _fmax(x, y):
    """``np.maximum`` of two floats (NaN if either is NaN)."""
    if math.isnan(x) or math.isnan(y):
        return math.nan
    return max(x, y)


# The device functions below take and return scalars only: a call passes no array (whose
# reference count and struct a call would cost) and LLVM inlines them; the few that read
# arrays are inlined by numba itself (``inline``) and kept small, for the compile time.
@kernel
def _direct(q0, q1, q2, L):
    """Direct kinematics of one joint point (mm), the formula of
    :func:`orthopost.kinematics.orthoglide.direct`: (p0, p1, p2, ok)."""
    r20, r21, r22 = q0 * q0, q1 * q1, q2 * q2
    B = 0.25 / r20 + 0.25 / r21 + 0.25 / r22
    A = 0.25 * (r20 + r21 + r22)
    disc = 0.25 - 4.0 * B * (A - L * L)
    if not (disc >= 0.0 and q0 > 0.0 and q1 > 0.0 and q2 > 0.0):
        return math.nan, math.nan, math.nan, False
    w = (-0.5 - math.sqrt(disc)) / (2.0 * B)
    return (r20 + w) / (2.0 * q0), (r21 + w) / (2.0 * q1), (r22 + w) / (2.0 * q2), True


@kernel
def _line_distance(p0, p1, p2, s0, s1, s2, d0, d1, d2, inv):
    """Distance (mm) of point ``p`` to the line segment from ``s`` along ``d``
    (``inv = 1 / |d|²``, 0 for a point)."""
    r0, r1, r2 = p0 - s0, p1 - s1, p2 - s2
    t = (r0 * d0 + r1 * d1 + r2 * d2) * inv
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    e0, e1, e2 = r0 - t * d0, r1 - t * d1, r2 - t * d2
    return math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)


@kernel
def _arc_distance(p0, p1, p2, c0, c1, c2, v0, v1, v2, w0, w1, w2, n0, n1, n2, sweep, rise,
                  spread, hint):
    """Distance (mm) of point ``p`` to the arc point at its angle (``replay.path_distance``):
    centre ``c``, ``v = radial0``, ``w = binormal0``, normal ``n``, the turn nearest
    ``hint * sweep``, clipped to the sweep; radius growing by ``spread``, rising by ``rise``."""
    r0, r1, r2 = p0 - c0, p1 - c1, p2 - c2
    X = r0 * v0 + r1 * v1 + r2 * v2
    Y = r0 * w0 + r1 * w1 + r2 * w2
    raw = math.atan2(Y, X)
    mid = hint * sweep
    x = raw - mid
    theta = mid + (x - _TWO_PI * np.rint(x * _INV_TWO_PI))
    lo = min(sweep, 0.0)
    hi = max(sweep, 0.0)
    h2 = X * X + Y * Y
    inside = h2 > 0.0
    if theta < lo:
        theta = lo
        inside = False
    elif theta > hi:
        theta = hi
        inside = False
    frac = theta / sweep if sweep != 0.0 else 0.0
    grow = 1.0 + frac * spread
    if inside:  # cos and sin of the point's own angle
        hr = 1.0 / math.sqrt(h2)
        c = X * hr * grow
        sn = Y * hr * grow
    else:
        c = math.cos(theta) * grow
        sn = math.sin(theta) * grow
    h = frac * rise
    e0 = r0 - v0 * c - w0 * sn - h * n0
    e1 = r1 - v1 * c - w1 * sn - h * n1
    e2 = r2 - v2 * c - w2 * sn - h * n2
    return math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)


@kernel
def _direct_replay(q0, q1, q2, L):
    """:func:`_direct` with four divisions instead of seven (``1 / q_i`` once each, then
    products): the same formula, other roundings (a few ulp).  The replay's, which
    only compares its distances with the tolerance; the selection keeps :func:`_direct`
    (the program's bytes follow its decisions)."""
    if not (q0 > 0.0 and q1 > 0.0 and q2 > 0.0):
        return math.nan, math.nan, math.nan, False
    i0, i1, i2 = 1.0 / q0, 1.0 / q1, 1.0 / q2
    r20, r21, r22 = q0 * q0, q1 * q1, q2 * q2
    B = 0.25 * (i0 * i0 + i1 * i1 + i2 * i2)
    A = 0.25 * (r20 + r21 + r22)
    disc = 0.25 - 4.0 * B * (A - L * L)
    if not disc >= 0.0:
        return math.nan, math.nan, math.nan, False
    w = (-0.5 - math.sqrt(disc)) / (2.0 * B)
    return 0.5 * (r20 + w) * i0, 0.5 * (r21 + w) * i1, 0.5 * (r22 + w) * i2, True


@entry(0, 1)
@kernel
def block_points(R, mv, L, two_step, nb):
    """Points the replay compares per block ``mv[i]`` (the chord ``R[:, mv - 1] -> R[:, mv]``):
    ``nb[i] = 2 ceil(|p1 - p0| / two_step) + 1``, at least 3 (3 where direct kinematics
    has no pose); ``p`` the ends' tool points (mm), ``two_step`` mm."""
    for i in range(mv.shape[0]):
        m = mv[i]
        a0, a1, a2, oka = _direct(R[0, m - 1], R[1, m - 1], R[2, m - 1], L)
        b0, b1, b2, okb = _direct(R[0, m], R[1, m], R[2, m], L)
        d0, d1, d2 = b0 - a0, b1 - a1, b2 - a2
        x = math.ceil(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) / two_step)
        n = 2 * np.int64(x) + 1 if oka and okb and math.isfinite(x) else 3
        nb[i] = max(n, 3)


@entry(0, 1)
@kernel
def rapid_clock(R, vmax, cum):
    """``cum`` (n,) s: ``cum[0] = 0``, ``cum[i + 1] = cum[i] + max_j |R[j, i + 1] -
    R[j, i]| / vmax[j]``, the fastest the actuator limits allow from sample to sample
    (``R`` (3, n) mm, component-first; ``vmax`` (3,) mm/s); NaN propagates as in numpy."""
    acc = 0.0
    cum[0] = 0.0
    for i in range(R.shape[1] - 1):
        m = abs(R[0, i + 1] - R[0, i]) / vmax[0]
        m = _fmax(m, abs(R[1, i + 1] - R[1, i]) / vmax[1])
        m = _fmax(m, abs(R[2, i + 1] - R[2, i]) / vmax[2])
        acc = acc + m
        cum[i + 1] = acc


@inline
def point_distance(kind, line_pack, arc_pack, L, R, a, b, lam, seg, hint, has_hint):
    """Distance (mm) from segment ``seg`` of the tool point on the joint chord
    ``R[:, a] -> R[:, b]`` at parameter ``lam`` (direct kinematics, working mode;
    ``inf`` where it has no pose).  ``hint``: the segment parameter near the point
    (arcs; 0.5 when ``has_hint`` is False)."""
    a0, a1, a2 = R[0, a], R[1, a], R[2, a]
    p0, p1, p2, ok = _direct(a0 + lam * (R[0, b] - a0), a1 + lam * (R[1, b] - a1),
                             a2 + lam * (R[2, b] - a2), L)
    return tool_distance(kind, line_pack, arc_pack, p0, p1, p2, ok, seg,
                         hint if has_hint else 0.5)


@inline
def tool_distance(kind, line_pack, arc_pack, p0, p1, p2, ok, seg, hint):
    """Distance (mm) of the tool point ``p`` (mm, in K; ``ok`` False: no pose, ``inf``)
    from segment ``seg``, as :func:`point_distance` measures it (``hint``: the segment
    parameter near the point, arcs)."""
    if not ok:
        return math.inf
    if kind[seg] != _ARC:
        return _line_distance(p0, p1, p2, line_pack[seg, 0], line_pack[seg, 1],
                              line_pack[seg, 2], line_pack[seg, 3], line_pack[seg, 4],
                              line_pack[seg, 5], line_pack[seg, 6])
    return _arc_distance(p0, p1, p2, arc_pack[seg, 0], arc_pack[seg, 1], arc_pack[seg, 2],
                         arc_pack[seg, 3], arc_pack[seg, 4], arc_pack[seg, 5], arc_pack[seg, 6],
                         arc_pack[seg, 7], arc_pack[seg, 8], arc_pack[seg, 9],
                         arc_pack[seg, 10], arc_pack[seg, 11], arc_pack[seg, 12],
                         arc_pack[seg, 13], arc_pack[seg, 14], hint)


@entry(0, 1, 2, 4, 5, 6, 7, 8, 9)
@kernel
def chord_distances(kind, line_pack, arc_pack, L, R, a, b, lam, seg, hint, has_hint):
    """:func:`point_distance` of ``k`` points: ``a, b, seg`` (k,) int64, ``lam, hint``
    (k,) float64 (``hint`` ignored unless ``has_hint``).  Returns (k,) float64 mm."""
    k = a.shape[0]
    out = np.empty(k)
    for i in range(k):
        out[i] = point_distance(kind, line_pack, arc_pack, L, R, a[i], b[i], lam[i], seg[i],
                                hint[i] if has_hint else 0.5, has_hint)
    return out


@entry(0, 1, 2, 4, 5, 6, 7, 8, 9)
@kernel
def candidate_distances(kind, line_pack, arc_pack, L, R, a, b, lam, cand_seg, cand_u):
    """:func:`chord_distances` with each point compared with the segment of its chord's
    end candidate ``cand_seg[b]``, its hint interpolated between the ends' parameters
    (``cand_u[a]`` taken as 0 when ``a`` is on an earlier segment)."""
    k = a.shape[0]
    out = np.empty(k)
    for i in range(k):
        ai, bi = a[i], b[i]
        sg = cand_seg[bi]
        ua = cand_u[ai] if cand_seg[ai] == sg else 0.0
        hn = ua + lam[i] * (cand_u[bi] - ua)
        out[i] = point_distance(kind, line_pack, arc_pack, L, R, ai, bi, lam[i], sg, hn, True)
    return out


@inline
def _cand_point(kind, line_pack, arc_pack, L, R, cand_seg, cand_u, a, b, lam):
    sg = cand_seg[b]
    ua = cand_u[a] if cand_seg[a] == sg else 0.0
    hn = ua + lam * (cand_u[b] - ua)
    return point_distance(kind, line_pack, arc_pack, L, R, a, b, lam, sg, hn, True)


@entry(0, 1, 2)
@kernel
def steps_to_measure(s, psi, d2, tol, rb, margin, out):
    """The elementary steps ``k`` (candidate ``k - 1 -> k``) whose leading-order deviation
    ``h² / 8 * psi_max * max |d2|`` (both ends' larger figures; ``h`` the step's path
    length, mm) is not below ``margin`` times its budget ``tol - rb * psi_max``, into
    ``out``; returns their count.  ``s`` (c,) mm, ``psi`` (c,), ``d2`` (3, c) 1/mm,
    component-first (``JointSamples.d2rho_ds2.T``: no copy of the stage's column-major
    array)."""
    m = 0
    prev = math.sqrt(d2[0, 0] * d2[0, 0] + d2[1, 0] * d2[1, 0] + d2[2, 0] * d2[2, 0])
    for k in range(1, s.shape[0]):
        k2 = math.sqrt(d2[0, k] * d2[0, k] + d2[1, k] * d2[1, k] + d2[2, k] * d2[2, k])
        h = s[k] - s[k - 1]
        p = _fmax(psi[k - 1], psi[k])
        pred = (h * h / 8.0) * p * _fmax(prev, k2)
        if not (pred <= margin * (tol - rb * p)):  # (NaN: measured)
            out[m] = k
            m += 1
        prev = k2
    return m


@entry(0, 1, 2, 4, 5, 6, 7, 11)
@kernel
def step_deviations(kind, line_pack, arc_pack, L, R, cand_seg, cand_u, psi, tol, rb,
                    quarters_from, steps, step_mid, dev, budget):
    """Deviation of the one-step chords ``steps[i] - 1 -> steps[i]``: the middle (also
    into ``step_mid[steps[i]]``), and where it is not within ``quarters_from`` of the
    budget the larger with the quarter points; into ``dev[i]``, the budget
    ``tol - rb * psi_max`` into ``budget[i]`` (mm)."""
    for i in range(steps.shape[0]):
        k = steps[i]
        bud = tol - rb * _fmax(psi[k - 1], psi[k])
        mid = q1 = q3 = 0.0
        for t in range(3):  # the middle, then the quarters if needed (one call site)
            if t == 1 and mid <= quarters_from * bud:
                break
            x = _cand_point(kind, line_pack, arc_pack, L, R, cand_seg, cand_u, k - 1, k,
                            0.5 if t == 0 else (0.25 if t == 1 else 0.75))
            if t == 0:
                mid = x
            elif t == 1:
                q1 = x
            else:
                q3 = x
        step_mid[k] = mid
        d = mid
        if not (mid <= quarters_from * bud):
            d = _fmax(d, _fmax(q1, q3))
        dev[i] = d
        budget[i] = bud


@inline
def _check_block(kind, line_pack, arc_pack, L, R, cand_seg, cand_u, s, psi, tol, rb, a, b):
    """One block ``a -> b`` checked at its interior candidates and the midpoints between
    them (``_selection._check_blocks``), stopping at the first point beyond its budget.
    Returns (holds, worst deviation mm, budget mm)."""
    pm = psi[a]
    for i in range(a + 1, b + 1):
        pm = _fmax(pm, psi[i])
    budget = tol - rb * pm
    span = s[b] - s[a]
    if not span > 0.0:
        span = 1.0
    worst = -math.inf
    sa = s[a]
    for j in range(2 * (b - a) - 1):
        lo = a + j // 2
        lam_hi = (s[lo + 1] - sa) / span
        if j % 2 == 1:
            lam = lam_hi
        else:
            lam = 0.5 * ((s[lo] - sa) / span + lam_hi)
        d = _cand_point(kind, line_pack, arc_pack, L, R, cand_seg, cand_u, a, b, lam)
        if not d <= budget:
            return False, d, budget
        worst = max(worst, d)
    return True, worst, budget


@entry(0, 1, 2, 3, 4, 5, 6)
@kernel
def kept_figures(a, b, rec_dev, rec_bud, s, step_mid, psi, tol, rb, dev, budget, redo):
    """The kept blocks' figures known without measuring (``_selection._kept_deviation``):
    for block ``a[i] -> b[i]`` (candidate indices) of one step of positive length, its
    step's middle ``step_mid[b]`` and the budget ``tol - rb * max(psi[a], psi[b])``;
    else what the greedy search recorded, ``rec_dev[a]``, ``rec_bud[a]`` (mm).  Into
    ``dev``, ``budget``; the blocks whose figure is NaN (not known) into ``redo``;
    returns their count.  The numpy formulas' operations (``np.maximum``)."""
    m = 0
    for i in range(a.shape[0]):
        ai, bi = a[i], b[i]
        if bi - ai == 1 and s[bi] > s[ai]:
            d = step_mid[bi]
            u = tol - rb * _fmax(psi[ai], psi[bi])
        else:
            d = rec_dev[ai]
            u = rec_bud[ai]
        dev[i] = d
        budget[i] = u
        if math.isnan(d) or math.isnan(u):
            redo[m] = i
            m += 1
    return m


@entry(0, 1, 2, 4, 5, 6, 7, 8, 11, 12)
@kernel
def block_deviations(kind, line_pack, arc_pack, L, R, cand_seg, cand_u, s, psi, tol, rb, a, b,
                     dev, budget):
    """The blocks ``a[i] -> b[i]`` checked in full at their interior candidates and the
    midpoints between them, as ``_selection._check_blocks`` does (the same points and
    arithmetic, no stop at the first point beyond the budget): the worst deviation
    (NaN if any point's is) into ``dev[i]``, the budget ``tol - rb * psi_max`` into
    ``budget[i]`` (mm)."""
    for i in range(a.shape[0]):
        ai, bi = a[i], b[i]
        pm = psi[ai]
        for k in range(ai + 1, bi + 1):
            pm = _fmax(pm, psi[k])
        span = s[bi] - s[ai]
        if not span > 0.0:
            span = 1.0
        sa = s[ai]
        worst = math.nan
        for j in range(2 * (bi - ai) - 1):
            lo = ai + j // 2
            lam_hi = (s[lo + 1] - sa) / span
            if j % 2 == 1:
                lam = lam_hi
            else:
                lam = 0.5 * ((s[lo] - sa) / span + lam_hi)
            d = _cand_point(kind, line_pack, arc_pack, L, R, cand_seg, cand_u, ai, bi, lam)
            worst = d if j == 0 else _fmax(worst, d)
        dev[i] = worst
        budget[i] = tol - rb * pm


@entry(0, 1, 2, 4, 5, 6, 7, 8, 11, 12)
@kernel
def greedy(kind, line_pack, arc_pack, L, R, cand_seg, cand_u, s, psi, tol, rb,
           ba, bb, whole_first, mark, rec_dev, rec_bud):
    """Greedy selection over the chunks ``ba[i] -> bb[i]`` (candidate indices), in place.

    The search of ``_selection._greedy``, one chunk after the other (the chunks are
    independent): from the current point, try the previous block's length (a chunk of
    at most ``whole_first`` steps whole, first), grow by half while the block holds,
    then bisect; a test is first made at the chord's middle against the looser budget
    of its two ends.  Sets ``mark`` (c,) bool at the kept candidates and, per
    candidate ``a`` starting a kept block longer than one step, ``rec_dev`` /
    ``rec_bud`` (c,) float64 mm: the worst deviation and budget measured by the
    search's last successful test of that block (the chunk ends included).
    Budget of a block: ``tol - rb * psi_max`` (mm).
    """
    for i in range(ba.shape[0]):
        cur, end = ba[i], bb[i]
        mark[cur] = True
        mark[end] = True
        guess = end - cur if end - cur <= whole_first else 1
        lo, hi, fresh = 1, -1, True
        while end - cur > 1:
            rem = end - cur
            if fresh:
                t = max(guess, 2)
            elif hi < 0:
                t = lo + max(lo // 2, 1)
            else:
                t = (lo + hi) // 2
            t = min(t, rem)
            a, b = cur, cur + t
            # the test at the chord's middle (against its ends' looser budget), then, if it
            # passes, _check_block's points (one call site of the distance)
            good = True
            budget = 0.0
            worst = -math.inf
            span = 1.0
            sa = s[a]
            for j in range(-1, 2 * (b - a) - 1):
                if j < 0:
                    lam = 0.5
                else:
                    lo_j = a + j // 2
                    lam_hi = (s[lo_j + 1] - sa) / span
                    if j % 2 == 1:
                        lam = lam_hi
                    else:
                        lam = 0.5 * ((s[lo_j] - sa) / span + lam_hi)
                d = _cand_point(kind, line_pack, arc_pack, L, R, cand_seg, cand_u, a, b, lam)
                if j < 0:
                    if not d <= tol - rb * _fmax(psi[a], psi[b]):
                        good = False
                        break
                    pm = psi[a]
                    for q in range(a + 1, b + 1):
                        pm = _fmax(pm, psi[q])
                    budget = tol - rb * pm
                    span = s[b] - s[a]
                    if not span > 0.0:
                        span = 1.0
                elif not d <= budget:
                    good = False
                    break
                else:
                    worst = max(worst, d)
            if good:
                rec_dev[a] = worst
                rec_bud[a] = budget
            if good:
                lo = max(lo, t)
            else:
                hi = t
            fresh = False
            if hi == lo + 1 or lo >= rem:
                cur += lo
                mark[cur] = True
                guess = lo
                lo, hi, fresh = 1, -1, True


@inline
def _seek(key_seg, xs, at):
    """``np.searchsorted(key_seg, xs)`` (sorted ``key_seg``; the first index whose key is
    not below ``xs``), searched from ``at`` forward (the replay's times grow along a
    program) unless ``xs`` lies before ``key_seg[at - 1]`` or is NaN."""
    nks = key_seg.shape[0]
    if math.isnan(xs) or at > nks or (at > 0 and key_seg[at - 1] >= xs):
        return np.searchsorted(key_seg, xs)
    while at < nks and key_seg[at] < xs:
        at += 1
    return at


@inline
def _block_scan(kind, line_pack, arc_pack, L, R, m_, n_, off_, k_, tb_, te_, run_, key_seg, big,
                run_lo, run_hi, R0, width, seg_ids, near_tol, raw_, before_, has_before_):
    """The replay's points of one block (the chord ``R[:, m_ - 1] -> R[:, m_]``): ``k_``
    points at the parameters ``(j + off_) / n_``, ``j = 0 .. k_ - 1`` (``off_ = 0.5``,
    ``k_ = n_``: the midpoints of ``n_`` equal steps; ``off_ = 1``, ``k_ = n_ - 1``: the
    interior points of a grid of ``n_`` steps), each compared with the segment of its
    run ``run_`` whose time window holds its time (``tb_ + lam (te_ - tb_)``, s), and
    where that distance exceeds ``near_tol`` with the two neighbouring segments too (the
    nearest counts).

    Returns the largest distance (mm; NaN if any is NaN); the largest
    ``|d[j - 1] - 2 d[j] + d[j + 1]|`` over consecutive values of the sequence
    ``before_`` (when ``has_before_``: the distance at the block's start), then the
    points (mm; inf when a distance is not finite, 0 for fewer than three values); the
    last point's place in ``key_seg`` (:func:`_seek` from ``raw_``, the place of an
    earlier time); the sequence's last two values and its length (for the caller's
    value after it).  (The names end in ``_``: inlined into kernels whose own names
    they must not meet.)"""
    lo_, hi_ = run_lo[run_], run_hi[run_]
    shift_ = run_ * big
    span_ = te_ - tb_
    worst_ = -math.inf
    d2_ = 0.0
    dm2_ = 0.0
    dm1_ = before_
    cnt_ = 1 if has_before_ else 0
    if has_before_ and not math.isfinite(before_):
        d2_ = math.inf
    for j_ in range(k_):
        lam_ = (j_ + off_) / n_
        tq_ = tb_ + lam_ * span_
        a0_, a1_, a2_ = R[0, m_ - 1], R[1, m_ - 1], R[2, m_ - 1]
        p0_, p1_, p2_, ok_ = _direct_replay(a0_ + lam_ * (R[0, m_] - a0_),
                                            a1_ + lam_ * (R[1, m_] - a1_),
                                            a2_ + lam_ * (R[2, m_] - a2_), L)
        d_, raw_ = _run_distance(kind, line_pack, arc_pack, p0_, p1_, p2_, ok_, tq_, shift_,
                                 raw_, lo_, hi_, key_seg, R0, width, seg_ids, near_tol)
        if d_ > worst_ or math.isnan(d_):
            worst_ = d_
        if cnt_ >= 2:
            c_ = abs(dm2_ - 2.0 * dm1_ + d_)
            if not c_ <= d2_:  # (NaN or inf: no bound)
                d2_ = c_ if math.isfinite(c_) else math.inf
        elif not math.isfinite(d_):
            d2_ = math.inf
        dm2_, dm1_ = dm1_, d_
        cnt_ += 1
    if not math.isfinite(worst_) and k_ > 0:
        d2_ = math.inf
    return worst_, d2_, raw_, dm2_, dm1_, cnt_


@entry(0, 1, 2, 4, 5, 6, 7, 8, 9, 10, 12, 13, 14, 15, 16)
@kernel
def replay_blocks(kind, line_pack, arc_pack, L, R, mv, nb, tb, te, mv_run, key_seg, big,
                  run_lo, run_hi, R0, width, seg_ids, near_tol, out):
    """Largest distance from the path of each block ``mv[i]`` (move index; the chord
    ``R[:, mv - 1] -> R[:, mv]``), written to ``out[i]`` (mm).

    The points are the midpoints of ``nb[i]`` equal parameter steps; each is compared
    with the segment of its run (``mv_run``) whose time window holds its time
    (``tb + lam (te - tb)``, searched in ``key_seg``: the windows' ends shifted by
    ``run * big``), at the parameter its time gives in that window (``R0``,
    ``width``); where that distance exceeds ``near_tol`` also with the two
    neighbouring segments of the run at their near ends, and the nearest counts
    (``replay._replay_points``).
    """
    at = 0
    for i in range(mv.shape[0]):
        res = _block_scan(kind, line_pack, arc_pack, L, R, mv[i], nb[i], 0.5, nb[i], tb[i],
                          te[i], mv_run[i], key_seg, big, run_lo, run_hi, R0, width, seg_ids,
                          near_tol, at, 0.0, False)
        out[i] = res[0]
        at = res[2]


@inline
def _run_distance(kind, line_pack, arc_pack, p0r, p1r, p2r, okr, tqr, shiftr, rawr, lor, hir,
                  key_seg, R0, width, seg_ids, near_tol):
    """Distance (mm) of the tool point ``p`` (mm, in K; ``okr`` False: no pose, ``inf``)
    at time ``tqr`` (s) from the segment of its run (rows ``lor .. hir`` of ``key_seg``,
    whose keys are the windows' ends shifted by ``shiftr``) whose time window holds it, at
    the parameter its time gives there (``R0``, ``width``); where that distance exceeds
    ``near_tol`` also from the two neighbouring segments at their near ends, and the
    nearest counts.  Returns it and the place in ``key_seg`` (:func:`_seek` from
    ``rawr``, the place of an earlier time).  (The names end in ``r``: inlined into
    kernels whose own names they must not meet.)"""
    rawr = _seek(key_seg, tqr + shiftr, rawr)
    posr = rawr
    if posr < lor:
        posr = lor
    elif posr > hir:
        posr = hir
    ur = (tqr - R0[posr]) / width[posr]
    if ur < 0.0:
        ur = 0.0
    elif ur > 1.0:
        ur = 1.0
    dr = math.inf
    for tr in range(3):  # (one call site: the distance's code once in the kernel)
        if tr == 0:
            pr, hr = posr, ur
        elif not dr > near_tol:
            break
        elif tr == 1:
            pr, hr = max(posr - 1, lor), 1.0
        else:
            pr, hr = min(posr + 1, hir), 0.0
        xr = tool_distance(kind, line_pack, arc_pack, p0r, p1r, p2r, okr, seg_ids[pr], hr)
        dr = xr if tr == 0 else min(dr, xr)
    return dr, rawr


@inline
def _end_distance(kind, line_pack, arc_pack, p0e, p1e, p2e, oke, tqe, rune, key_seg, big,
                  run_lo, run_hi, R0, width, seg_ids, near_tol, rawe):
    """:func:`_block_scan`'s distance of a block's end, the tool point ``p`` (mm; ``oke``
    False: no pose) at time ``tqe`` (s): :func:`_run_distance` in its run ``rune``."""
    return _run_distance(kind, line_pack, arc_pack, p0e, p1e, p2e, oke, tqe, rune * big, rawe,
                         run_lo[rune], run_hi[rune], key_seg, R0, width, seg_ids, near_tol)


@entry(0, 1, 2, 4, 5, 6, 7, 8, 9, 11, 12, 13, 14, 15)
@kernel
def replay_screen(kind, line_pack, arc_pack, L, R, mv, tb, te, mv_run, key_seg, big, run_lo,
                  run_hi, R0, width, seg_ids, near_tol, two_dense, two_screen, tol, dev, est,
                  nd, redo):
    """The replay's first pass over the blocks ``mv[i]`` (see :func:`replay_blocks`).

    Every block is measured at its end, and at its start unless that is the end of
    the block before (``mv[i] - 1 == mv[i - 1]``, measured there): the tool points of
    the words (direct kinematics, :func:`_direct_replay`).  From them (``ell`` their
    distance, mm) the dense count
    ``nd[i] = 2 ceil(ell / two_dense) + 1`` (at least 3; 3 where an end has no pose),
    :func:`block_points`' figure, and the screening grid of ``2 k`` equal steps,
    ``k = max(1, ceil(ell / two_screen))``.  When its ``2 k - 1`` interior points are
    fewer than ``nd`` (and ``two_screen > 0``: 0 turns the screening off) the block is
    measured there, and its largest distance anywhere is
    estimated as the largest distance of the grid (its ends included) plus an eighth of
    the largest second difference ``|d[j - 1] - 2 d[j] + d[j + 1]|`` along it (exact for
    a distance quadratic in the parameter: the maximum lies within half a step of a
    grid point), into ``est[i]``; ``redo[i]`` is True when that estimate is not within
    ``tol`` (mm): the caller measures those blocks again at their ``nd`` midpoints.
    Otherwise the block is measured at its ``nd`` midpoints (``est[i] = dev[i]``).
    ``dev[i]``: the largest distance measured (mm).  Returns the number of points
    measured.
    """
    total = 0
    prev = -2
    a0 = a1 = a2 = b0 = b1 = b2 = 0.0
    oka = okb = False
    last_end = 0.0
    at = 0  # the place of the last time in key_seg
    for i in range(mv.shape[0]):
        m = mv[i]
        joined = m - 1 == prev  # the last block's end is this one's start
        if joined:  # its tool point is known
            a0, a1, a2, oka = b0, b1, b2, okb
        else:
            a0, a1, a2, oka = _direct_replay(R[0, m - 1], R[1, m - 1], R[2, m - 1], L)
        b0, b1, b2, okb = _direct_replay(R[0, m], R[1, m], R[2, m], L)
        prev = m
        e0, e1, e2 = b0 - a0, b1 - a1, b2 - a2
        ell = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        fine = math.ceil(ell / two_dense)
        count = 2 * np.int64(fine) + 1 if oka and okb and math.isfinite(fine) else 3
        count = max(count, 3)
        nd[i] = count
        coarse = math.ceil(ell / two_screen)
        k = np.int64(coarse) if oka and okb and math.isfinite(coarse) else 1
        k = max(k, 1)
        if joined:
            d_start = last_end
        else:
            d_start, at = _end_distance(kind, line_pack, arc_pack, a0, a1, a2, oka, tb[i],
                                        mv_run[i], key_seg, big, run_lo, run_hi, R0, width,
                                        seg_ids, near_tol, at)
            total += 1
        screened = two_screen > 0.0 and 2 * k - 1 < count
        if screened:  # the grid's interior points, after the start
            steps, off, npts, before = 2 * k, 1.0, 2 * k - 1, d_start
        else:  # the dense midpoints
            steps, off, npts, before = count, 0.5, count, 0.0
        worst, d2, at, dm2, dm1, _ = _block_scan(  # (screened: 2 values or more)
            kind, line_pack, arc_pack, L, R, m, steps, off, npts, tb[i], te[i], mv_run[i],
            key_seg, big, run_lo, run_hi, R0, width, seg_ids, near_tol, at, before, screened)
        total += npts
        d_end, at = _end_distance(kind, line_pack, arc_pack, b0, b1, b2, okb, te[i], mv_run[i],
                                  key_seg, big, run_lo, run_hi, R0, width, seg_ids, near_tol, at)
        total += 1
        last_end = d_end
        worst = _fmax(worst, _fmax(d_start, d_end))
        dev[i] = worst
        if screened:
            c = abs(dm2 - 2.0 * dm1 + d_end)  # (the grid's last second difference)
            if not c <= d2:
                d2 = c if math.isfinite(c) else math.inf
            e = worst + 0.125 * d2
            est[i] = e
            redo[i] = not (e <= tol)
        else:
            est[i] = worst
            redo[i] = False
    return total


# -- threads ------------------------------------------------------------------------------
#: below this much work (points or steps) a kernel runs on the calling thread alone
_MIN_SHARED_WORK = 40_000
_POOL = None  # (executor, pid of the process that made it)


def share_out(fn, n: int, weight=None) -> None:
    """Run ``fn(i, j)`` over ``[0, n)`` cut into one contiguous part per thread
    (``numba.get_num_threads()``, which :func:`orthopost._jit.set_threads` bounds),
    the parts of about equal ``weight`` ((n,) work per item; default 1 each).

    ``fn`` calls a ``nogil`` kernel writing disjoint parts of its outputs, so the
    parts run at once on several cores; small work stays on the calling thread.
    """
    import numba

    global _POOL
    threads = min(int(numba.get_num_threads()), 2)
    w = np.ones(n) if weight is None else np.asarray(weight, np.float64)
    total = float(w.sum()) if n else 0.0
    if threads < 2 or n < 2 or total < _MIN_SHARED_WORK:
        fn(0, n)
        return
    cum = np.cumsum(w)
    cuts = [0] + [int(np.searchsorted(cum, total * k / threads)) for k in range(1, threads)]
    cuts = sorted({min(max(c, 0), n) for c in [*cuts, n]})
    if _POOL is None or _POOL[1] != os.getpid():  # (a forked child has not its threads)
        from concurrent.futures import ThreadPoolExecutor

        _POOL = (ThreadPoolExecutor(max_workers=2, thread_name_prefix="orthopost-program"),
                 os.getpid())
    futures = [_POOL[0].submit(fn, i, j) for i, j in itertools.pairwise(cuts)]
    for f in futures:
        f.result()


@entry(0, 1, 2, 3)
@kernel
def block_clocks(dur, motion, mv_run, run_len_seg, tb, te):
    """The replay's block clocks: start and end time (s) of each motion block
    ``motion[k]`` (indices into ``dur`` (b,) s, all blocks, dwells included) relative to
    the start of its run ``mv_run[k]`` (the blocks' times summed in order, as
    ``np.cumsum``), each run's clock then scaled so that it lasts ``run_len_seg[run]``
    (unless it lasts no positive time) -- ``replay.replay``'s former numpy formulas,
    operation for operation.  Into ``tb``, ``te`` (k,)."""
    nm = motion.shape[0]
    acc = 0.0
    k = 0
    run = -1
    base = 0.0
    for i in range(dur.shape[0]):
        if k >= nm:
            break
        acc = dur[i] if i == 0 else acc + dur[i]  # t_end[i]
        if motion[k] == i:
            beg = acc - dur[i]
            if mv_run[k] != run:
                run = mv_run[k]
                base = beg
            tb[k] = beg - base
            te[k] = acc - base
            k += 1
    k = 0
    while k < nm:  # per run: scaled to the toolpath's length of the run
        r = mv_run[k]
        j = k
        while j + 1 < nm and mv_run[j + 1] == r:
            j += 1
        length = te[j]
        scale = run_len_seg[r] / length if length > 0.0 else 1.0
        for q in range(k, j + 1):
            tb[q] = tb[q] * scale
            te[q] = te[q] * scale
        k = j + 1


@entry(0, 1, 2, 4)
@kernel
def feed_ratios(drho, dur, feed, slack, vmax, limit, util, over):
    """Velocity check of the feed blocks ``feed`` (indices into ``drho`` (b, 3) mm and
    ``dur`` (b,) s): each actuator's slope less the words' rounding ``slack`` (mm), over
    its limit ``vmax`` (3,) mm/s.  ``util`` (3,): the largest ratio per actuator (NaN
    propagates); ``over``: the positions in ``feed`` of the blocks whose largest ratio
    exceeds ``limit``; returns their count."""
    for j in range(3):
        util[j] = -math.inf
    m = 0
    for i in range(feed.shape[0]):
        k = feed[i]
        row = -math.inf
        for j in range(3):
            r = _fmax(abs(drho[k, j]) - slack, 0.0) / dur[k] / vmax[j]
            util[j] = _fmax(util[j], r)
            row = _fmax(row, r)
        if row > limit:
            over[m] = i
            m += 1
    return m
