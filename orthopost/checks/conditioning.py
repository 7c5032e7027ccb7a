"""Conditioning: transmission factors, condition number, parallelogram angle (CN codes)."""

from __future__ import annotations

import numpy as np

from .. import tolerances
from .base import axis_of, diagnose

__all__ = ["check_conditioning"]


def check_conditioning(ctx) -> list:
    from ._kernels import conditioning_screen

    j, lim = ctx.joints, ctx.machine.limits
    r = 1.0 + tolerances.LIMIT_RTOL
    n = len(j)
    # per sample (a compiled pass): CN001's badness, the factor by which a psi bound is
    # broken, fmax(psi_min / psi_1, psi_3 / psi_max); CN003's worst |alpha_i|; the flags
    bad, a = np.empty(n), np.empty(n)
    flags = np.empty((3, n), dtype=bool)
    conditioning_screen(j.psi, j.kappa, j.alpha, j.reachable, float(lim.psi_min),
                        float(lim.psi_max), r, lim.kappa_max * r, lim.alpha_max * r,
                        bad, a, flags)
    out = []

    # CN001: psi outside [psi_min, psi_max]
    def d_psi(w):
        with np.errstate(invalid="ignore", divide="ignore"):
            lo_ratio, hi_ratio = lim.psi_min / j.psi[w, 0], j.psi[w, 2] / lim.psi_max
        if hi_ratio >= lo_ratio:
            return (f"velocity transmission factor psi_max = {j.psi[w, 2]:.4f} above "
                    f"{lim.psi_max:g}", j.psi[w, 2], lim.psi_max, "")
        return (f"velocity transmission factor psi_min = {j.psi[w, 0]:.4f} below {lim.psi_min:g}",
                j.psi[w, 0], lim.psi_min, "")

    out += diagnose(ctx, "CN001", flags[0], bad, d_psi)

    # CN002: kappa
    def d_kappa(w):
        return (f"condition number kappa = {j.kappa[w]:.3f} above {lim.kappa_max:g}",
                j.kappa[w], lim.kappa_max, "")

    out += diagnose(ctx, "CN002", flags[1], j.kappa, d_kappa)

    # CN003: parallelogram angle (warning: the default design limit is exceeded inside the cube)
    axis = axis_of(lambda w: np.abs(j.alpha[w]))

    def d_alpha(w):
        i = axis[w]
        return (f"parallelogram {i + 1} angle |alpha_{i + 1}| = {np.degrees(a[w]):.2f} deg beyond "
                f"its design limit {np.degrees(lim.alpha_max):g} deg", np.degrees(a[w]),
                np.degrees(lim.alpha_max), "deg")

    out += diagnose(ctx, "CN003", flags[2], a, d_alpha)
    return out
