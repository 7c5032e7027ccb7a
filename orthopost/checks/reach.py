"""Reachability: inverse-kinematics domain, actuator strokes, singularities (RC codes)."""

from __future__ import annotations

import numpy as np

from .. import tolerances
from .base import axis_of, diagnose_runs, screen_buffers

__all__ = ["check_reach"]


def check_reach(ctx) -> list:
    from ._kernels import reach_screen

    j, m = ctx.joints, ctx.machine
    L = m.L
    lo, hi = m.stroke
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    tol = tolerances.LIMIT_RTOL * (hi - lo)  # (3,) mm
    # one compiled pass: per sample the four flags, where flagged the worst over the legs of
    # RC001 the distance of p to a leg's axis beyond L, RC002 mm beyond the stroke less a
    # rounding tolerance, RC003 how far n_i . e_i falls short of the serial margin, RC004
    # -|det N|; and the runs of each flag
    runs, values, count = screen_buffers(4)
    reach_screen(j.radicand, j.rho, j.ne, j.det, j.reachable, ctx.samples.segment, float(L),
                 lo, hi, tol, float(m.limits.serial_margin), float(m.limits.parallel_margin),
                 runs, values, count)
    out = []

    # RC001: a leg cannot reach: distance from its axis line exceeds L
    def reach(w):  # (3,) mm, distance of sample w to each leg's axis
        return np.sqrt(np.maximum(L * L - j.radicand[w], 0.0))

    axis = axis_of(lambda w: reach(w) - L)

    def d_ik(w, _b):
        i = axis[w]
        r = reach(w)[i]
        return (f"leg {i + 1} cannot reach the point: it lies {r:.3f} mm from actuator "
                f"{i + 1}'s axis, beyond the leg length {L:g} mm", r, L, "mm")

    out += diagnose_runs(ctx, "RC001", runs[0], values[0], count[0], d_ik)

    # RC002: stroke
    axis_s = axis_of(lambda w: np.maximum(j.rho[w] - hi, lo - j.rho[w]) - tol)

    def d_stroke(w, _b):
        i = axis_s[w]
        r = j.rho[w, i]
        end, bound = ("upper", hi[i]) if r > hi[i] else ("lower", lo[i])
        return (f"actuator {i + 1} leaves its stroke: rho_{i + 1} = {r:.3f} mm beyond the {end} "
                f"end {bound:.3f} mm", r, bound, "mm")

    out += diagnose_runs(ctx, "RC002", runs[1], values[1], count[1], d_stroke)

    # RC003: serial singularity (n_i . e_i -> 0)
    axis_n = axis_of(lambda w: m.limits.serial_margin - j.ne[w])

    def d_serial(w, _b):
        i = axis_n[w]
        return (f"leg {i + 1} is nearly perpendicular to its actuator (serial singularity): "
                f"n_{i + 1}.e_{i + 1} = {j.ne[w, i]:.4f} < {m.limits.serial_margin:g}",
                j.ne[w, i], m.limits.serial_margin, "")

    out += diagnose_runs(ctx, "RC003", runs[2], values[2], count[2], d_serial)

    # RC004: parallel singularity (det N -> 0)
    def d_parallel(w, _b):
        adet = abs(j.det[w])
        return (f"legs nearly coplanar (parallel singularity): |det N| = {adet:.4f} < "
                f"{m.limits.parallel_margin:g}", adet, m.limits.parallel_margin, "")

    out += diagnose_runs(ctx, "RC004", runs[3], values[3], count[3], d_parallel)
    return out
