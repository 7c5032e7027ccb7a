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
