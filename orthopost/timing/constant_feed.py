"""The constant-feed law: the foundation's simplest time law.

Every feed move runs at its programmed feed from end to end (no acceleration,
no corners): what a CAM programmer reads off the program.  Rapids run at the
machine's rapid feed, capped at every sample by every actuator's velocity limit
through J⁻¹ (a controller would never drive an actuator past its limit on a
move whose speed the programmer did not choose)::

    v_rapid(s) = min(rapid_feed, min_i v_i,max / |rho_i'(s)|)

It is the reference for "actuator velocity at the programmed feed"; the real
time law (``safe`` / ``programmed`` modes) adds accelerations and corners.
"""

from __future__ import annotations

import numpy as np

from ..gcode.toolpath import SegmentKind
from .plan import Constraint, Plan

__all__ = ["constant_feed"]


def _interval_speed(toolpath, samples, joints, machine):
    """Speed (mm/s) on each interval (sample j-1 -> j), j = 1..n-1, and its constraint."""
    seg = samples.segment[1:]
    kind = toolpath.kind[seg]
    feed = toolpath.feed[seg] / 60.0
    rapid = kind == SegmentKind.RAPID
    bad_feed = ~rapid & ~(feed > 0)  # no feed set: an interpreter error already; keep times finite
    feed = np.where(rapid | bad_feed, machine.motion.max_feed / 60.0, feed)
    limiting = np.full(len(seg), Constraint.FEED, dtype=np.int8)

    # actuator velocity cap on rapids, at both ends of the interval
    with np.errstate(divide="ignore", invalid="ignore"):
        cap = machine.velocity_max / np.abs(joints.drho_ds)  # (n, 3) mm/s
    cap = np.where(np.isfinite(cap), cap, np.inf)
    cap_iv = np.minimum(cap[1:], cap[:-1])  # (n-1, 3)
    axis = np.argmin(cap_iv, axis=1)
    cap_min = cap_iv[np.arange(len(seg)), axis]
    v_rapid = machine.motion.rapid_feed / 60.0
    speed = np.where(rapid, np.minimum(v_rapid, cap_min), feed)
    limiting[rapid] = np.where(cap_min[rapid] < v_rapid, Constraint.VELOCITY_1 + axis[rapid],
                               Constraint.RAPID)
    return speed, limiting


def constant_feed(toolpath, samples, joints, machine) -> Plan:
    """Plan at constant programmed feed per segment (see the module docstring).

    Returns a :class:`Plan` with ``mode="constant"``; ``rho_ddot`` holds only
    the path-curvature term rho''(s)·v² (there is no path acceleration).
    """
    n, m = len(samples), len(toolpath)
    speed_iv, lim_iv = _interval_speed(toolpath, samples, joints, machine)
    ds = np.diff(samples.s)
    dt = np.zeros(n)
    dt[1:] = ds / speed_iv
    # arrival time: motion so far plus every dwell already stood
    t = np.cumsum(dt) + np.concatenate(([0.0], np.cumsum(samples.dwell)[:-1]))
    speed = np.empty(n)
    speed[1:] = speed_iv
    speed[0] = speed_iv[0] if n > 1 else 0.0
    rho_dot = joints.drho_ds * speed[:, None]
    rho_ddot = joints.d2rho_ds2 * (speed**2)[:, None]

    seg_time = np.bincount(samples.segment[1:], weights=dt[1:], minlength=m)[:m] + toolpath.dwell
    limiting = np.full(m, Constraint.NONE, dtype=np.int8)
    if n > 1:
        # a segment's constraint: the tightest of its intervals (lowest speed wins)
        order = np.lexsort((speed_iv, samples.segment[1:]))
        segs = samples.segment[1:][order]
        first = np.concatenate(([True], segs[1:] != segs[:-1]))
        limiting[segs[first]] = lim_iv[order][first]
    cycle = float(t[-1] + samples.dwell[-1]) if n else 0.0
    return Plan(mode="constant", t=t, speed=speed, rho_dot=rho_dot, rho_ddot=rho_ddot,
                seg_time=seg_time, limiting=limiting, cycle_time=cycle)
