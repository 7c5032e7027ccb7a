"""Parallelogram bar stress and Euler buckling (BS codes)."""

from __future__ import annotations


from .. import tolerances
from .base import diagnose, per_axis

__all__ = ["check_stress"]


def check_stress(ctx) -> list:
    j, bars = ctx.joints, ctx.machine.bars
    r = 1.0 + tolerances.LIMIT_RTOL
    out = []
    s, axis = per_axis(j.stress)
    mask = j.reachable & (s > bars.allowable_stress * r)

    def d_stress(w):
        i = axis[w]
        return (f"bar stress in leg {i + 1} = {s[w]:.2f} MPa above the allowable "
                f"{bars.allowable_stress:g} MPa (bar force {j.bar_force[w, i]:.1f} N)",
                s[w], bars.allowable_stress, "MPa")

    out += diagnose(ctx, "BS001", mask, s, d_stress)

    lack, axis = per_axis(-j.buckling_margin)
    mask = j.reachable & (-lack < 1.0 / r)

    def d_buckle(w):
        i = axis[w]
        return (f"bar force in leg {i + 1} = {j.bar_force[w, i]:.1f} N above the Euler buckling "
                f"load (margin {j.buckling_margin[w, i]:.3f} < 1)", j.buckling_margin[w, i], 1.0, "")

    out += diagnose(ctx, "BS002", mask, lack, d_buckle)
    return out
