"""Synthetic pipeline results for the joint-program tests (no G-code reader needed).

A ``Result`` is built stage by stage from toolpath records: densify, the
kinematics stage and the constant-feed time law, exactly as the pipeline
chains them.
"""

from __future__ import annotations

import hashlib
from types import SimpleNamespace

import numpy as np

from orthopost.densify import densify
from orthopost.gcode.toolpath import Event, SegmentKind, Source, toolpath_from_records
from orthopost.kinematics import evaluate
from orthopost.machine import default_machine
from orthopost.timing.constant_feed import constant_feed

RAPID, LINE, ARC, DWELL = (int(k) for k in SegmentKind)


def line(start, end, feed=1200.0, line=1, kind=LINE):
    return {"kind": kind, "start": start, "end": end, "feed": feed if kind == LINE else np.nan,
            "line": line}


def arc(start, center, normal, sweep, rise=0.0, feed=1200.0, line=1):
    """Arc about ``center`` (in start's plane) by ``sweep`` rad about unit ``normal``."""
    start, center, normal = (np.asarray(v, float) for v in (start, center, normal))
    v0 = start - center
    w0 = np.cross(normal, v0)
    end = center + v0 * np.cos(sweep) + w0 * np.sin(sweep) + rise * normal
    return {"kind": ARC, "start": start, "end": end, "center": center, "normal": normal,
            "sweep": sweep, "feed": feed, "line": line}


def dwell(at, seconds, line=1):
    return {"kind": DWELL, "start": at, "end": at, "dwell": seconds, "line": line}


def result_from_records(records, machine=None, events=(), max_step=0.5, chord=1e-3,
                        name="synthetic.ngc"):
    machine = machine or default_machine()
    text = "\n".join(f"(record {i})" for i in range(len(records)))
    src = Source(name, hashlib.sha256(text.encode()).hexdigest(), len(records), text)
    tp = toolpath_from_records(records, src, events=events)
    smp = densify(tp, max_step, chord)
    jt = evaluate(smp, machine)
    plan = constant_feed(tp, smp, jt, machine)
    return SimpleNamespace(source=src, machine=machine,
                           options=SimpleNamespace(max_step=max_step, chord_tolerance=chord),
                           toolpath=tp, samples=smp, joints=jt, plan=plan, checks=(),
                           diagnostics=())


def mixed_result(machine=None):
    """Rapid in, lines across the workspace, arcs in three planes, a helix, a dwell,
    events, rapid out: every kind of block the writer emits."""
    a = np.array([70.0, 40.0, -30.0])
    r1 = arc(a, a - (10, 0, 0), (0, 0, 1), np.pi, line=6)            # XY half circle
    b = r1["end"]
    r2 = arc(b, b + (0, 0, 10), (0, 1, 0), -np.pi / 2, line=7)       # XZ quarter
    c = r2["end"]
    r3 = arc(c, c + (0, 0, -12), (1, 0, 0), 1.5 * np.pi, line=8)     # YZ three quarters
    d = r3["end"]
    r4 = arc(d, d + (0, 8, 0), (0, 0, 1), 2.5 * np.pi, rise=-6.0, line=9)  # helix, 1.25 turns
    e = r4["end"]
    recs = [
        line((0, 0, 0), (-60, -50, 20), kind=RAPID, line=2),
        line((-60, -50, 20), (-60, -50, 0), feed=600, line=3),
        line((-60, -50, 0), a, feed=3000, line=4),
        dwell(a, 0.5, line=5),
        r1, r2, r3, r4,
        line(e, (0, 0, 20), kind=RAPID, line=10),
    ]
    events = (Event(1, 3, "spindle", "S12000 M3"), Event(1, 3, "coolant", "M8"),
              Event(4, 6, "comment", "(finish the bore)"), Event(4, 6, "tool", "T2 M6 G43 H2"),
              Event(len(recs), 11, "spindle", "M5 M9"))
    return result_from_records(recs, machine, events=events)
