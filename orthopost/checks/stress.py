"""Parallelogram bar stress and Euler buckling (BS codes)."""

from __future__ import annotations

import numpy as np

from .. import tolerances
from .base import axis_of, diagnose

__all__ = ["check_stress"]


def check_stress(ctx) -> list:
    from ._kernels import stress_screen

    j, bars = ctx.joints, ctx.machine.bars
    r = 1.0 + tolerances.LIMIT_RTOL
    n = len(j)
    # per sample (a compiled pass): the worst bar stress, the worst -buckling margin, flags
    s, lack = np.empty(n), np.empty(n)
    flags = np.empty((2, n), dtype=bool)
    stress_screen(j.stress, j.buckling_margin, j.reachable, bars.allowable_stress * r, 1.0 / r,
                  s, lack, flags)
    out = []
    axis = axis_of(lambda w: j.stress[w])

    def d_stress(w):
        i = axis[w]
        return (f"bar stress in leg {i + 1} = {s[w]:.2f} MPa above the allowable "
                f"{bars.allowable_stress:g} MPa (bar force {j.bar_force[w, i]:.1f} N)",
                s[w], bars.allowable_stress, "MPa")

    out += diagnose(ctx, "BS001", flags[0], s, d_stress)

    axis_b = axis_of(lambda w: -j.buckling_margin[w])

    def d_buckle(w):
        i = axis_b[w]
        return (f"bar force in leg {i + 1} = {j.bar_force[w, i]:.1f} N above the Euler buckling "
                f"load (margin {j.buckling_margin[w, i]:.3f} < 1)", j.buckling_margin[w, i], 1.0, "")

    out += diagnose(ctx, "BS002", flags[1], lack, d_buckle)
    return out
