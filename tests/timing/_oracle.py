"""Independent references for the time-law tests.

Closed-form Orthoglide inverse kinematics written here from DESIGN.md §2 (not
the package's), finite differences of rho(t), and helpers that build small
toolpaths.
"""

from __future__ import annotations

import numpy as np

from orthopost.densify import densify
from orthopost.gcode.toolpath import PathMode, SegmentKind, Source, toolpath_from_records
from orthopost.kinematics import evaluate
from orthopost.machine import default_machine
from orthopost.timing import plan

L = 310.0
ORIGIN = np.array([-26.75, -26.75, -26.75])  # machine zero in K (default machine)


def ik(p_machine: np.ndarray) -> np.ndarray:
    """rho (n, 3), mm, of machine-frame points (n, 3): rho_x = x + sqrt(L² - y² - z²), ..."""
    p = np.asarray(p_machine, dtype=float) + ORIGIN
    x, y, z = p.T
    return np.stack((x + np.sqrt(L * L - y * y - z * z),
                     y + np.sqrt(L * L - x * x - z * z),
                     z + np.sqrt(L * L - x * x - y * y)), axis=1)


def drho_ds(p_machine: np.ndarray, t: np.ndarray, h: float = 1e-4) -> np.ndarray:
    """rho'(s) (n, 3) by a central difference of :func:`ik` along unit tangents ``t``."""
    return (ik(p_machine + h * t) - ik(p_machine - h * t)) / (2 * h)


def fd_rates(t_plan: np.ndarray, dwell: np.ndarray, rho: np.ndarray):
    """Finite-difference actuator velocity (on steps) and acceleration (at samples).

    ``t_plan`` are arrival times including dwells; the time a dwell stands still
    is taken out so that a stop's acceleration does not depend on it.
    """
    motion = np.diff(t_plan) - dwell[:-1]
    v = np.diff(rho, axis=0) / motion[:, None]
    a = np.diff(v, axis=0) / (0.5 * (motion[:-1] + motion[1:]))[:, None]
    return v, a


def K(*p) -> tuple:
    """Machine coordinates of a point given in the kinematic frame K."""
    return tuple(np.asarray(p, dtype=float) - ORIGIN)


def toolpath(*records):
    src = Source(path="test.ngc", sha256="", n_lines=len(records))
    recs = []
    for i, r in enumerate(records, start=1):
        r = dict(r)
        r.setdefault("line", i)
        recs.append(r)
    return toolpath_from_records(recs, src)


def line(a, b, feed=3000.0, **kw):
    return dict(kind=SegmentKind.LINE, start=a, end=b, feed=feed, **kw)


def rapid(a, b, **kw):
    return dict(kind=SegmentKind.RAPID, start=a, end=b, **kw)


def arc(start, center, normal, sweep, end=None, feed=3000.0, **kw):
    """A circular arc (end computed from the sweep unless given)."""
    start, center, normal = (np.asarray(v, dtype=float) for v in (start, center, normal))
    if end is None:
        r = start - center
        w = np.cross(normal, r)
        end = center + r * np.cos(sweep) + w * np.sin(sweep)
    return dict(kind=SegmentKind.ARC, start=tuple(start), end=tuple(end), center=tuple(center),
                normal=tuple(normal), sweep=sweep, feed=feed, **kw)


def run(tp, mode="safe", machine=None, max_step=0.5):
    machine = machine or default_machine()
    samples = densify(tp, max_step=max_step)
    joints = evaluate(samples, machine)
    return samples, joints, plan(tp, samples, joints, machine, mode=mode)


__all__ = ["ik", "drho_ds", "fd_rates", "K", "toolpath", "line", "rapid", "arc", "run", "PathMode",
           "SegmentKind", "L"]
