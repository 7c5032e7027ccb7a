"""Conditioning: transmission factors, condition number, parallelogram angle (CN codes)."""

from __future__ import annotations

import math

import numpy as np

from .. import tolerances
from .base import axis_of, diagnose_runs, screen_buffers

__all__ = ["check_conditioning"]


def check_conditioning(ctx) -> list:
    from ._kernels import conditioning_screen

    j, lim = ctx.joints, ctx.machine.limits
    r = 1.0 + tolerances.LIMIT_RTOL
    # one compiled pass: per sample the flags, where flagged CN001's badness, the factor by
    # which a psi bound is broken, fmax(psi_min / psi_1, psi_3 / psi_max), CN002's kappa and
    # CN003's worst |alpha_i|; and the runs of each flag
    runs, values, count = screen_buffers(3)
    conditioning_screen(j.psi, j.kappa, j.alpha, j.reachable, ctx.samples.segment,
                        float(lim.psi_min), float(lim.psi_max), r, lim.kappa_max * r,
                        lim.alpha_max * r, runs, values, count)
    out = []

    # CN001: psi outside [psi_min, psi_max]
    def d_psi(w, _b):
        with np.errstate(invalid="ignore", divide="ignore"):
            lo_ratio, hi_ratio = lim.psi_min / j.psi[w, 0], j.psi[w, 2] / lim.psi_max
        if hi_ratio >= lo_ratio:
            return (f"velocity transmission factor psi_max = {j.psi[w, 2]:.4f} above "
                    f"{lim.psi_max:g}", j.psi[w, 2], lim.psi_max, "")
        return (f"velocity transmission factor psi_min = {j.psi[w, 0]:.4f} below {lim.psi_min:g}",
                j.psi[w, 0], lim.psi_min, "")

    out += diagnose_runs(ctx, "CN001", runs[0], values[0], count[0], d_psi)

    # CN002: kappa
    def d_kappa(w, _b):
        return (f"condition number kappa = {j.kappa[w]:.3f} above {lim.kappa_max:g}",
                j.kappa[w], lim.kappa_max, "")

    out += diagnose_runs(ctx, "CN002", runs[1], values[1], count[1], d_kappa)

    # CN003: parallelogram angle (warning: the default design limit is exceeded inside the cube)
    axis = axis_of(lambda w: np.abs(j.alpha[w]))
    alpha_max_deg = math.degrees(lim.alpha_max)

    def d_alpha(w, a_w):
        i = axis[w]
        deg = math.degrees(a_w)  # the same bits as np.degrees
        return (f"parallelogram {i + 1} angle |alpha_{i + 1}| = {deg:.2f} deg beyond "
                f"its design limit {alpha_max_deg:g} deg", deg, alpha_max_deg, "deg")

    out += diagnose_runs(ctx, "CN003", runs[2], values[2], count[2], d_alpha)
    return out
