"""Verification: the plan is checked, not trusted.

Actuator velocity, acceleration and jerk are re-derived by finite
differences of ``rho(t)`` (the joint coordinates of the samples, at the planned
times), independently of the planner's own arithmetic, and compared with the
limits within :data:`~orthopost.tolerances.PLAN_VERIFY_RTOL` (0.5 %).

Finite differences on the non-uniform time grid (``dt_k`` = duration of step
``k``, motion only: a dwell changes no rate)::

    v_k = (rho[k+1] - rho[k]) / dt_k                       on step k
    a_k = (v_k - v_{k-1}) / ((dt_{k-1} + dt_k) / 2)        at sample k
    j_k = (a_{k+1} - a_k) / ((dt_{k-1} + dt_k + dt_{k+1}) / 3)   on step k

For a constant path acceleration on each step these are exact for ``s(t)``
(``a_k`` equals the time-weighted mean of the two steps' accelerations), so
what remains is the path's own curvature in joint space, O(ds²).  ``a_k`` is
twice the second divided difference and ``j_k`` six times the third (its
stencil's centroids are ``(t_{k+2} - t_{k-1}) / 3`` apart, not ``dt_k``): exact
for cubics on any grid, and a positive-kernel mean of the jerk otherwise, so
never above its largest value (dividing by ``dt_k`` alone overstated it up to
3x where steps are uneven, e.g. near every stop).
"""

from __future__ import annotations

import numpy as np

from .. import tolerances
from .._runs import MAX_RUNS, runs
from ..diagnostics import make
from .plan import Utilisation

__all__ = ["finite_differences", "scan_rates", "verify"]


def finite_differences(rho: np.ndarray, dt: np.ndarray):
    """Velocity, acceleration and jerk of ``rho(t)`` by finite differences.

    Parameters
    ----------
    rho : (q, n) float64, mm, component-first (NaN where unreachable)
    dt : (n-1,) float64, s, > 0, motion time of each step

    Returns
    -------
    vel : (q, n-1) mm/s, on each step
    acc : (q, n) mm/s², at each sample (0 at the two ends)
    jerk : (q, n-1) mm/s³, on each step (0 on the first and last)
    """
    q, n = rho.shape
    vel = np.diff(rho, axis=1) / dt
    acc = np.zeros((q, n))
    jerk = np.zeros((q, max(n - 1, 0)))
    if n >= 3:
        tau = 0.5 * (dt[:-1] + dt[1:])
        acc[:, 1:-1] = np.diff(vel, axis=1) / tau
    if n >= 4:
        jerk[:, 1:-1] = np.diff(acc[:, 1:-1], axis=1) / ((dt[:-2] + dt[1:-1] + dt[2:]) / 3.0)
    return vel, acc, jerk


def scan_rates(rho: np.ndarray, dt: np.ndarray, limits, limit: float,
               collect=(True, True, True)):
    """Finite-difference rates of ``rho(t)`` scanned against ``limits``.

    One compiled loop (``timing._kernels.fd_scan``, ``fd_scan3`` for three axes, on both
    cores) computes the rates of
    :func:`finite_differences` from ``rho`` and ``dt`` with the same arithmetic and keeps
    only their peaks and the entries beyond the limit: no rate array is ever stored.

    Parameters
    ----------
    rho : (q, n) float64, mm; dt : (n-1,) float64, s
    limits : three (q,) float64 arrays, velocity (mm/s), acceleration (mm/s²), jerk (mm/s³)
    limit : float, allowed multiple of a limit
    collect : three bools: list the entries beyond the limit of that rate (else only
        its peak is found)

    Returns
    -------
    For velocity, acceleration and jerk (in that order) a tuple ``(peak, idx, axis,
    util, value)``: ``peak`` (q,) the largest |rate| / limit (0 where none is finite),
    and over the entries beyond the limit (any axis; NaN is none), their index (steps
    for velocity and jerk, samples for acceleration, as in :func:`finite_differences`),
    worst axis, its |rate| / limit and |rate|.
    """
    from . import _kernels as K

    rho = np.ascontiguousarray(rho, dtype=np.float64)
    dt = np.ascontiguousarray(dt, dtype=np.float64)
    q, n = rho.shape
    lims = np.ascontiguousarray(np.array([np.asarray(x, dtype=np.float64) for x in limits]))
    want = np.array(collect, dtype=bool)
    fd = K.fd_scan3 if q == 3 else K.fd_scan  # (three axes written out: the same arithmetic)

    def scan(lo, hi, cap):
        out = (np.full((3, q), -np.inf), np.empty((3, cap), dtype=np.int64),
               np.empty((3, cap), dtype=np.int64), np.empty((3, cap)), np.empty((3, cap)),
               np.zeros(3, dtype=np.int64))
        fd(lo, hi, rho, dt, lims, float(limit), want, *out)
        if out[5].max() > cap:  # more than room for: once more with room for all
            return scan(lo, hi, int(out[5].max()))
        return out

    parts = K.split(scan, n, 4096)
    scan = None  # the closure refers to itself: unbound, it is freed now, not by the cycle GC
    results = []
    for r in range(3):
        m = rho.shape[1] - (0 if r == 1 else 1)
        peak = np.full(q, -np.inf)
        for p in parts:
            peak = np.fmax(peak, p[0][r])
        if m <= 0:
            peak = np.full(q, -np.inf)
        peak = peak / lims[r]
        peak = np.where(np.isfinite(peak), peak, 0.0)
        cnt = [int(p[5][r]) for p in parts]
        if not sum(cnt):
            e = np.zeros(0)
            results.append((peak, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), e, e))
            continue
        cat = [np.concatenate([p[f][r, :c] for p, c in zip(parts, cnt)]) for f in (1, 2, 3, 4)]
        results.append((peak, *cat))
    return results


def verify(rho, dt, segment, toolpath, v_max, a_max, j_max, *, check_jerk: bool,
           code: str = "PT002", what: str = "planned trajectory fails verification",
           quantities=("velocity", "acceleration", "jerk")):
    """Re-derive actuator rates from ``rho(t)`` and report every limit exceeded.

    Parameters
    ----------
    rho : (3, n) float64, mm, actuator positions of the samples
    dt : (n-1,) float64, s, planned motion time of each step
    segment : (n,) int, segment of each sample (a step belongs to the segment
        of the sample it arrives at)
    toolpath : Toolpath, for the source lines
    v_max, a_max, j_max : (3,) float64, mm/s, mm/s², mm/s³
    check_jerk : bool, whether jerk is held to its limit
    code : diagnostic code for a violation
    quantities : the rates whose violations are reported (jerk only with
        ``check_jerk``); the peaks of all three are measured

    Returns
    -------
    utilisation : Utilisation (peaks of rate / limit, per actuator)
    diagnostics : list of Diagnostic
    """
    limit = 1.0 + tolerances.PLAN_VERIFY_RTOL
    report = {q for q in quantities if q != "jerk" or check_jerk}
    scanned = scan_rates(rho, dt, (v_max, a_max, j_max), limit,
                         collect=tuple(q in report for q in ("velocity", "acceleration", "jerk")))
    n = len(segment)
    peaks = {}
    found = []
    checks = [("velocity", v_max, "mm/s", 1), ("acceleration", a_max, "mm/s^2", 0),
              ("jerk", j_max, "mm/s^3", 1)]
    for (quantity, lim, unit, shift), (peak, idx, axis, worst_util, mag) in zip(checks, scanned):
        peaks[quantity] = peak
        if quantity not in report or idx.size == 0:
            continue
        # step quantities are reported at the sample they arrive at
        bad = np.zeros(n, dtype=bool)
        badness = np.zeros(n)
        bad[idx + shift] = True
        badness[idx + shift] = worst_util
        ax = np.zeros(n, dtype=np.int64)
        ax[idx + shift] = axis
        val = np.zeros(n)
        val[idx + shift] = mag
        first, last, w = runs(bad, segment, badness)
        for r, (f, l, k) in enumerate(zip(first, last, w)):
            if r == MAX_RUNS:
                found[-1] = found[-1].with_(message=found[-1].message + f" ({len(first) - r} more"
                                            " such places not listed)")
                break
            i = int(ax[k])
            value = float(val[k])
            seg = int(segment[k])
            found.append(make(
                code, f"{what}: actuator {i + 1} {quantity} {value:.1f} {unit} (finite differences"
                f" of rho(t)) exceeds its limit {lim[i]:g} {unit} by "
                f"{(value / lim[i] - 1) * 100:.2f} %",
                file=toolpath.source.path, line=int(toolpath.line[seg]),
                column=int(toolpath.column[seg]), first_sample=int(f), worst_sample=int(k),
                last_sample=int(l), value=value, limit=float(lim[i]), unit=unit))
    util = Utilisation(velocity=peaks["velocity"], acceleration=peaks["acceleration"],
                       jerk=peaks["jerk"], jerk_checked=check_jerk)
    return util, found
