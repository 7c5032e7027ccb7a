"""Reachability: inverse-kinematics domain, actuator strokes, singularities (RC codes)."""

from __future__ import annotations

import numpy as np

from .. import tolerances
from .base import diagnose, per_axis

__all__ = ["check_reach"]


def check_reach(ctx) -> list:
    j, m = ctx.joints, ctx.machine
    L = m.L
    out = []

    # RC001: a leg cannot reach: distance from its axis line exceeds L
    reach = np.sqrt(np.maximum(L * L - j.radicand, 0.0))  # (n, 3) mm, distance of p to leg i's axis
    excess, axis = per_axis(reach - L)
    mask = ~j.reachable

    def d_ik(w):
        i = axis[w]
        return (f"leg {i + 1} cannot reach the point: it lies {reach[w, i]:.3f} mm from actuator "
                f"{i + 1}'s axis, beyond the leg length {L:g} mm", reach[w, i], L, "mm")

    out += diagnose(ctx, "RC001", mask, excess, d_ik)

    # RC002: stroke
    lo, hi = m.stroke
    tol = tolerances.LIMIT_RTOL * (hi - lo)
    # (n, 3) mm beyond the stroke, less a rounding tolerance: > 0 is a violation
    over = np.maximum(j.rho - hi, lo - j.rho) - tol
    worst, axis = per_axis(over)
    mask = j.reachable & (worst > 0)

    def d_stroke(w):
        i = axis[w]
        r = j.rho[w, i]
        end, bound = ("upper", hi[i]) if r > hi[i] else ("lower", lo[i])
        return (f"actuator {i + 1} leaves its stroke: rho_{i + 1} = {r:.3f} mm beyond the {end} "
                f"end {bound:.3f} mm", r, bound, "mm")

    out += diagnose(ctx, "RC002", mask, worst, d_stroke)

    # RC003: serial singularity (n_i . e_i -> 0)
    lack, axis = per_axis(m.limits.serial_margin - j.ne)
    mask = j.reachable & (lack > 0)

    def d_serial(w):
        i = axis[w]
        return (f"leg {i + 1} is nearly perpendicular to its actuator (serial singularity): "
                f"n_{i + 1}.e_{i + 1} = {j.ne[w, i]:.4f} < {m.limits.serial_margin:g}",
                j.ne[w, i], m.limits.serial_margin, "")

    out += diagnose(ctx, "RC003", mask, lack, d_serial)

    # RC004: parallel singularity (det N -> 0)
    adet = np.abs(j.det)
    mask = j.reachable & (adet < m.limits.parallel_margin)

    def d_parallel(w):
        return (f"legs nearly coplanar (parallel singularity): |det N| = {adet[w]:.4f} < "
                f"{m.limits.parallel_margin:g}", adet[w], m.limits.parallel_margin, "")

    out += diagnose(ctx, "RC004", mask, -adet, d_parallel)
    return out
