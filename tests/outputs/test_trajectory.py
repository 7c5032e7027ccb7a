"""The joint trajectory at the servo period: round trips, and rho(t) against the
inverse kinematics (written in tests/outputs/test_program.py) of the path position
at time t, computed here in closed form for the constant-feed law."""

from __future__ import annotations

import numpy as np
import pytest

from orthopost.outputs.atomic import OutputRefused
from orthopost.outputs.trajectory import (COLUMNS, joint_trajectory, read_trajectory,
                                          write_trajectory)

from ._synthetic import arc, dwell, line, result_from_records
from .test_program import ik

F1, F2 = 1200.0, 2400.0  # mm/min
A, B = np.array([-20.0, 10.0, 5.0]), np.array([30.0, -15.0, 25.0])
R = 15.0
DWELL_S = 0.0125


@pytest.fixture(scope="module")
def res():
    a2 = arc(B, B - (R, 0, 0), (0, 0, 1), np.pi / 2, feed=F2, line=4)
    return result_from_records([line(A, B, feed=F1, line=2), dwell(B, DWELL_S, line=3), a2])


def position(t):
    """Tool position (machine frame) at time t: the line at F1, the dwell, the arc at F2."""
    t = np.asarray(t)
    l1 = np.linalg.norm(B - A)
    t1 = l1 / (F1 / 60)
    t2 = t1 + DWELL_S
    p = np.empty((len(t), 3))
    on1 = t <= t1
    p[on1] = A + np.outer(t[on1] / t1, B - A)
    on_d = (t > t1) & (t <= t2)
    p[on_d] = B
    on2 = t > t2
    th = (t[on2] - t2) * (F2 / 60) / R
    c = B - (R, 0, 0)
    p[on2] = c + R * np.stack((np.cos(th), np.sin(th), np.zeros_like(th)), axis=1)
    return p


def test_ticks_at_the_servo_period_up_to_the_cycle_time(res):
    tr = joint_trajectory(res)
    period = res.machine.motion.servo_period
    np.testing.assert_allclose(np.diff(tr.t), period, rtol=1e-12)
    l_total = np.linalg.norm(B - A) / (F1 / 60) + DWELL_S + (R * np.pi / 2) / (F2 / 60)
    assert tr.t[-1] <= l_total < tr.t[-1] + period


def test_rho_is_the_inverse_kinematics_of_the_path_at_each_tick(res):
    tr = joint_trajectory(res)
    expect = ik(res.machine.machine_to_kinematic(position(tr.t)))
    np.testing.assert_allclose(tr.rho, expect, atol=1e-9)


def test_rates_are_the_time_derivatives(res):
    tr = joint_trajectory(res)
    h = 1e-5
    k = res.machine.machine_to_kinematic
    # away from the block ends (the rates jump there: constant feed, no acceleration)
    t = tr.t[5:-5]
    l1 = np.linalg.norm(B - A) / (F1 / 60)
    t = t[(np.abs(t - l1) > 3e-3) & (np.abs(t - l1 - DWELL_S) > 3e-3)]
    sel = np.searchsorted(tr.t, t)
    v = (ik(k(position(t + h))) - ik(k(position(t - h)))) / (2 * h)
    acc = (ik(k(position(t + 1e-3))) - 2 * ik(k(position(t))) + ik(k(position(t - 1e-3)))) / 1e-6
    dw = (t > l1) & (t < l1 + DWELL_S)
    np.testing.assert_allclose(tr.rho_dot[sel], v, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(tr.rho_ddot[sel], acc, rtol=1e-3, atol=1e-3)
    assert np.all(tr.rho_dot[sel][dw] == 0) and dw.sum() >= 5


def test_lines_name_the_source(res):
    tr = joint_trajectory(res)
    assert set(tr.line.tolist()) == {2, 3, 4}


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_round_trip(tmp_path, res, suffix):
    out = tmp_path / f"traj{suffix}"
    done = write_trajectory(out, res)
    tr = joint_trajectory(res)
    assert done.written and done.n_rows == len(tr) and not done.diagnostics
    back = read_trajectory(out)
    assert back.period == pytest.approx(tr.period)
    np.testing.assert_allclose(back.t, tr.t, atol=1e-9)
    np.testing.assert_allclose(back.rho, tr.rho, atol=1e-9)
    np.testing.assert_allclose(back.rho_dot, tr.rho_dot, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(back.rho_ddot, tr.rho_ddot, rtol=1e-8, atol=1e-9)
    np.testing.assert_array_equal(back.line, tr.line)
    if suffix == ".csv":
        assert out.read_text().splitlines()[0] == ",".join(COLUMNS)
    else:
        with np.load(out) as z:
            assert str(z["source_sha256"]) == res.source.sha256


def test_refuses_other_suffixes_and_inputs(tmp_path, res):
    bad = write_trajectory(tmp_path / "t.txt", res)
    assert not bad.written and [d.code for d in bad.diagnostics] == ["IO005"]
    assert not (tmp_path / "t.txt").exists()
    src = tmp_path / "in.csv"
    src.write_text("x")
    with pytest.raises(OutputRefused):
        write_trajectory(src, res, inputs=(str(src),))
    assert src.read_text() == "x"


def test_unreachable_program_writes_nothing(tmp_path):
    far = result_from_records([line((0, 0, 0), (400, 0, 0), feed=1000)])
    done = write_trajectory(tmp_path / "t.npz", far)
    assert not done.written and [d.code for d in done.diagnostics] == ["PT005"]
    assert not (tmp_path / "t.npz").exists()


def test_accelerating_plan_rates_are_derivatives_and_within_limits():
    """With the acceleration-limited law the trajectory's rho_dot is the time
    derivative of its rho (finite differences) and rho_ddot stays within limits."""
    import os

    from orthopost.pipeline import Options, run

    path = os.path.join(os.path.dirname(__file__), "..", "..", "samples", "programs", "pocket.ngc")
    res = run(path, options=Options(feed_mode="safe"))
    tr = joint_trajectory(res, period=1e-4)
    m = res.machine
    fd = np.gradient(tr.rho, tr.t, axis=0)
    err = np.abs(fd - tr.rho_dot).max(axis=1)
    assert np.percentile(err, 99) < 1e-3 * m.velocity_max.min()
    assert (np.abs(tr.rho_ddot) / m.acceleration_max).max() <= 1.005
    assert (np.abs(tr.rho_ddot) / m.acceleration_max).max() > 0.5
