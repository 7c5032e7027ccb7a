"""The streamed run's compiled kernels: a chunk's peak actuator rates and report extrema.

:func:`extrema_into` gives the JSON report's extrema of a chunk in one pass (the
values of ``outputs.report.extrema``, NaN-aware minima and maxima);
:func:`rate_peaks` is ``orthopost.timing.verify.finite_differences`` followed by the
peak of each rate's magnitude per actuator, in one pass and without the three
rate arrays: the same differences and divisions in the same order (so the same
values), reduced as ``np.fmax.reduce`` reduces (NaN ignored).  Compiled by
:func:`orthopost._jit.kernel`; imported lazily by ``_stream_run._peaks`` and
``_stream_run._extrema_of``.
"""

from __future__ import annotations

import numpy as np

from ._jit import kernel


@kernel
def _fmax(a, b):
    if a != a:
        return b
    if b != b:
        return a
    return a if a >= b else b


@kernel
def rate_peaks(rho, dt, out):
    """Peak |velocity|, |acceleration|, |jerk| of ``rho(t)`` per actuator.

    rho : (n, 3) mm (any layout; NaN where unreachable), n >= 2
    dt : (n-1,) s, motion time of each step
    out : (3, 3) float64, rows velocity, acceleration, jerk; columns the actuators
        (NaN where every value is NaN, as ``np.fmax.reduce``)

    ``v_k = (rho[k+1] - rho[k]) / dt_k``; ``a_k = (v_k - v_{k-1}) / (0.5 (dt_{k-1} + dt_k))``
    at samples 1 .. n-2 (0 at the ends); ``j_k = (a_{k+1} - a_k) / ((dt_{k-1} + dt_k +
    dt_{k+1}) / 3)`` on steps 1 .. n-3 (0 on the first and last).  One pass over the steps
    for the three actuators together (each step's denominators formed once, three
    independent chains of divisions in flight).
    """
    n = rho.shape[0]
    nan = np.nan
    pv0 = pv1 = pv2 = nan
    pa0 = pa1 = pa2 = 0.0  # the zero accelerations (jerks) at the ends take part
    pj0 = pj1 = pj2 = 0.0
    v0 = v1 = v2 = 0.0
    a0 = a1 = a2 = 0.0
    r0, r1, r2 = rho[0, 0], rho[0, 1], rho[0, 2]
    for k in range(n - 1):
        s0, s1, s2 = rho[k + 1, 0], rho[k + 1, 1], rho[k + 1, 2]
        d = dt[k]
        w0, w1, w2 = (s0 - r0) / d, (s1 - r1) / d, (s2 - r2) / d
        pv0, pv1, pv2 = _fmax(pv0, abs(w0)), _fmax(pv1, abs(w1)), _fmax(pv2, abs(w2))
        if k >= 1:
            h = 0.5 * (dt[k - 1] + d)
            b0, b1, b2 = (w0 - v0) / h, (w1 - v1) / h, (w2 - v2) / h  # at sample k
            pa0, pa1, pa2 = _fmax(pa0, abs(b0)), _fmax(pa1, abs(b1)), _fmax(pa2, abs(b2))
            if k >= 2:  # jerk on step k - 1, from the accelerations at k - 1 and k
                g = ((dt[k - 2] + dt[k - 1]) + d) / 3.0
                pj0 = _fmax(pj0, abs((b0 - a0) / g))
                pj1 = _fmax(pj1, abs((b1 - a1) / g))
                pj2 = _fmax(pj2, abs((b2 - a2) / g))
            a0, a1, a2 = b0, b1, b2
        v0, v1, v2 = w0, w1, w2
        r0, r1, r2 = s0, s1, s2
    out[0, 0], out[0, 1], out[0, 2] = pv0, pv1, pv2
    out[1, 0], out[1, 1], out[1, 2] = pa0, pa1, pa2
    out[2, 0], out[2, 1], out[2, 2] = pj0, pj1, pj2


@kernel
def _nmax(acc, x):
    """max(acc, x) skipping NaN (acc NaN: none yet)."""
    if x != x:
        return acc
    if acc != acc or x > acc:
        return x
    return acc


@kernel
def _nmin(acc, x):
    if x != x:
        return acc
    if acc != acc or x < acc:
        return x
    return acc


@kernel
def extrema_into(psi, kappa, rho, alpha, stress, rho_dot, rho_ddot, out):
    """The report's extrema of a chunk in one pass (``outputs.report.extrema``'s values).

    psi, rho, alpha, stress, rho_dot, rho_ddot : (n, 3) float64 (any layout: the stages'
    are views of (3, n) storage, read column by column); kappa : (n,) float64
    out : (17,) float64, NaN where every value is NaN (numpy's nanmin / nanmax "none"):
        0 min psi[:, 0]; 1 max psi[:, 2]; 2 max kappa; 3-5 min rho per column;
        6-8 max rho per column; 9 max |alpha| (rad); 10 max stress;
        11-13 max |rho_dot| per column; 14-16 max |rho_ddot| per column (mm/s, mm/s²;
        the caller divides by the limits: division by a positive limit is monotone, so
        the maximum of the quotients is the quotient of the maximum, to the bit)
    """
    nan = np.nan
    n = psi.shape[0]
    for k in range(out.shape[0]):
        out[k] = nan
    lo = nan
    hi = nan
    top = nan
    for i in range(n):
        lo = _nmin(lo, psi[i, 0])
        hi = _nmax(hi, psi[i, 2])
        top = _nmax(top, kappa[i])
    out[0], out[1], out[2] = lo, hi, top
    a9 = nan
    a10 = nan
    for c in range(3):
        lo = nan
        hi = nan
        v = nan
        w = nan
        for i in range(n):
            x = rho[i, c]
            lo = _nmin(lo, x)
            hi = _nmax(hi, x)
            a9 = _nmax(a9, abs(alpha[i, c]))
            a10 = _nmax(a10, stress[i, c])
            v = _nmax(v, abs(rho_dot[i, c]))
            w = _nmax(w, abs(rho_ddot[i, c]))
        out[3 + c], out[6 + c], out[11 + c], out[14 + c] = lo, hi, v, w
    out[9], out[10] = a9, a10
