"""The checks' compiled screens: each check's per-sample worst badness and flags in one pass.

A check compares every sample with its limits; in numpy that was a dozen passes
over (n, 3) arrays and their temporaries per check.  These kernels compute, per
sample, what :func:`orthopost.checks.base.per_axis` and the checks' masks computed:
the worst badness over the three actuators (NaN ignored as ``np.fmax`` ignores
it, -inf where all three are NaN) and the flag of each limit, with the same
expressions in the same order (so the same values).  Compiled by
:func:`orthopost._jit.kernel`; each check imports this module inside its function.
Arrays are (n, 3) or (n,) float64 in any layout; flags are (q, n) bool outputs.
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
def reach_screen(radicand, rho, ne, det, reachable, L, lo, hi, tol, serial_margin,
                 parallel_margin, excess, over, lack, flags):
    """RC001-RC004.  L mm; lo, hi (3,) mm, the stroke's ends; tol (3,) mm; serial_margin and
    parallel_margin the RC003 / RC004 limits.  Writes (n,) ``excess`` (worst
    ``sqrt(max(L² - radicand_i, 0)) - L``), ``over`` (worst
    ``max(rho_i - hi_i, lo_i - rho_i) - tol_i``), ``lack`` (worst ``serial_margin - ne_i``)
    and ``flags`` (4, n): not reachable; reachable and over > 0; reachable and lack > 0;
    reachable and ``|det| < parallel_margin``."""
    L2 = L * L
    for k in range(radicand.shape[0]):
        excess[k] = _worst(np.sqrt(_maximum(L2 - radicand[k, 0], 0.0)) - L,
                           np.sqrt(_maximum(L2 - radicand[k, 1], 0.0)) - L,
                           np.sqrt(_maximum(L2 - radicand[k, 2], 0.0)) - L)
        ok = reachable[k]
        flags[0, k] = not ok
        w = _worst(_maximum(rho[k, 0] - hi[0], lo[0] - rho[k, 0]) - tol[0],
                   _maximum(rho[k, 1] - hi[1], lo[1] - rho[k, 1]) - tol[1],
                   _maximum(rho[k, 2] - hi[2], lo[2] - rho[k, 2]) - tol[2])
        over[k] = w
        flags[1, k] = ok and w > 0.0
        w = _worst(serial_margin - ne[k, 0], serial_margin - ne[k, 1], serial_margin - ne[k, 2])
        lack[k] = w
        flags[2, k] = ok and w > 0.0
        flags[3, k] = ok and abs(det[k]) < parallel_margin


@kernel
def conditioning_screen(psi, kappa, alpha, reachable, psi_min, psi_max, r, kappa_above,
                        alpha_above, bad, alpha_worst, flags):
    """CN001-CN003.  Writes (n,) ``bad`` = fmax(psi_min / psi_1, psi_3 / psi_max) and
    ``alpha_worst`` (the worst |alpha_i|, rad), and ``flags`` (3, n), each with
    reachable: bad > r; kappa > kappa_above; alpha_worst > alpha_above."""
    for k in range(psi.shape[0]):
        ok = reachable[k]
        b = _fmax(psi_min / psi[k, 0], psi[k, 2] / psi_max)
        bad[k] = b
        a = _worst(abs(alpha[k, 0]), abs(alpha[k, 1]), abs(alpha[k, 2]))
        alpha_worst[k] = a
        flags[0, k] = ok and b > r
        flags[1, k] = ok and kappa[k] > kappa_above
        flags[2, k] = ok and a > alpha_above


@kernel
def utilisation_screen(rate, limit, reachable, above, util, flags):
    """AV001 / AV002: (n,) ``util`` = worst |rate_i| / limit_i, ``flags`` (1, n) reachable
    and util > above."""
    for k in range(rate.shape[0]):
        u = _worst(abs(rate[k, 0]) / limit[0], abs(rate[k, 1]) / limit[1],
                   abs(rate[k, 2]) / limit[2])
        util[k] = u
        flags[0, k] = reachable[k] and u > above


@kernel
def stress_screen(stress, buckling_margin, reachable, stress_above, margin_below, worst,
                  lack, flags):
    """BS001 / BS002: (n,) ``worst`` stress and ``lack`` = worst -buckling_margin_i;
    ``flags`` (2, n) with reachable: worst > stress_above; -lack < margin_below."""
    for k in range(stress.shape[0]):
        ok = reachable[k]
        s = _worst(stress[k, 0], stress[k, 1], stress[k, 2])
        worst[k] = s
        b = _worst(-buckling_margin[k, 0], -buckling_margin[k, 1], -buckling_margin[k, 2])
        lack[k] = b
        flags[0, k] = ok and s > stress_above
        flags[1, k] = ok and -b < margin_below
