"""Parallelogram bar stress and Euler buckling (BS codes)."""

from __future__ import annotations

from .. import tolerances
from .base import axis_of, diagnose_runs, screen_buffers

__all__ = ["check_stress"]


def check_stress(ctx) -> list:
    from ._kernels import stress_screen

    j, bars = ctx.joints, ctx.machine.bars
    r = 1.0 + tolerances.LIMIT_RTOL
    # one compiled pass: the flags, where flagged the worst bar stress and the worst
    # -buckling margin, and the runs of each flag
    runs, values, count = screen_buffers(2)
    stress_screen(j.stress, j.buckling_margin, j.reachable, ctx.samples.segment,
                  bars.allowable_stress * r, 1.0 / r, runs, values, count)
    out = []
    axis = axis_of(lambda w: j.stress[w])

    def d_stress(w, s_w):
        i = axis[w]
        return (f"bar stress in leg {i + 1} = {s_w:.2f} MPa above the allowable "
                f"{bars.allowable_stress:g} MPa (bar force {j.bar_force[w, i]:.1f} N)",
                s_w, bars.allowable_stress, "MPa")

    out += diagnose_runs(ctx, "BS001", runs[0], values[0], count[0], d_stress)

    axis_b = axis_of(lambda w: -j.buckling_margin[w])

    def d_buckle(w, _b):
        i = axis_b[w]
        return (f"bar force in leg {i + 1} = {j.bar_force[w, i]:.1f} N above the Euler buckling "
                f"load (margin {j.buckling_margin[w, i]:.3f} < 1)", j.buckling_margin[w, i], 1.0, "")

    out += diagnose_runs(ctx, "BS002", runs[1], values[1], count[1], d_buckle)
    return out
