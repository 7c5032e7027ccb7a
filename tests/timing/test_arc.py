"""(c) A small-radius arc: the centripetal term rho''·s_dot² binds, not F.

Three turns of r = 2 mm around the isotropic point at F30000 (500 mm/s):
v²/r would be 125 m/s², seven times the actuators' 17 m/s².  The oracle is the
package-independent IK of _oracle.py, differentiated numerically.
"""

import numpy as np
import pytest

from orthopost.timing import Constraint

from ._oracle import K, arc, fd_rates, ik, run, toolpath

A = 17000.0
R = 2.0


def circle_path(turns=3):
    return toolpath(arc(K(R, 0, 0), K(0, 0, 0), (0, 0, 1), 2 * np.pi * turns, end=K(R, 0, 0),
                        feed=30000.0))


def curvature_cap(samples):
    """min_i a_max / |rho_i''(s)| at every sample, rho'' by central differences of the IK."""
    th = np.arctan2(samples.p[:, 1] - K(0, 0, 0)[1], samples.p[:, 0] - K(0, 0, 0)[0])
    h = 1e-3 / R  # angle step of a 1 µm path step
    ctr = np.array(K(0, 0, 0))

    def at(t):
        return ctr + R * np.stack((np.cos(t), np.sin(t), np.zeros_like(t)), axis=1)

    d2 = (ik(at(th + h)) - 2 * ik(at(th)) + ik(at(th - h))) / (R * h) ** 2
    with np.errstate(divide="ignore"):  # an actuator that does not bend: no cap
        return (A / np.abs(d2)).min(axis=1)


def test_centripetal_term_binds():
    samples, joints, p = run(circle_path())
    cap = curvature_cap(samples)
    mid = (samples.s > samples.s[-1] / 3) & (samples.s < 2 * samples.s[-1] / 3)
    # never above the curvature cap (1e-3: the oracle's own differencing error)
    assert (p.speed[mid] ** 2 <= cap[mid] * 1.001).all()
    # far below F, and at least the constant speed that the tightest point allows
    assert p.speed[mid].max() < 0.5 * 500.0
    assert p.speed[mid].min() >= np.sqrt(cap.min()) * 0.99
    assert Constraint.ACCELERATION_1 <= p.limiting[0] <= Constraint.ACCELERATION_3
    assert 0.5 * 30000 > p.feed_planned[0]


def test_arc_joint_rates_are_within_limits_and_the_limit_is_used():
    samples, joints, p = run(circle_path())
    v, a = fd_rates(p.t, samples.dwell, ik(samples.p))
    assert np.abs(a).max() <= A * 1.005
    assert np.abs(a).max() >= A * 0.9  # the plan uses what the actuators have
    assert np.abs(v).max() <= 1200.0 * 1.005
    assert not [d for d in p.diagnostics if d.code == "PT002"]


def test_feed_reduction_is_reported_as_av004():
    _, _, p = run(circle_path())
    av4 = [d for d in p.diagnostics if d.code == "AV004"]
    assert len(av4) == 1 and av4[0].line == 1
    assert av4[0].value < av4[0].limit == 30000.0
