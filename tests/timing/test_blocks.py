"""Per-block results: binding constraint, planned feed, cycle time per tool."""

from dataclasses import replace

import numpy as np
import pytest

from orthopost.machine import default_machine
from orthopost.pipeline import Options, run as run_pipeline
from orthopost.timing import Constraint

from ._oracle import K, line, rapid, run, toolpath


def test_rapid_runs_at_the_rapid_feed_and_says_so():
    tp = toolpath(rapid(K(-80, 0, 0), K(60, 0, 0)))  # rho_1' = 1: 1000 mm/s < 1200 mm/s
    _, _, p = run(tp)
    assert p.limiting[0] == Constraint.RAPID
    assert p.feed_planned[0] == pytest.approx(60000.0, rel=1e-9)


def test_rapid_slowed_by_an_actuator_is_not_a_feed_warning():
    m = default_machine()
    m = replace(m, joints=replace(m.joints, velocity_max=(600.0,) * 3))
    tp = toolpath(rapid(K(-80, 0, 0), K(60, 0, 0)))
    _, _, p = run(tp, machine=m)
    assert p.limiting[0] == Constraint.VELOCITY_1
    assert p.feed_planned[0] == pytest.approx(600.0 * 60, rel=1e-6)
    assert not [d for d in p.diagnostics if d.code == "AV004"]


def test_short_block_between_stops_is_acceleration_bound():
    # 0.3 mm at F60000 between two exact stops: one step, never near F
    tp = toolpath(line(K(0, 0, 0), K(0.3, 0, 0), feed=60000.0))
    _, _, p = run(tp)
    a = 17000.0
    assert p.cycle_time == pytest.approx(2 * np.sqrt(0.3 / a), rel=1e-5)
    assert Constraint.ACCELERATION_1 <= p.limiting[0] <= Constraint.ACCELERATION_3
    assert not p.diagnostics  # ramps are not feed reductions


def test_cycle_time_per_tool():
    tp = toolpath(line(K(-50, 0, 0), K(0, 0, 0), tool=1), line(K(0, 0, 0), K(0, 50, 0), tool=1),
                  rapid(K(0, 50, 0), K(0, 0, 30), tool=2), line(K(0, 0, 30), K(20, 0, 30), tool=2))
    _, _, p = run(tp)
    assert [(t.tool, t.line) for t in p.tool_times] == [(1, 1), (2, 3)]
    assert p.tool_times[0].start == 0.0
    assert p.tool_times[0].duration == pytest.approx(p.seg_time[:2].sum(), rel=1e-12)
    assert p.tool_times[1].start == pytest.approx(p.tool_times[0].duration, rel=1e-12)
    assert sum(t.duration for t in p.tool_times) == pytest.approx(p.cycle_time, rel=1e-12)


PROGRAM = """G21 G90 G94
G0 X46.75 Y46.75 Z46.75
G1 X-93.25 Y-93.25 Z-93.25 F60000
M2
"""


def test_programmed_mode_actuator_excess_is_an_error_with_its_line():
    """A Cartesian controller at F60000 overdrives 600 mm/s actuators near the corner."""
    m = default_machine()
    m = replace(m, joints=replace(m.joints, velocity_max=(600.0,) * 3))
    r = run_pipeline("edge.ngc", m, Options(feed_mode="programmed"), text=PROGRAM)
    av1 = [d for d in r.diagnostics if d.code == "AV001"]
    assert av1 and all(d.line == 3 for d in av1)
    assert all(d.value > d.limit == 600.0 for d in av1)
    safe = run_pipeline("edge.ngc", m, Options(feed_mode="safe"), text=PROGRAM)
    assert not [d for d in safe.diagnostics if d.code in ("AV001", "AV002", "PT002")]
    assert [d.line for d in safe.diagnostics if d.code == "AV004"] == [3]


def test_inverse_time_feed_is_a_speed_cap_like_any_other():
    """G93 F60 on a 10 mm move: 1/60 min at constant speed = 10 mm/s, plus the ramps."""
    text = "G21 G90 G94\nG0 X0 Y0 Z0\nG93 G1 X10 F60\nM2\n"
    r = run_pipeline("g93.ngc", options=Options(feed_mode="safe"), text=text)
    seg = [i for i, line in enumerate(r.toolpath.line) if line == 3]
    assert len(seg) == 1
    a = 17000.0  # along machine X with y, z fixed, rho_1 = x + const: rho_1' = 1
    v = 10.0
    assert r.plan.seg_time[seg[0]] == pytest.approx(10.0 / v + v / a, rel=1e-6)
    assert r.plan.feed_planned[seg[0]] == pytest.approx(600.0, rel=1e-9)
