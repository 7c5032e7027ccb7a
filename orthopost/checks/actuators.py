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
from .base import axis_of, diagnose_runs, screen_buffers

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
    # one compiled pass: where flagged the worst |rate_i| / limit_i, and the runs
    runs, values, count = screen_buffers(1)
    utilisation_screen(rate, limit, ctx.joints.reachable, ctx.samples.segment,
                       1.0 + tolerances.LIMIT_RTOL, runs, values, count)
    axis = axis_of(lambda w: np.abs(rate[w]) / limit)

    def describe(w, util_w):
        i = axis[w]
        seg = int(ctx.samples.segment[w])
        feed = ctx.toolpath.feed[seg]
        at = f" at F{feed:g}" if np.isfinite(feed) else ""
        value = abs(rate[w, i])
        return (f"actuator {i + 1} {quantity} {value:.1f} {unit}{at} exceeds its limit "
                f"{limit[i]:g} {unit} ({util_w * 100:.0f} %)", value, limit[i], unit)

    return diagnose_runs(ctx, code, runs[0], values[0], count[0], describe)
