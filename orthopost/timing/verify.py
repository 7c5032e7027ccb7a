"""Verification: the plan is checked, not trusted.

Actuator velocity, acceleration and jerk are re-derived by finite
differences of ``rho(t)`` (the joint coordinates of the samples, at the planned
times), independently of the planner's own arithmetic, and compared with the
limits within :data:`~orthopost.tolerances.PLAN_VERIFY_RTOL` (0.5 %).

Finite differences on the non-uniform time grid (``dt_k`` = duration of step
``k``, motion only: a dwell changes no rate)::

    v_k = (rho[k+1] - rho[k]) / dt_k                       on step k
    a_k = (v_k - v_{k-1}) / ((dt_{k-1} + dt_k) / 2)        at sample k
    j_k = (a_{k+1} - a_k) / dt_k                           on step k

For a constant path acceleration on each step these are exact for ``s(t)``
(``a_k`` equals the time-weighted mean of the two steps' accelerations), so
what remains is the path's own curvature in joint space, O(ds²).
"""

from __future__ import annotations

import numpy as np

from .. import tolerances
from .._runs import MAX_RUNS, runs
from ..diagnostics import make
from .plan import Utilisation

__all__ = ["finite_differences", "verify"]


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
        jerk[:, 1:-1] = np.diff(acc[:, 1:-1], axis=1) / dt[1:-1]
    return vel, acc, jerk


def _scan(rate: np.ndarray, lim: np.ndarray, limit: float):
    """Per-axis peak utilisation (q,) of ``rate`` (q, k) and the entries beyond ``limit``.

    NaN (unreachable samples) counts as no violation.  Returns ``peak`` (q,),
    ``bad`` (k,) bool and, on the bad entries only, their worst axis and utilisation.
    """
    q = rate.shape[0]
    peak = np.zeros(q)
    bad = np.zeros(rate.shape[1], dtype=bool)
    for i in range(q):
        r = np.abs(rate[i])
        if r.size:
            peak[i] = np.fmax.reduce(r) / lim[i]
            bad |= r > lim[i] * limit
    idx = np.flatnonzero(bad)
    util = np.abs(rate[:, idx]) / lim[:, None]
    axis = np.argmax(np.where(np.isfinite(util), util, -np.inf), axis=0)
    return np.where(np.isfinite(peak), peak, 0.0), idx, axis, util[axis, np.arange(len(idx))]


def verify(rho, dt, segment, toolpath, v_max, a_max, j_max, *, check_jerk: bool,
           code: str = "PT002", what: str = "planned trajectory fails verification"):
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

    Returns
    -------
    utilisation : Utilisation (peaks of rate / limit, per actuator)
    diagnostics : list of Diagnostic
    """
    vel, acc, jerk = finite_differences(rho, dt)
    limit = 1.0 + tolerances.PLAN_VERIFY_RTOL
    n = len(segment)
    peaks = {}
    found = []
    checks = [("velocity", vel, v_max, "mm/s", 1), ("acceleration", acc, a_max, "mm/s^2", 0),
              ("jerk", jerk, j_max, "mm/s^3", 1)]
    for quantity, rate, lim, unit, shift in checks:
        peak, idx, axis, worst_util = _scan(rate, lim, limit)
        peaks[quantity] = peak
        if quantity == "jerk" and not check_jerk or idx.size == 0:
            continue
        # step quantities are reported at the sample they arrive at
        bad = np.zeros(n, dtype=bool)
        badness = np.zeros(n)
        bad[idx + shift] = True
        badness[idx + shift] = worst_util
        ax = np.zeros(n, dtype=np.int64)
        ax[idx + shift] = axis
        first, last, w = runs(bad, segment, badness)
        for r, (f, l, k) in enumerate(zip(first, last, w)):
            if r == MAX_RUNS:
                found[-1] = found[-1].with_(message=found[-1].message + f" ({len(first) - r} more"
                                            " such places not listed)")
                break
            i = int(ax[k])
            value = float(abs(rate[i, k - shift]))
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
