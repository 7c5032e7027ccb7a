"""(a) A straight line: the planned time is the closed-form trapezoid (or triangle).

Along e_x through the isotropic point's leg plane (y = z = 0 in K), rho_x = x + L,
so rho_x' = 1 and rho_x'' = 0: actuator 1's acceleration limit is the tool's;
the other two actuators move at most |x| / sqrt(L² - x²) < 0.26 as fast.
"""

import math

import numpy as np
import pytest

from orthopost.machine import default_machine
from orthopost.timing import Constraint

from ._oracle import K, line, run, toolpath


def trapezoid(length, v, a):
    """Rest-to-rest time over ``length`` at cruise ``v`` and acceleration ``a``."""
    if v * v / a >= length:  # never reaches v: triangle
        return 2.0 * math.sqrt(length / a)
    return length / v + v / a


@pytest.mark.parametrize("feed, length, max_step", [
    (3000.0, 100.0, 0.5),     # 50 mm/s: the ramps fit inside the first step
    (60000.0, 100.0, 0.5),    # 1000 mm/s: 29 mm ramps over many steps
    (60000.0, 20.0, 0.5),     # triangle: never reaches F
    (24000.0, 60.0, 0.13),    # odd sampling
])
def test_trapezoid_safe(feed, length, max_step):
    m = default_machine()
    a = m.acceleration_max[0]
    tp = toolpath(line(K(-76.75, 0, 0), K(-76.75 + length, 0, 0), feed=feed))
    samples, joints, p = run(tp, "safe", m, max_step=max_step)
    assert p.cycle_time == pytest.approx(trapezoid(length, feed / 60, a), rel=1e-5)
    assert p.speed[0] == 0 and p.speed[-1] == 0
    assert not [d for d in p.diagnostics if d.severity >= 2]


def test_trapezoid_programmed_uses_cartesian_acceleration():
    m = default_machine()
    a = m.motion.cartesian_acceleration
    tp = toolpath(line(K(0, -50, 0), K(0, 40, 0), feed=30000.0))
    _, _, p = run(tp, "programmed", m)
    assert p.cycle_time == pytest.approx(trapezoid(90.0, 500.0, a), rel=1e-5)


def test_cruise_speed_is_the_feed_and_reported():
    tp = toolpath(line(K(-50, 0, 0), K(50, 0, 0), feed=6000.0))
    _, _, p = run(tp, "safe")
    mid = len(p.speed) // 2
    assert p.speed[mid] == pytest.approx(100.0, rel=1e-12)
    assert p.limiting[0] == Constraint.FEED
    assert p.feed_planned[0] == pytest.approx(6000.0, rel=1e-9)
    # times never decrease and end at the cycle time
    assert (np.diff(p.t) > 0).all() and p.t[-1] == pytest.approx(p.cycle_time)


def test_dwell_stops_and_adds_time():
    m = default_machine()
    a = m.acceleration_max[0]
    from orthopost.gcode.toolpath import SegmentKind
    tp = toolpath(line(K(-50, 0, 0), K(0, 0, 0), feed=6000.0),
                  dict(kind=SegmentKind.DWELL, start=K(0, 0, 0), end=K(0, 0, 0), dwell=1.5),
                  line(K(0, 0, 0), K(50, 0, 0), feed=6000.0))
    samples, _, p = run(tp, "safe", m)
    j = int(np.flatnonzero(samples.dwell > 0)[0])
    assert p.speed[j] == 0.0
    assert p.cycle_time == pytest.approx(2 * trapezoid(50.0, 100.0, a) + 1.5, rel=1e-5)
    assert p.seg_time[1] == pytest.approx(1.5)
    assert p.seg_time.sum() == pytest.approx(p.cycle_time, rel=1e-12)
