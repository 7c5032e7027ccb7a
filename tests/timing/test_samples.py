"""Finite-difference verification of the planned motion on every sample program."""

from pathlib import Path

import numpy as np
import pytest

from orthopost.pipeline import Options, run

from ._oracle import fd_rates, ik

PROGRAMS = sorted((Path(__file__).resolve().parents[2] / "samples" / "programs").glob("*.ngc"))


@pytest.mark.parametrize("program", PROGRAMS, ids=lambda p: p.name)
def test_safe_plan_respects_every_actuator_limit(program):
    r = run(str(program), options=Options(feed_mode="safe"))
    p, smp, m = r.plan, r.samples, r.machine
    assert not [d for d in p.diagnostics if d.code == "PT002"]
    assert (np.diff(p.t) >= 0).all() and np.isfinite(p.t).all()
    rho = ik(smp.p)  # the package-independent IK
    v, a = fd_rates(p.t, smp.dwell, rho)
    ok_v = np.isfinite(v).all(axis=1)
    ok_a = np.isfinite(a).all(axis=1)
    assert (np.abs(v[ok_v]) <= m.velocity_max * 1.005).all()
    assert (np.abs(a[ok_a]) <= m.acceleration_max * 1.005).all()
    # every step at most as fast as the constant-feed law (F, actuator-capped rapids)
    const = run(str(program), options=Options(feed_mode="constant")).plan
    assert p.cycle_time >= const.cycle_time * (1 - 1e-9)
    # the actuator checks read the plan's own rates: no AV001/AV002 in safe mode
    assert not [d for d in r.diagnostics if d.code in ("AV001", "AV002")]


@pytest.mark.parametrize("program", PROGRAMS, ids=lambda p: p.name)
def test_programmed_plan_is_complete(program):
    r = run(str(program), options=Options(feed_mode="programmed"))
    p = r.plan
    assert np.isfinite(p.t).all() and (np.diff(p.t) >= 0).all()
    assert p.cycle_time == pytest.approx(p.seg_time.sum(), rel=1e-9)
    assert sum(tt.duration for tt in p.tool_times) == pytest.approx(p.cycle_time, rel=1e-9)


def test_arc_end_a_hair_off_the_next_line():
    """CAM arcs end within the radius tolerance of the next block's start: the sampled
    path then has a tiny kink one step into the line, which finite differences feel."""
    from ._oracle import K, arc, line, run, toolpath

    c = np.array(K(0, 0, 0))
    true_end = c + (0.0, 1.0, 0.0)  # quarter turn of r = 1 mm from (1, 0, 0)
    off = tuple(true_end - (0.0, 0.0005, 0.0))  # 0.5 µm short, along the next line
    tp = toolpath(line(K(-20, 1e-9, 0), tuple(c + (1.0, 0, 0)), feed=6000.0),
                  arc(tuple(c + (1.0, 0, 0)), tuple(c), (0, 0, 1), np.pi / 2, end=off, feed=6000.0),
                  line(off, tuple(np.array(off) + (0, 20.0, 0)), feed=6000.0))  # a corner
    for step in (0.5, 0.024):
        samples, joints, p = run(tp, "safe", max_step=step)
        assert not [d for d in p.diagnostics if d.code == "PT002"], step
        v, a = fd_rates(p.t, samples.dwell, ik(samples.p))
        assert np.abs(a).max() <= 17000.0 * 1.005, step
        assert np.nanmax(np.abs(p.rho_ddot)) <= 17000.0 * (1 + 1e-9), step
