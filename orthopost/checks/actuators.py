"""Actuator velocity and acceleration limits on the planned motion (AV codes).

The check reads the plan's actuator rates, whatever law made them: with the
constant-feed law, rapids are already capped by actuator velocity, so what it
finds are feed moves whose programmed feed drives an actuator too fast.  With
the constant-feed law there is no path acceleration (corners would be
unbounded), so the acceleration check only runs on plans of a real time law.
"""

from __future__ import annotations

import numpy as np

from .. import tolerances
from .base import axis_of, diagnose

__all__ = ["check_actuators"]

_KIND = {
    "velocity": ("AV001", "rho_dot", "velocity_max", "mm/s"),
    "acceleration": ("AV002", "rho_ddot", "acceleration_max", "mm/s^2"),
}


def check_actuators(ctx, quantity: str) -> list | None:
    from ._kernels import utilisation_screen

    plan, m = ctx.plan, ctx.machine
    if quantity == "acceleration" and plan.mode == "constant":
        return None  # not applicable: the constant-feed law has no path acceleration
    code, attr, lim_attr, unit = _KIND[quantity]
    rate = getattr(plan, attr)  # (n, 3), its magnitude is what counts
    limit = np.ascontiguousarray(getattr(m, lim_attr), dtype=np.float64)  # (3,)
    n = len(rate)
    util = np.empty(n)  # worst |rate_i| / limit_i per sample (a compiled pass)
    flags = np.empty((1, n), dtype=bool)
    utilisation_screen(rate, limit, ctx.joints.reachable, 1.0 + tolerances.LIMIT_RTOL, util,
                       flags)
    axis = axis_of(lambda w: np.abs(rate[w]) / limit)

    def describe(w):
        i = axis[w]
        seg = int(ctx.samples.segment[w])
        feed = ctx.toolpath.feed[seg]
        at = f" at F{feed:g}" if np.isfinite(feed) else ""
        value = abs(rate[w, i])
        return (f"actuator {i + 1} {quantity} {value:.1f} {unit}{at} exceeds its limit "
                f"{limit[i]:g} {unit} ({util[w] * 100:.0f} %)", value, limit[i], unit)

    return diagnose(ctx, code, flags[0], util, describe)
