"""The jerk-limited time law (``plan(..., jerk=True)``, timing/jerk.py).

Oracles: the closed-form time of the rest-to-rest jerk-limited (7-phase)
S-curve, written here; the package-independent IK of tests/timing/_oracle.py,
differentiated here by divided differences (exact for a cubic on any grid);
rs274-free gen_hsm output for a CAM-like path.
"""

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner

from orthopost.cli import main
from orthopost.densify import densify
from orthopost.kinematics import evaluate
from orthopost.machine import default_machine
from orthopost.pipeline import Options, run as run_pipeline
from orthopost.timing import plan
from tests.conftest import ROOT, SAMPLES, gen_hsm

from ._oracle import K, PathMode, arc, ik, line, toolpath

SCHEMA = json.loads((ROOT / "orthopost" / "outputs" / "schemas" / "report.schema.json").read_text())


def s_curve_time(L, V, A, J):
    """Rest-to-rest time over ``L`` (mm) with speed, acceleration and jerk limits
    ``V`` (mm/s), ``A`` (mm/s²), ``J`` (mm/s³): the time-optimal 7-phase profile.

    Accelerating from rest to ``v`` takes ``v/A + A/J`` (if ``v >= A²/J``, the
    acceleration reaches ``A``) or ``2 sqrt(v/J)``, over ``v`` times half that.
    """
    def ramp(v):
        return v / A + A / J if v * J >= A * A else 2.0 * math.sqrt(v / J)

    if V * ramp(V) <= L:  # cruises at V
        return L / V + ramp(V)
    if L >= 2.0 * A ** 3 / J ** 2:  # peak speed v with A reached: L = v (v/A + A/J)
        v = 0.5 * A * (-A / J + math.sqrt((A / J) ** 2 + 4.0 * L / A))
        return 2.0 * ramp(v)
    return 4.0 * (L / (2.0 * J)) ** (1.0 / 3.0)  # neither: four jerk phases


def run(tp, mode="safe", machine=None, max_step=0.5, jerk=True):
    machine = machine or default_machine()
    samples = densify(tp, max_step=max_step)
    joints = evaluate(samples, machine)
    return samples, joints, plan(tp, samples, joints, machine, mode=mode, jerk=jerk)


def fd_rates(t, dwell, rho):
    """Velocity (steps), acceleration (samples) and jerk (steps) of rho(t) (n, 3) by
    divided differences on the planned motion times (dwells taken out)."""
    dt = np.diff(t) - dwell[:-1]
    v = np.diff(rho, axis=0) / dt[:, None]
    a = np.diff(v, axis=0) / (0.5 * (dt[:-1] + dt[1:]))[:, None]  # 2 f[t0, t1, t2]
    j = np.diff(a, axis=0) / ((dt[:-2] + dt[1:-1] + dt[2:]) / 3.0)[:, None]  # 6 f[t0..t3]
    return v, a, j


def assert_within_limits(t, dwell, p_machine, m, rtol=5e-3):
    v, a, j = fd_rates(t, dwell, ik(p_machine))
    for rate, lim in ((v, m.velocity_max), (a, m.acceleration_max), (j, m.jerk_max)):
        ok = np.isfinite(rate).all(axis=1)
        assert ok.mean() > 0.9
        assert (np.abs(rate[ok]) <= np.asarray(lim) * (1 + rtol)).all(), \
            (np.abs(rate[ok]) / lim).max(axis=0)
    return np.abs(j).max(axis=0) / m.jerk_max


def test_closed_form_oracle_is_continuous():
    """The three regimes of the oracle meet at their boundaries."""
    A, J = 17000.0, 5e5
    L0 = 2 * A ** 3 / J ** 2  # a_max just reached without cruise
    assert s_curve_time(L0 * (1 - 1e-9), 1e9, A, J) == pytest.approx(
        s_curve_time(L0 * (1 + 1e-9), 1e9, A, J), rel=1e-6)
    V = A * A / J  # reaching V just reaches a_max
    assert V / A + A / J == pytest.approx(2 * math.sqrt(V / J))


# -- (a) a straight line: the 7-phase S-curve ------------------------------------------
@pytest.mark.parametrize("feed, length, regime", [
    (60000.0, 100.0, "v and a reached"),
    (30000.0, 100.0, "v reached, a not (V < A²/J)"),
    (6000.0, 100.0, "v reached, a not, slow"),
    (60000.0, 60.0, "a reached, v not"),
    (60000.0, 30.0, "neither"),
    (60000.0, 10.0, "neither, short"),
])
def test_straight_line_is_the_s_curve(feed, length, regime):
    m = default_machine()
    A, J = m.acceleration_max[0], m.jerk_max[0]
    # along e_x through the isotropic point's leg plane: rho_1 = x + L, rho_1' = 1
    tp = toolpath(line(K(-76.75, 0, 0), K(-76.75 + length, 0, 0), feed=feed))
    samples, joints, p = run(tp, "safe", m)
    best = s_curve_time(length, feed / 60.0, A, J)
    assert p.cycle_time >= best * (1 - 1e-6)  # nothing beats the optimum
    assert p.cycle_time <= best * 1.005, regime  # and the law is within 0.5 % of it
    assert p.utilisation.jerk_checked
    assert not [d for d in p.diagnostics if d.severity >= 2]
    util = assert_within_limits(p.t, samples.dwell, samples.p, m)
    if feed >= 30000.0:  # ramps over many samples: the differences resolve the jerk phases
        assert util[0] > 0.95  # actuator 1's jerk limit is what binds
    assert p.speed[0] == 0 and p.speed[-1] == 0
    assert p.seg_time.sum() == pytest.approx(p.cycle_time, rel=1e-12)


def test_straight_line_under_a_slower_jerk_limit():
    """J = 100 m/s³, a_max 17 m/s²: the jerk phases take 0.17 s each way."""
    m = default_machine()
    m = replace(m, joints=replace(m.joints, jerk_max=(1e5,) * 3))
    tp = toolpath(line(K(-76.75, 0, 0), K(23.25, 0, 0), feed=60000.0))
    samples, _, p = run(tp, "safe", m)
    best = s_curve_time(100.0, 1000.0, 17000.0, 1e5)
    assert best * (1 - 1e-6) <= p.cycle_time <= best * 1.005
    assert_within_limits(p.t, samples.dwell, samples.p, m)


# -- (b) corners, arcs, CAM output ------------------------------------------------------
def _corner(mode_words):
    a, b, c = K(-40, 0, 0), K(20, 0, 0), K(20, 50, 0)
    return toolpath(line(a, b, feed=30000.0, **mode_words), line(b, c, feed=30000.0, **mode_words))


@pytest.mark.parametrize("words", [{}, dict(path_mode=2, blend_tolerance=0.05)],
                         ids=["exact-stop", "G64-P0.05"])
def test_corner_respects_every_limit(words):
    if words:
        words = dict(path_mode=PathMode.BLEND, blend_tolerance=0.05)
    m = default_machine()
    samples, _, p = run(_corner(words), "safe", m)
    assert not [d for d in p.diagnostics if d.code == "PT002"]
    assert p.utilisation.jerk_checked
    assert_within_limits(p.t, samples.dwell, samples.p, m)
    _, _, p_acc = run(_corner(words), "safe", m, jerk=False)
    assert p.cycle_time >= p_acc.cycle_time
    if not words:  # exact stop: at rest at the vertex
        j = int(np.argmin(np.abs(samples.s - 60.0)))
        assert p.speed[j] == 0.0


def test_small_arc_between_lines_respects_every_limit():
    """Line, 3 mm quarter arc (tangent), line at F9000: curvature jumps twice."""
    m = default_machine()
    c = np.array(K(-10, -10, 0))
    r = 3.0
    p1 = c + (r, 0.0, 0.0)
    a = arc(p1, c, (0, 0, 1), np.pi / 2, feed=9000.0)
    p2 = np.array(a["end"])
    tp = toolpath(line(tuple(p1 + (0, -30, 0)), tuple(p1), feed=9000.0), a,
                  line(tuple(p2), tuple(p2 + (-30, 0, 0)), feed=9000.0))
    samples, _, p = run(tp, "safe", m, max_step=0.25)
    assert not [d for d in p.diagnostics if d.code == "PT002"]
    assert_within_limits(p.t, samples.dwell, samples.p, m)
    # the jerk law is slower than the acceleration law, never faster
    _, _, p_acc = run(tp, "safe", m, max_step=0.25, jerk=False)
    assert p.cycle_time >= p_acc.cycle_time




@pytest.mark.parametrize("header", [False, True], ids=["G61", "G64-P0.01"])
def test_cam_output_respects_every_limit(header, tmp_path):
    g = gen_hsm()
    text = g.generate(400, seed=5, header=header)
    table = tmp_path / "tools.tbl"
    table.write_text(g.tool_table())
    opts = Options(jerk=True)
    opts = replace(opts, gcode=replace(opts.gcode, tool_table=str(table)))
    r = run_pipeline("hsm.ngc", options=opts, text=text)
    p, smp, m = r.plan, r.samples, r.machine
    assert len(smp) > 1000
    assert p.utilisation.jerk_checked
    assert not [d for d in r.diagnostics if d.code in ("PT002", "AV001", "AV002", "AV003")]
    assert_within_limits(p.t, smp.dwell, smp.p, m)
    plain = run_pipeline("hsm.ngc", options=replace(opts, jerk=False), text=text).plan
    assert p.cycle_time >= plain.cycle_time


def test_sample_programs_respect_every_limit():
    for program in sorted(SAMPLES.glob("*.ngc")):
        r = run_pipeline(str(program), options=Options(jerk=True))
        assert not [d for d in r.plan.diagnostics if d.code == "PT002"], program.name
        ok = r.joints.reachable
        t, smp = r.plan.t, r.samples
        v, a, j = fd_rates(t, smp.dwell, ik(smp.p))
        for rate, lim in ((v, r.machine.velocity_max), (a, r.machine.acceleration_max),
                          (j, r.machine.jerk_max)):
            fin = np.isfinite(rate).all(axis=1)
            assert (np.abs(rate[fin]) <= np.asarray(lim) * 1.005).all(), program.name
        assert ok.any()


# -- (c) jerk off: today's law, unchanged -----------------------------------------------
def test_jerk_off_is_the_acceleration_law():
    m = default_machine()
    tp = toolpath(line(K(-76.75, 0, 0), K(23.25, 0, 0), feed=60000.0))
    samples = densify(tp, max_step=0.5)
    joints = evaluate(samples, m)
    for mode in ("safe", "programmed"):
        default = plan(tp, samples, joints, m, mode=mode)
        off = plan(tp, samples, joints, m, mode=mode, jerk=False)
        np.testing.assert_array_equal(default.t, off.t)
        np.testing.assert_array_equal(default.speed, off.speed)
        assert not off.utilisation.jerk_checked
    a = m.acceleration_max[0]
    safe = plan(tp, samples, joints, m)
    assert safe.cycle_time == pytest.approx(100.0 / 1000.0 + 1000.0 / a, rel=1e-5)  # trapezoid
    assert Options().jerk is False


def test_constant_law_has_no_jerk_limit():
    m = default_machine()
    tp = toolpath(line(K(0, 0, 0), K(10, 0, 0)))
    samples = densify(tp, max_step=0.5)
    with pytest.raises(ValueError, match="no jerk limit"):
        plan(tp, samples, evaluate(samples, m), m, mode="constant", jerk=True)


# -- (d) programmed: a Cartesian jerk-limited controller, AV003 at its line --------------
def _edge_arc(f_fast):
    """Line 1 slow, line 2 a 5 mm quarter arc near the workspace edge, line 3 tangent on."""
    c = np.array(K(-105, -105, -105))
    p1 = c + (5.0, 0.0, 0.0)
    a = arc(p1, c, (0, 0, 1), np.pi / 2, feed=f_fast)
    p2 = np.array(a["end"])
    return toolpath(line(tuple(p1 + (0, -20, 0)), tuple(p1), feed=600.0), a,
                    line(tuple(p2), tuple(p2 + (-20, 0, 0)), feed=f_fast))


def test_programmed_too_fast_near_the_edge_is_av003_at_its_line():
    m = default_machine()
    samples, _, p = run(_edge_arc(9000.0), "programmed", m)
    av3 = [d for d in p.diagnostics if d.code == "AV003"]
    assert av3 and {d.line for d in av3} == {2}  # the arc, not the slow line before it
    d = av3[0]
    assert d.unit == "mm/s^3" and d.limit == m.jerk_max[0] and d.value > d.limit * 1.005
    assert "programmed feeds" in d.message
    # the oracle agrees that the arc's actuators exceed their jerk limit
    _, _, j = fd_rates(p.t, samples.dwell, ik(samples.p))
    seg = samples.segment[2:-1]  # jerk step k arrives at sample k + 1; stencil k-1 .. k+2
    worst = np.nanmax(np.abs(j), axis=1) / m.jerk_max[0]
    assert worst[seg == 1].max() > 1.005 and worst[seg == 0].max() < 1.0
    # the programmed law without a jerk limit does not check jerk; a slower feed passes
    _, _, unchecked = run(_edge_arc(9000.0), "programmed", m, jerk=False)
    assert not [d for d in unchecked.diagnostics if d.code == "AV003"]
    assert not unchecked.utilisation.jerk_checked
    _, _, slow = run(_edge_arc(1200.0), "programmed", m)
    assert not [d for d in slow.diagnostics if d.code == "AV003"]
    # the safe law keeps the same program within every limit
    s2, _, safe = run(_edge_arc(9000.0), "safe", m)
    assert not [d for d in safe.diagnostics if d.code == "PT002"]
    assert_within_limits(safe.t, s2.dwell, s2.p, m)


# -- (e) the command line ------------------------------------------------------------------
def _cli(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def test_cli_jerk_limit_end_to_end(tmp_path):
    import jsonschema

    program = SAMPLES / "pocket.ngc"
    on, off = tmp_path / "on.json", tmp_path / "off.json"
    r = _cli("check", program, "--jerk-limit", "--json", on)
    assert r.exit_code == 0, r.output
    assert _cli("check", program, "--json", off).exit_code == 0
    rep_on, rep_off = json.loads(on.read_text()), json.loads(off.read_text())
    jsonschema.validate(rep_on, SCHEMA)
    jsonschema.validate(rep_off, SCHEMA)
    f_on, f_off = rep_on["files"][0], rep_off["files"][0]
    assert f_on["extrema"]["jerk_checked"] is True
    assert all(0 < u <= 1.005 for u in f_on["extrema"]["jerk_utilisation"])
    assert f_off["extrema"]["jerk_checked"] is False and f_off["extrema"]["jerk_utilisation"] is None
    assert f_on["cycle_time"] > f_off["cycle_time"]  # jerk-limited motion is slower
    # post: the joint program's header reports the verified jerk
    out = tmp_path / "pocket-j.ngc"
    r = _cli("post", program, "-o", out, "--jerk-limit")
    assert r.exit_code == 0, r.output
    header = out.read_text().split("\n", 40)
    util = next(h for h in header if "peak utilisation" in h)
    assert " jerk X " in util and "not planned" not in util
    # a law without a jerk limit is a usage error
    r = _cli("check", program, "--jerk-limit", "--feed-mode", "constant")
    assert r.exit_code == 2 and "--jerk-limit" in r.output


def test_cli_programmed_jerk_av003_fails(tmp_path):
    """A too-fast arc near the edge under --feed programmed --jerk-limit: AV003, exit 1."""
    prog = tmp_path / "edge.ngc"
    prog.write_text("G21 G90 G94 G17\nG0 X-73.25 Y-98.25 Z-78.25\nG1 X-73.25 Y-78.25 F600\n"
                    "G3 X-78.25 Y-73.25 I-5 J0 F9000\nG1 X-98.25 Y-73.25\nM2\n")
    rep = tmp_path / "edge.json"
    r = _cli("check", prog, "--feed-mode", "programmed", "--jerk-limit", "--json", rep)
    assert r.exit_code == 1
    diags = json.loads(rep.read_text())["files"][0]["diagnostics"]
    assert {d["line"] for d in diags if d["code"] == "AV003"} == {4}
    assert json.loads(rep.read_text())["files"][0]["extrema"]["jerk_checked"] is True
    # without --jerk-limit jerk is not checked: no AV003
    _cli("check", prog, "--feed-mode", "programmed", "--json", rep)
    assert not [d for d in json.loads(rep.read_text())["files"][0]["diagnostics"]
                if d["code"] == "AV003"]


# -- the verification's estimator, and failures are never accepted -------------------------
def test_verification_jerk_is_exact_for_a_cubic_on_any_grid():
    from orthopost.timing.verify import finite_differences

    t = np.concatenate(([0.0], np.cumsum(np.random.default_rng(7).uniform(0.1, 2.0, 40))))
    rho = np.stack((t ** 3 / 6.0, -2.0 * t ** 3 + t * t, np.zeros_like(t)))  # jerk 1, -12, 0
    _, acc, jerk = finite_differences(rho, np.diff(t))
    np.testing.assert_allclose(jerk[:, 1:-1], np.array([[1.0], [-12.0], [0.0]]) + 0 * jerk[:, 1:-1],
                               rtol=1e-9, atol=1e-9)
    centroid = (t[:-2] + t[1:-1] + t[2:]) / 3.0  # acc is exact at its stencil's centroid
    np.testing.assert_allclose(acc[0, 1:-1], centroid, rtol=1e-9)


def test_a_plan_left_unrepaired_is_reported_not_accepted(monkeypatch):
    """With the repair rounds cut to one filtering, what the repair fixes in pocket.ngc
    shows up as PT002 at a line of the program, and the oracle agrees a limit is exceeded."""
    import orthopost.timing.jerk as jerk_law

    program = str(SAMPLES / "pocket.ngc")
    good = run_pipeline(program, options=Options(jerk=True))
    assert not [d for d in good.diagnostics if d.code == "PT002"]
    monkeypatch.setattr(jerk_law, "REPAIRS", 1)
    r = run_pipeline(program, options=Options(jerk=True))
    bad, samples, m = r.plan, r.samples, r.machine
    pt2 = [d for d in bad.diagnostics if d.code == "PT002"]
    assert pt2 and bad.utilisation.jerk_checked and not r.passed
    assert {d.line for d in pt2} <= set(r.toolpath.line.tolist())  # lines of its moves
    v, a, j = fd_rates(bad.t, samples.dwell, ik(samples.p))
    worst = max(np.nanmax(np.abs(a) / m.acceleration_max), np.nanmax(np.abs(j) / m.jerk_max),
                np.nanmax(np.abs(v) / m.velocity_max))
    assert worst > 1.005
    assert max(d.value / d.limit for d in pt2) == pytest.approx(worst, rel=1e-3)


def test_a_block_the_jerk_law_holds_below_its_feed_says_jerk():
    """20 mm at F30000: the acceleration law reaches 500 mm/s (sqrt(A L) = 583), the
    S-curve cannot (it needs 500 * 2 sqrt(500 / J) = 31.6 mm): JERK_1, actuator 1."""
    from orthopost.timing import Constraint

    tp = toolpath(line(K(-76.75, 0, 0), K(-56.75, 0, 0), feed=30000.0))
    _, _, acc_law = run(tp, jerk=False)
    assert acc_law.limiting[0] == Constraint.FEED
    _, _, p = run(tp)
    assert p.limiting[0] == Constraint.JERK_1
    assert p.feed_planned[0] < 30000.0 * 0.99
    # a long move at the same feed reaches it: FEED
    _, _, long = run(toolpath(line(K(-76.75, 0, 0), K(23.25, 0, 0), feed=30000.0)))
    assert long.limiting[0] == Constraint.FEED


def test_dwell_between_two_s_curves():
    """Two 50 mm moves at F6000 around a 1.5 s dwell: two S-curves plus the dwell, at rest
    through it (the filtered motion stands still exactly for the dwell)."""
    from orthopost.gcode.toolpath import SegmentKind

    m = default_machine()
    tp = toolpath(line(K(-50, 0, 0), K(0, 0, 0), feed=6000.0),
                  dict(kind=SegmentKind.DWELL, start=K(0, 0, 0), end=K(0, 0, 0), dwell=1.5),
                  line(K(0, 0, 0), K(50, 0, 0), feed=6000.0))
    samples, _, p = run(tp, "safe", m)
    one = s_curve_time(50.0, 100.0, m.acceleration_max[0], m.jerk_max[0])
    assert p.cycle_time == pytest.approx(2 * one + 1.5, rel=1e-6)
    assert p.seg_time[1] == pytest.approx(1.5)
    j = int(np.flatnonzero(samples.dwell > 0)[0])
    assert p.speed[j] == 0.0 and p.t[j + 1] - p.t[j] > 1.5
    assert_within_limits(p.t, samples.dwell, samples.p, m)


def test_range_and_spread_minima_against_loops():
    from orthopost.timing._fir import range_min, spread_min

    rng = np.random.default_rng(3)
    for _ in range(100):
        n = int(rng.integers(1, 80))
        v = rng.uniform(0.0, 10.0, n)
        lo = np.arange(n) - rng.integers(0, 25, n)
        hi = np.arange(n) + rng.integers(0, 25, n)
        lc, hc = np.clip(lo, 0, n - 1), np.clip(hi, 0, n - 1)
        want_range = [v[lc[k]:hc[k] + 1].min() for k in range(n)]
        want_spread = [min(v[j] for j in range(n) if lc[j] <= k <= hc[j]) for k in range(n)]
        np.testing.assert_array_equal(range_min(v, lo, hi), want_range)
        np.testing.assert_array_equal(spread_min(v, lo, hi), want_spread)
