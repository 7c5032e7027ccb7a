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


def _bend(phi, mode, tol, feed=30000.0):
    out = K(50 * math.cos(phi), 50 * math.sin(phi), 0)
    return toolpath(line(K(-50, 0, 0), K(0, 0, 0), feed=feed, path_mode=mode, blend_tolerance=tol),
                    line(K(0, 0, 0), out, feed=feed, path_mode=mode, blend_tolerance=tol))


def test_blend_bound_under_g64_p():
    """A 20-degree corner under G64 P0.01, at the 0.5 mm step.

    On the blend arc the tangent turns from e_x by theta in [0, phi] with curvature
    c = (-sin theta, cos theta, 0) / r, so rho_x'' = -sin theta / r - sin² theta / L and
    rho_y'' = cos theta / r - cos² theta / L: the largest is rho_y'' at the arc's start,
    1/r - 1/L (above sin phi / r + sin² phi / L).  The sampled-corner bound
    (0.5 A ds / sin phi) is looser, and passing beats stopping (v² > A ds)."""
    P, phi, ds = 0.01, math.radians(20), 0.5
    samples, _, p = run(_bend(phi, PathMode.BLEND, P))
    r = P * math.cos(phi / 2) / (1 - math.cos(phi / 2))
    assert 1 / r - 1 / L > math.sin(phi) / r + math.sin(phi) ** 2 / L
    x_blend = A / (1 / r - 1 / L)
    assert A * ds < x_blend < 0.5 * A * ds / math.sin(phi)  # the blend bound binds
    v_blend = math.sqrt(x_blend)
    # the planner samples the arc at 17 points and divides by cos(phi / 32), the
    # most a sampled sinusoid can miss its peak by: never faster, at most that slower
    v = p.speed[corner_sample(samples)]
    assert v_blend * math.sqrt(math.cos(phi / 32)) * (1 - 1e-6) <= v <= v_blend
    exact = run(_bend(phi, PathMode.EXACT_PATH, float("nan")))[2]
    assert exact.speed[corner_sample(samples)] == 0.0
    assert p.cycle_time < exact.cycle_time
    _, a = fd_rates(p.t, samples.dwell, ik(samples.p))
    assert np.abs(a).max() <= A * 1.005


def test_a_corner_slower_to_pass_than_to_stop_at_is_an_exact_stop():
    """A 90-degree corner under G64 P0.005 at the 0.5 mm step: its blend speed (14 mm/s)
    would hold both 0.5 mm steps at it (0.07 s); stopping and ramping out is faster
    (passing wins only where v² > A ds)."""
    samples, _, p = run(corner(mode=PathMode.BLEND, tol=0.005))
    assert p.speed[corner_sample(samples)] == 0.0
    exact = run(corner())[2]
    assert p.cycle_time == pytest.approx(exact.cycle_time, rel=1e-12)


def test_passed_corners_of_cam_output_verify():
    """G64 P0.01 CAM output (bench/gen_hsm.py with its tool-change header): every passed
    corner's finite-difference actuator acceleration stays within the limit.  (Once the
    steps next to a passed vertex left it at their own speed, 3-17 % over.)"""
    import os
    import tempfile

    from orthopost.densify import densify
    from orthopost.gcode import GcodeOptions, interpret
    from orthopost.kinematics import evaluate
    from orthopost.timing import plan
    from tests.conftest import gen_hsm

    g = gen_hsm()
    m = default_machine()
    text = g.generate(4000, seed=3, header=True)
    with tempfile.TemporaryDirectory() as d:
        table = os.path.join(d, "tools.tbl")
        with open(table, "w") as f:
            f.write(g.tool_table())
        tp = interpret(text, "hsm.ngc", GcodeOptions(tool_table=table))
    samples = densify(tp, max_step=0.5)
    joints = evaluate(samples, m)
    p = plan(tp, samples, joints, m, mode="safe")
    assert not [d for d in p.diagnostics if d.code == "PT002"]
    passed = np.count_nonzero(p.speed[samples.seg_first[1:] - 1] > 0)
    assert passed > 100  # the program does pass corners
    _, a = fd_rates(p.t, samples.dwell, ik(samples.p))
    assert np.nanmax(np.abs(a)) <= A * 1.005


def test_sampled_corner_bound_with_a_loose_tolerance():
    """With P = 1 mm the blend arc allows more than the sampled path does (20 degrees)."""
    phi = math.radians(20)
    samples, joints, p = run(_bend(phi, PathMode.BLEND, 1.0))
    j = corner_sample(samples)
    ds_mean = 0.5  # both neighbouring steps are 0.5 mm long
    # the largest change of an actuator's slope at the vertex: rho_2' goes 0 -> sin phi (the
    # chords of the two steps, which the finite differences see, turn a little less)
    q = ik(samples.p[j - 1:j + 2])
    chords = np.abs((q[2] - q[1]) / ds_mean - (q[1] - q[0]) / ds_mean).max()
    jump = max(math.sin(phi), chords)
    v_sampled = math.sqrt(0.5 * A * ds_mean / jump)
    # never above the bound; the other terms at the vertex (the half of the limit the
    # corner leaves, rho'' along the leaving line) take a few tenths of a percent
    assert 0.99 * v_sampled <= p.speed[j] <= v_sampled
    assert A * ds_mean < p.speed[j] ** 2  # worth passing: faster than a stop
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
