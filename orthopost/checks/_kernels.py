"""The checks' compiled screens: each check's limits and the runs of its flagged samples
in one pass.

A check compares every sample with its limits and groups the flagged samples into
runs, one diagnostic per run (:func:`orthopost._runs.runs`: a maximal stretch of
consecutive flagged samples of one segment, reported at its worst sample).  In numpy
that was a dozen passes over (n, 3) arrays per check, then a sort of the flagged
samples per code.  These kernels do both in one pass per check: per sample, the flag of
each limit (the same comparisons as the numpy masks), the badness -- the worst over
the three actuators, NaN ignored as ``np.fmax`` ignores it, -inf where all three are
NaN -- only where the sample is flagged (it is read nowhere else), and the run
bookkeeping.  Nothing of size n is written.

Every screen fills, for its ``q`` codes, ``runs`` (q, 3, cap) int64 (first, last and
worst sample of each of the first ``cap`` runs, in order), ``values`` (q, cap) float64
(the badness at each worst sample) and ``count`` (q,) int64 (how many runs in all, also
beyond ``cap``).  The worst sample of a run is the first one of largest badness, a
non-finite badness counting as +inf (``_runs.runs``' rule).  Arrays are (n, 3) or (n,)
float64 in any layout.  Compiled by :func:`orthopost._jit.kernel`; each check imports
this module inside its function.
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel


@kernel
def _fmax(a, b):
    """np.fmax of two floats: the other one where one is NaN."""
    if a != a:
        return b
    if b != b:
        return a
    return a if a >= b else b


@kernel
def _maximum(a, b):
    """np.maximum of two floats: NaN if either is NaN."""
    if a != a or b != b:
        return a + b
    return a if a >= b else b


@kernel
def _worst(a, b, c):
    """per_axis's worst of three: fmax, and -inf where all three are NaN."""
    w = _fmax(_fmax(a, b), c)
    return -np.inf if w != w else w


@kernel
def _step(k, flag, b, same_segment, run):
    """Sample ``k``'s part in the runs of one code (call it where ``flag`` or a run is open):
    ``b`` its badness (read only where flagged), ``same_segment`` whether sample k-1 is of
    k's segment.  ``run`` is the code's open run: (open, first sample, largest badness so
    far with non-finite as +inf, the first sample with it, that sample's badness as it is).
    Returns the run after sample ``k`` and whether ``run`` ended at k - 1 (scalars only:
    a call with arrays would count their references on every sample)."""
    is_open, first, key, worst, value = run
    if flag and is_open and same_segment:
        bb = b if np.isfinite(b) else np.inf
        if bb > key:
            return (True, first, bb, k, b), False
        return run, False
    if flag:
        return (True, k, b if np.isfinite(b) else np.inf, k, b), is_open
    return (False, first, key, worst, value), is_open


@kernel
def _record(q, run, last, runs, values, count):
    """Count the run of code ``q`` that ended at sample ``last``; keep it if fewer than cap are."""
    c = count[q]
    if c < runs.shape[2]:
        runs[q, 0, c] = run[1]
        runs[q, 1, c] = last
        runs[q, 2, c] = run[3]
        values[q, c] = run[4]
    count[q] = c + 1


#: no open run
_NONE = (False, 0, 0.0, 0, 0.0)

#: samples per block of the screens' pre-pass: a block where no sample is flagged and no
#: run is open is skipped after one branch-free pass over it
BLOCK = 128


@kernel
def _reach_hits(rho, ne, det, reachable, lo, hi, tol, serial_margin, parallel_margin, b0, b1):
    """How many samples of [b0, b1) reach_screen flags for any code (its flags, branch-free:
    ``fl(max(u, v) - t) > 0`` iff ``u > t`` or ``v > t``, NaN comparing false as there)."""
    c = 0
    for k in range(b0, b1):
        ok = reachable[k]
        f = not ok
        for i in range(3):
            r = rho[k, i]
            f = f | (ok & (((r - hi[i]) > tol[i]) | ((lo[i] - r) > tol[i])
                           | (serial_margin > ne[k, i])))
        f = f | (ok & (abs(det[k]) < parallel_margin))
        c += f
    return c


@kernel
def _conditioning_hits(psi, kappa, alpha, reachable, psi_min, psi_max, r, kappa_above,
                       alpha_above, b0, b1):
    """How many samples of [b0, b1) conditioning_screen flags for any code."""
    c = 0
    for k in range(b0, b1):
        f = ((psi_min / psi[k, 0]) > r) | ((psi[k, 2] / psi_max) > r) | (kappa[k] > kappa_above)
        f = f | (abs(alpha[k, 0]) > alpha_above) | (abs(alpha[k, 1]) > alpha_above)
        f = f | (abs(alpha[k, 2]) > alpha_above)
        c += reachable[k] & f
    return c


@kernel
def _utilisation_hits(rate, limit, reachable, above, b0, b1):
    """How many samples of [b0, b1) utilisation_screen flags."""
    c = 0
    for k in range(b0, b1):
        f = ((abs(rate[k, 0]) / limit[0]) > above) | ((abs(rate[k, 1]) / limit[1]) > above)
        f = f | ((abs(rate[k, 2]) / limit[2]) > above)
        c += reachable[k] & f
    return c


@kernel
def _stress_hits(stress, buckling_margin, reachable, stress_above, margin_below, b0, b1):
    """How many samples of [b0, b1) stress_screen flags (``-worst(-m_i) < below`` iff some
    ``m_i < below``)."""
    c = 0
    for k in range(b0, b1):
        f = False
        for i in range(3):
            f = f | (stress[k, i] > stress_above) | (buckling_margin[k, i] < margin_below)
        c += reachable[k] & f
    return c



@kernel
def reach_screen(radicand, rho, ne, det, reachable, segment, L, lo, hi, tol, serial_margin,
                 parallel_margin, runs, values, count):
    """RC001-RC004 (q = 4).  L mm; lo, hi (3,) mm, the stroke's ends; tol (3,) mm;
    serial_margin and parallel_margin the RC003 / RC004 limits.  Flags and badness:
    RC001 not reachable, the worst ``sqrt(max(L² - radicand_i, 0)) - L``; RC002
    reachable and over > 0 with over the worst ``max(rho_i - hi_i, lo_i - rho_i) - tol_i``;
    RC003 reachable and lack > 0 with lack the worst ``serial_margin - ne_i``; RC004
    reachable and ``|det| < parallel_margin``, badness ``-|det|``."""
    L2 = L * L
    count[:] = 0
    r0 = r1 = r2 = r3 = _NONE
    n = radicand.shape[0]
    for b0 in range(0, n, BLOCK):
        b1 = min(b0 + BLOCK, n)
        if not (r0[0] or r1[0] or r2[0] or r3[0]) and _reach_hits(
                rho, ne, det, reachable, lo, hi, tol, serial_margin, parallel_margin,
                b0, b1) == 0:
            continue
        r0, r1, r2, r3 = _reach_block(radicand, rho, ne, det, reachable, segment, L2, L, lo,
                                      hi, tol, serial_margin, parallel_margin, runs, values,
                                      count, b0, b1, r0, r1, r2, r3)
    if r0[0]:
        _record(0, r0, n - 1, runs, values, count)
    if r1[0]:
        _record(1, r1, n - 1, runs, values, count)
    if r2[0]:
        _record(2, r2, n - 1, runs, values, count)
    if r3[0]:
        _record(3, r3, n - 1, runs, values, count)


@kernel
def _reach_block(radicand, rho, ne, det, reachable, segment, L2, L, lo, hi, tol,
                 serial_margin, parallel_margin, runs, values, count, b0, b1, r0, r1, r2, r3):
    """reach_screen's samples [b0, b1), one by one; returns the open runs after them."""
    for k in range(b0, b1):
        same = k > 0 and segment[k] == segment[k - 1]
        ok = reachable[k]
        if not ok or r0[0]:
            excess = 0.0
            if not ok:
                excess = _worst(np.sqrt(_maximum(L2 - radicand[k, 0], 0.0)) - L,
                                np.sqrt(_maximum(L2 - radicand[k, 1], 0.0)) - L,
                                np.sqrt(_maximum(L2 - radicand[k, 2], 0.0)) - L)
            nxt, ended = _step(k, not ok, excess, same, r0)
            if ended:
                _record(0, r0, k - 1, runs, values, count)
            r0 = nxt
        w = _worst(_maximum(rho[k, 0] - hi[0], lo[0] - rho[k, 0]) - tol[0],
                   _maximum(rho[k, 1] - hi[1], lo[1] - rho[k, 1]) - tol[1],
                   _maximum(rho[k, 2] - hi[2], lo[2] - rho[k, 2]) - tol[2])
        f = ok and w > 0.0
        if f or r1[0]:
            nxt, ended = _step(k, f, w, same, r1)
            if ended:
                _record(1, r1, k - 1, runs, values, count)
            r1 = nxt
        w = _worst(serial_margin - ne[k, 0], serial_margin - ne[k, 1], serial_margin - ne[k, 2])
        f = ok and w > 0.0
        if f or r2[0]:
            nxt, ended = _step(k, f, w, same, r2)
            if ended:
                _record(2, r2, k - 1, runs, values, count)
            r2 = nxt
        d = abs(det[k])
        f = ok and d < parallel_margin
        if f or r3[0]:
            nxt, ended = _step(k, f, -d, same, r3)
            if ended:
                _record(3, r3, k - 1, runs, values, count)
            r3 = nxt
    return r0, r1, r2, r3


@kernel
def conditioning_screen(psi, kappa, alpha, reachable, segment, psi_min, psi_max, r,
                        kappa_above, alpha_above, runs, values, count):
    """CN001-CN003 (q = 3), each with reachable: CN001 bad > r with bad =
    fmax(psi_min / psi_1, psi_3 / psi_max); CN002 kappa > kappa_above (badness kappa);
    CN003 the worst |alpha_i| (rad) > alpha_above."""
    count[:] = 0
    r0 = r1 = r2 = _NONE
    n = psi.shape[0]
    for b0 in range(0, n, BLOCK):
        b1 = min(b0 + BLOCK, n)
        if not (r0[0] or r1[0] or r2[0]) and _conditioning_hits(
                psi, kappa, alpha, reachable, psi_min, psi_max, r, kappa_above, alpha_above,
                b0, b1) == 0:
            continue
        r0, r1, r2 = _conditioning_block(psi, kappa, alpha, reachable, segment, psi_min,
                                         psi_max, r, kappa_above, alpha_above, runs, values,
                                         count, b0, b1, r0, r1, r2)
    if r0[0]:
        _record(0, r0, n - 1, runs, values, count)
    if r1[0]:
        _record(1, r1, n - 1, runs, values, count)
    if r2[0]:
        _record(2, r2, n - 1, runs, values, count)


@kernel
def _conditioning_block(psi, kappa, alpha, reachable, segment, psi_min, psi_max, r,
                        kappa_above, alpha_above, runs, values, count, b0, b1, r0, r1, r2):
    """conditioning_screen's samples [b0, b1), one by one; returns the open runs after them."""
    for k in range(b0, b1):
        same = k > 0 and segment[k] == segment[k - 1]
        ok = reachable[k]
        b = _fmax(psi_min / psi[k, 0], psi[k, 2] / psi_max)
        f = ok and b > r
        if f or r0[0]:
            nxt, ended = _step(k, f, b, same, r0)
            if ended:
                _record(0, r0, k - 1, runs, values, count)
            r0 = nxt
        kp = kappa[k]
        f = ok and kp > kappa_above
        if f or r1[0]:
            nxt, ended = _step(k, f, kp, same, r1)
            if ended:
                _record(1, r1, k - 1, runs, values, count)
            r1 = nxt
        a = _worst(abs(alpha[k, 0]), abs(alpha[k, 1]), abs(alpha[k, 2]))
        f = ok and a > alpha_above
        if f or r2[0]:
            nxt, ended = _step(k, f, a, same, r2)
            if ended:
                _record(2, r2, k - 1, runs, values, count)
            r2 = nxt
    return r0, r1, r2


@kernel
def utilisation_screen(rate, limit, reachable, segment, above, runs, values, count):
    """AV001 / AV002 (q = 1): reachable and util > above, util = worst |rate_i| / limit_i."""
    count[:] = 0
    r0 = _NONE
    n = rate.shape[0]
    for b0 in range(0, n, BLOCK):
        b1 = min(b0 + BLOCK, n)
        if not r0[0] and _utilisation_hits(rate, limit, reachable, above, b0, b1) == 0:
            continue
        r0, = _utilisation_block(rate, limit, reachable, segment, above, runs, values, count,
                                 b0, b1, r0)
    if r0[0]:
        _record(0, r0, n - 1, runs, values, count)


@kernel
def _utilisation_block(rate, limit, reachable, segment, above, runs, values, count, b0, b1, r0):
    """utilisation_screen's samples [b0, b1), one by one; returns the open runs after them."""
    for k in range(b0, b1):
        u = _worst(abs(rate[k, 0]) / limit[0], abs(rate[k, 1]) / limit[1],
                   abs(rate[k, 2]) / limit[2])
        f = reachable[k] and u > above
        if f or r0[0]:
            same = k > 0 and segment[k] == segment[k - 1]
            nxt, ended = _step(k, f, u, same, r0)
            if ended:
                _record(0, r0, k - 1, runs, values, count)
            r0 = nxt
    return r0,


@kernel
def stress_screen(stress, buckling_margin, reachable, segment, stress_above, margin_below,
                  runs, values, count):
    """BS001 / BS002 (q = 2), with reachable: BS001 the worst stress > stress_above;
    BS002 -lack < margin_below, lack = the worst -buckling_margin_i (its badness)."""
    count[:] = 0
    r0 = r1 = _NONE
    n = stress.shape[0]
    for b0 in range(0, n, BLOCK):
        b1 = min(b0 + BLOCK, n)
        if not (r0[0] or r1[0]) and _stress_hits(stress, buckling_margin, reachable,
                                                 stress_above, margin_below, b0, b1) == 0:
            continue
        r0, r1 = _stress_block(stress, buckling_margin, reachable, segment, stress_above,
                               margin_below, runs, values, count, b0, b1, r0, r1)
    if r0[0]:
        _record(0, r0, n - 1, runs, values, count)
    if r1[0]:
        _record(1, r1, n - 1, runs, values, count)


@kernel
def _stress_block(stress, buckling_margin, reachable, segment, stress_above,
                  margin_below, runs, values, count, b0, b1, r0, r1):
    """stress_screen's samples [b0, b1), one by one; returns the open runs after them."""
    for k in range(b0, b1):
        same = k > 0 and segment[k] == segment[k - 1]
        ok = reachable[k]
        s = _worst(stress[k, 0], stress[k, 1], stress[k, 2])
        f = ok and s > stress_above
        if f or r0[0]:
            nxt, ended = _step(k, f, s, same, r0)
            if ended:
                _record(0, r0, k - 1, runs, values, count)
            r0 = nxt
        b = _worst(-buckling_margin[k, 0], -buckling_margin[k, 1], -buckling_margin[k, 2])
        f = ok and -b < margin_below
        if f or r1[0]:
            nxt, ended = _step(k, f, b, same, r1)
            if ended:
                _record(1, r1, k - 1, runs, values, count)
            r1 = nxt
    return r0, r1

