"""The streamed run's compiled kernel: peak actuator rates of a chunk by finite differences.

:func:`rate_peaks` is ``orthopost.timing.verify.finite_differences`` followed by the
peak of each rate's magnitude per actuator, in one pass and without the three
rate arrays: the same differences and divisions in the same order (so the same
values), reduced as ``np.fmax.reduce`` reduces (NaN ignored).  Compiled by
:func:`orthopost._jit.kernel`; imported lazily by ``_stream_run._peaks``.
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
    dt_{k+1}) / 3)`` on steps 1 .. n-3 (0 on the first and last).
    """
    n = rho.shape[0]
    for i in range(3):
        pv = np.nan
        pa = 0.0  # the zero accelerations (jerks) at the ends take part
        pj = 0.0
        v_prev = 0.0
        a_prev = 0.0
        for k in range(n - 1):
            v = (rho[k + 1, i] - rho[k, i]) / dt[k]
            pv = _fmax(pv, abs(v))
            if k >= 1:
                a = (v - v_prev) / (0.5 * (dt[k - 1] + dt[k]))  # at sample k
                pa = _fmax(pa, abs(a))
                if k >= 2:  # jerk on step k - 1, from the accelerations at k - 1 and k
                    j = (a - a_prev) / (((dt[k - 2] + dt[k - 1]) + dt[k]) / 3.0)
                    pj = _fmax(pj, abs(j))
                a_prev = a
            v_prev = v
        out[0, i] = pv
        out[1, i] = pa
        out[2, i] = pj
