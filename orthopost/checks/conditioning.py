"""Conditioning: transmission factors, condition number, parallelogram angle (CN codes)."""

from __future__ import annotations

import numpy as np

from .. import tolerances
from .base import diagnose, per_axis

__all__ = ["check_conditioning"]


def check_conditioning(ctx) -> list:
    j, lim = ctx.joints, ctx.machine.limits
    r = 1.0 + tolerances.LIMIT_RTOL
    out = []

    # CN001: psi outside [psi_min, psi_max]; badness = factor by which the bound is broken
    with np.errstate(invalid="ignore", divide="ignore"):
        lo_ratio = lim.psi_min / j.psi[:, 0]
        hi_ratio = j.psi[:, 2] / lim.psi_max
    bad = np.fmax(lo_ratio, hi_ratio)
    mask = j.reachable & (bad > r)

    def d_psi(w):
        if hi_ratio[w] >= lo_ratio[w]:
            return (f"velocity transmission factor psi_max = {j.psi[w, 2]:.4f} above "
                    f"{lim.psi_max:g}", j.psi[w, 2], lim.psi_max, "")
        return (f"velocity transmission factor psi_min = {j.psi[w, 0]:.4f} below {lim.psi_min:g}",
                j.psi[w, 0], lim.psi_min, "")

    out += diagnose(ctx, "CN001", mask, bad, d_psi)

    # CN002: kappa
    mask = j.reachable & (j.kappa > lim.kappa_max * r)

    def d_kappa(w):
        return (f"condition number kappa = {j.kappa[w]:.3f} above {lim.kappa_max:g}",
                j.kappa[w], lim.kappa_max, "")

    out += diagnose(ctx, "CN002", mask, j.kappa, d_kappa)

    # CN003: parallelogram angle (warning: the default design limit is exceeded inside the cube)
    a, axis = per_axis(np.abs(j.alpha))
    mask = j.reachable & (a > lim.alpha_max * r)

    def d_alpha(w):
        i = axis[w]
        return (f"parallelogram {i + 1} angle |alpha_{i + 1}| = {np.degrees(a[w]):.2f} deg beyond "
                f"its design limit {np.degrees(lim.alpha_max):g} deg", np.degrees(a[w]),
                np.degrees(lim.alpha_max), "deg")

    out += diagnose(ctx, "CN003", mask, a, d_alpha)
    return out
