"""(b) A 90-degree corner: exact stop by default; under G64 P, the blend bound.

The corner is at the isotropic point (J = I, n_i = e_i), where the second
derivative of rho along a curve with unit tangent t and curvature vector c is
rho_i'' = c_i - |t - t_i e_i|² / L (DESIGN.md §2 with p_dot = t, p_ddot = c).
"""

import math

import numpy as np
import pytest

from orthopost.machine import default_machine
from orthopost.timing import Constraint

from ._oracle import K, L, PathMode, fd_rates, ik, line, run, toolpath

A = 17000.0


def corner(feed=30000.0, mode=PathMode.EXACT_PATH, tol=float("nan")):
    return toolpath(line(K(-50, 0, 0), K(0, 0, 0), feed=feed, path_mode=mode, blend_tolerance=tol),
                    line(K(0, 0, 0), K(0, 50, 0), feed=feed, path_mode=mode, blend_tolerance=tol))


def trapezoid(length, v, a):
    return length / v + v / a if v * v / a < length else 2 * math.sqrt(length / a)


def corner_sample(samples):
    return int(samples.seg_first[1]) - 1


def test_exact_stop_at_a_sharp_corner():
    samples, _, p = run(corner())
    assert p.speed[corner_sample(samples)] == 0.0
    # two independent rest-to-rest moves; actuator 1 then 2 carries the motion (rho' = 1)
    assert p.cycle_time == pytest.approx(2 * trapezoid(50.0, 500.0, A), rel=1e-5)
    assert p.limiting.tolist() == [Constraint.FEED, Constraint.FEED]


def test_blend_bound_under_g64_p():
    P = 0.005  # mm
    samples, _, p = run(corner(mode=PathMode.BLEND, tol=P))
    phi = math.pi / 2
    r = P * math.cos(phi / 2) / (1 - math.cos(phi / 2))
    # on the blend arc at the vertex: |rho_x''| peaks at the arc's end (t = e_y,
    # c = -e_x / r): 1/r + 1/L
    v_blend = math.sqrt(A / (1 / r + 1 / L))
    # the planner samples the arc at 17 points and divides by cos(phi / 32), the
    # most a sampled sinusoid can miss its peak by: never faster, at most that slower
    v = p.speed[corner_sample(samples)]
    assert v_blend * math.sqrt(math.cos(phi / 32)) * (1 - 1e-6) <= v <= v_blend
    exact = run(corner())[2]
    assert p.cycle_time < exact.cycle_time


def test_sampled_corner_bound_with_a_loose_tolerance():
    """With P = 1 mm the blend arc allows more than the sampled path does."""
    samples, joints, p = run(corner(mode=PathMode.BLEND, tol=1.0))
    j = corner_sample(samples)
    ds_mean = 0.5  # both neighbouring steps are 0.5 mm long
    jump = 1.0  # |rho_1' out - rho_1' in| = |0 - 1|
    v_sampled = math.sqrt(0.5 * A * ds_mean / jump)
    assert p.speed[j] == pytest.approx(v_sampled, rel=1e-4)
    # and the joint motion through the vertex stays within the acceleration limit
    v, a = fd_rates(p.t, samples.dwell, ik(samples.p))
    assert np.abs(a).max() <= A * 1.005
    assert not p.diagnostics


def test_exact_stop_mode_stops_at_a_straight_junction():
    tp = toolpath(line(K(-50, 0, 0), K(0, 0, 0), path_mode=PathMode.EXACT_STOP),
                  line(K(0, 0, 0), K(50, 0, 0), path_mode=PathMode.EXACT_STOP))
    samples, _, p = run(tp)
    assert p.speed[corner_sample(samples)] == 0.0


def test_exact_path_passes_a_straight_junction_at_speed():
    tp = toolpath(line(K(-50, 0, 0), K(0, 0, 0)), line(K(0, 0, 0), K(50, 0, 0)))
    samples, _, p = run(tp)
    assert p.speed[corner_sample(samples)] == pytest.approx(50.0, rel=1e-9)
    assert p.cycle_time == pytest.approx(trapezoid(100.0, 50.0, A), rel=1e-5)
