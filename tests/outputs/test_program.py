"""Joint-space program: point selection and program text.

Oracles: direct kinematics by Newton iteration on the closed-form inverse
kinematics written here (not orthopost's closed-form DK), distances to lines
and circles in closed form, dense sampling for the helix, block durations from
the plan's arrival times, brute-force optimal block counts.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from orthopost.gcode.toolpath import SegmentKind
from orthopost.outputs.atomic import OutputRefused
from orthopost.outputs.program import (
    LINE_LIMIT,
    joint_program_text,
    select_points,
    write_joint_program,
)

from ._synthetic import arc, line, mixed_result, result_from_records

L = 310.0


# -- independent kinematics and geometry --------------------------------------------------
def ik(p):
    """rho_x = x + sqrt(L² - y² - z²), cyclically (DESIGN.md §2)."""
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    return np.stack((x + np.sqrt(L**2 - y**2 - z**2), y + np.sqrt(L**2 - x**2 - z**2),
                     z + np.sqrt(L**2 - x**2 - y**2)), axis=1)


def dk_newton(rho, p0):
    """Solve ik(p) = rho by Newton from p0, with a central-difference Jacobian."""
    p = p0.copy()
    h = 1e-5
    for _ in range(8):
        r = ik(p) - rho
        J = np.empty((len(p), 3, 3))
        for k in range(3):
            e = np.zeros(3)
            e[k] = h
            J[:, :, k] = (ik(p + e) - ik(p - e)) / (2 * h)
        p = p - np.linalg.solve(J, r[:, :, None])[:, :, 0]
    return p


def dist_to_segment(tp, seg, q_machine):
    """Distance of machine-frame points to segment ``seg``: lines and planar arcs in
    closed form; a helix by projection onto a fine polyline of it (chord error 1e-7 mm)."""
    a, b = tp.start[seg], tp.end[seg]
    if tp.kind[seg] != SegmentKind.ARC:
        d = b - a
        w = np.clip((q_machine - a) @ d / (d @ d), 0, 1)
        return np.linalg.norm(q_machine - (a + w[:, None] * d), axis=1)
    c, n, sw = tp.center[seg], tp.normal[seg], tp.sweep[seg]
    v0 = a - c
    rise = (b - a) @ n
    R = np.linalg.norm(v0)
    rel = q_machine - c
    zn = rel @ n
    if abs(rise) < 1e-12:
        r = np.linalg.norm(rel - np.outer(zn, n), axis=1)
        return np.hypot(r - R, zn)
    w0 = np.cross(n, v0)
    u = np.linspace(0, 1, 40001)
    th = u * sw
    path = c + np.outer(np.cos(th), v0) + np.outer(np.sin(th), w0) + np.outer(u * rise, n)
    i = np.argmin(np.linalg.norm(path[None] - q_machine[:, None], axis=2), axis=1)
    best = np.full(len(q_machine), np.inf)
    for j0 in (i - 1, i):
        j0 = np.clip(j0, 0, len(u) - 2)
        p0, d = path[j0], path[j0 + 1] - path[j0]
        w = np.clip(np.einsum("ij,ij->i", q_machine - p0, d) / np.einsum("ij,ij->i", d, d), 0, 1)
        best = np.minimum(best, np.linalg.norm(q_machine - p0 - w[:, None] * d, axis=1))
    return best


def kept_checks(res, sel, per_block=9):
    """Largest distance of DK(joint chord) from the path, per block, by the oracles."""
    m = res.machine
    worst = np.zeros(len(sel) - 1)
    lam = (np.arange(per_block) + 0.5) / per_block
    for k in range(len(sel) - 1):
        r = sel.rho[k] + lam[:, None] * (sel.rho[k + 1] - sel.rho[k])
        p0 = np.repeat(((m.machine_to_kinematic(res.samples.p[max(sel.sample[k], 0)]))[None]),
                       per_block, 0)
        pk = dk_newton(r, p0)
        q = m.kinematic_to_machine(pk)
        worst[k] = dist_to_segment(res.toolpath, int(sel.segment[k]), q).max()
    return worst


@pytest.fixture(scope="module")
def mixed():
    return mixed_result()


@pytest.fixture(scope="module")
def mixed_sel(mixed):
    return select_points(mixed)


# -- selection ------------------------------------------------------------------------------
def test_keeps_every_segment_end_dwell_and_event_point(mixed, mixed_sel):
    smp, tp = mixed.samples, mixed.toolpath
    ends = (smp.seg_first + smp.seg_count - 1)[smp.seg_count > 0]
    kept = set(mixed_sel.sample.tolist())
    assert 0 in kept and set(ends.tolist()) <= kept
    assert set(np.flatnonzero(smp.dwell > 0).tolist()) <= kept
    for ev in tp.events:
        at = min(smp.seg_first[ev.segment] - 1, len(smp) - 1) if ev.segment < len(tp) else len(smp) - 1
        assert at in kept
    # no block straddles two segments: each block's end sample is on the block's segment
    real = mixed_sel.sample[1:] >= 0
    assert np.array_equal(smp.segment[mixed_sel.sample[1:][real]], mixed_sel.segment[real])
    assert np.all(np.diff(mixed_sel.t) >= 0)


def test_every_block_within_the_chord_tolerance_by_an_independent_check(mixed, mixed_sel):
    tol = mixed.machine.post.chord_tolerance
    rng = np.random.default_rng(1)
    blocks = rng.choice(len(mixed_sel) - 1, size=120, replace=False)
    # include the worst block the code itself saw, and the blocks of every segment kind
    blocks = np.unique(np.concatenate((blocks, [np.argmax(mixed_sel.deviation)])))
    worst = np.array([kept_checks(mixed, _pair(mixed_sel, k))[0] for k in blocks])
    # the budget leaves room for rounding the words to 4 decimals
    assert worst.max() <= tol - np.sqrt(3) * 0.5e-4 * 0.5
    assert worst.max() > 0.5 * tol  # the blocks are not needlessly short


def _pair(sel, k):
    return dataclasses.replace(sel, sample=sel.sample[k:k + 2], rho=sel.rho[k:k + 2],
                               t=sel.t[k:k + 2], duration=sel.duration[k:k + 1],
                               segment=sel.segment[k:k + 1], deviation=sel.deviation[k:k + 1],
                               budget=sel.budget[k:k + 1])


def test_block_count_is_close_to_optimal():
    """Brute force: the fewest blocks of samples whose joint chords stay in budget."""
    res = result_from_records([line((-80, 60, 30), (-50, 70, 10), feed=2000)], chord=1e-3)
    sel = select_points(res)
    n = len(res.samples)
    tol = res.machine.post.chord_tolerance
    budget = tol - np.sqrt(3) * 0.5e-4 * res.joints.psi[:, -1].max()
    rho, p = res.joints.rho, res.samples.p
    a, d = p[0], p[-1] - p[0]
    ok = np.zeros((n, n), bool)
    lam = (np.arange(1, 32) - 0.5) / 31
    for i in range(n - 1):
        for j in range(i + 1, min(n, i + 20)):
            r = rho[i] + lam[:, None] * (rho[j] - rho[i])
            q = res.machine.kinematic_to_machine(dk_newton(r, np.repeat(
                res.machine.machine_to_kinematic(p[i])[None], len(lam), 0)))
            w = (q - a) @ d / (d @ d)
            dev = np.linalg.norm(q - (a + w[:, None] * d), axis=1).max()
            ok[i, j] = dev <= budget
    best = np.full(n, 10**9)
    best[0] = 0
    for j in range(1, n):
        best[j] = min(best[i] + 1 for i in range(max(0, j - 20), j) if ok[i, j])
    assert len(sel) - 1 <= best[-1] + 1
    assert len(sel) - 1 < n - 1  # fewer blocks than samples


def test_more_blocks_where_the_kinematics_bend_more():
    """Two 20 mm lines where the Cartesian curvature of a joint-space line
    (|J rho''(s)|, 0.82/L and 2.49/L: the extremes over the prescribed cube)
    differs by 3x: a chord's deviation grows as curvature x length², so the
    blocks should be about sqrt(3) times shorter on the second one."""
    o = 26.75  # K origin is at machine (-26.75, -26.75, -26.75)

    def seg(c_k, t):
        c, t = np.array(c_k) + o, np.array(t) / np.linalg.norm(t)
        return result_from_records([line(c - 10 * t, c + 10 * t, feed=1000)], max_step=0.05)

    # (fine samples, so that block lengths are not quantised to 0.5 mm; the budget is
    # also smaller at the far corner, where psi_max, and with it the rounding term, is larger)
    low = len(select_points(seg((-120.5, -93.3, -107.5), (-0.477, -0.580, 0.661)))) - 1
    high = len(select_points(seg((59.8, 72.9, 71.9), (0.112, -0.973, -0.203)))) - 1
    assert 1.5 * low < high < 2.5 * low


def test_looser_tolerance_fewer_blocks(mixed):
    assert len(select_points(mixed, chord_tolerance=0.01)) < 0.5 * len(select_points(mixed))


def test_small_arcs_are_refined_on_the_analytic_path():
    """An R = 2 mm arc: densify spends the whole 1 µm on its Cartesian chords, so
    joint-space points between the samples are needed; they lie on the circle."""
    res = result_from_records([arc((10, 0, 0), (8, 0, 0), (0, 0, 1), np.pi, feed=600)])
    sel = select_points(res)
    inserted = sel.sample < 0
    assert inserted.any()
    pk = res.machine.machine_to_kinematic(np.array([8.0, 0, 0]))
    p = dk_newton(sel.rho[inserted], np.repeat(pk[None], inserted.sum(), 0))
    r = np.linalg.norm(p[:, :2] - pk[:2], axis=1)
    np.testing.assert_allclose(r, 2.0, atol=1e-9)
    np.testing.assert_allclose(p[:, 2], pk[2], atol=1e-9)


def test_short_blocks_flagged_at_their_source_line():
    # 0.004 mm at 600 mm/min = 0.4 ms < 1 ms servo period
    res = result_from_records([line((0, 0, 0), (5, 0, 0), feed=600, line=3),
                               line((5, 0, 0), (5.004, 0, 0), feed=600, line=4),
                               line((5.004, 0, 0), (8, 0, 0), feed=600, line=5)])
    sel = select_points(res)
    pt = [d for d in sel.diagnostics if d.code == "PT001"]
    assert len(pt) == 1 and pt[0].line == 4
    assert pt[0].value == pytest.approx(0.004 / 10.0, rel=1e-9)
    assert pt[0].limit == res.machine.motion.servo_period


# -- program text -----------------------------------------------------------------------------
def blocks_of(text, letters="XYZ"):
    """(kind, words) of every motion line, parsed with a regex written here."""
    out = []
    for ln in text.splitlines():
        ln = re.sub(r"\(.*?\)", "", ln).strip()
        m = re.match(r"(?:N\d+\s+)?G([01])\s+(.*)$", ln)
        if m:
            words = {w[0]: float(w[1:]) for w in m.group(2).split()}
            out.append((int(m.group(1)), words))
    return out


def test_header_and_modes(mixed):
    text = joint_program_text(mixed)
    lines = text.splitlines()
    assert lines[0].startswith("(orthopost ")
    assert mixed.source.sha256 in text and mixed.machine.sha256 in text
    assert f"{mixed.plan.cycle_time:.6g} s" in text
    assert "velocity X" in text and "acceleration X" in text and "stroke X" in text
    assert "G21 G90 G93 G61" in lines
    assert lines[-1] == "M2"
    assert all(len(x) <= LINE_LIMIT for x in lines)
    assert all(x.count("(") == x.count(")") <= 1 for x in lines)


def test_every_g1_has_an_f_that_reproduces_the_planned_duration(mixed, mixed_sel):
    text = joint_program_text(mixed, selection=mixed_sel)
    blocks = blocks_of(text)[1:]  # after the positioning G0
    t, dw = mixed.plan.t, mixed.samples.dwell
    smp = mixed_sel.sample
    real = np.flatnonzero((smp[1:] >= 0) & (smp[:-1] >= 0))
    rapid = mixed.toolpath.kind[mixed_sel.segment] == SegmentKind.RAPID
    checked = 0
    for k in real.tolist():
        g, words = blocks[k]
        assert g == (0 if rapid[k] else 1)
        if g == 1:
            planned = t[smp[k + 1]] - t[smp[k]] - dw[smp[k]]
            assert 60.0 / words["F"] == pytest.approx(planned, rel=1e-6)
            checked += 1
        else:
            assert "F" not in words
    assert checked > 100
    assert all("F" in w for g, w in blocks if g == 1)


def test_joint_words_are_actuator_commands(mixed, mixed_sel):
    m = mixed.machine
    off = (1.5, -2.25, 100.0)
    m2 = dataclasses.replace(m, joints=dataclasses.replace(m.joints, encoder_offset=off))
    res = type(mixed)(**{**vars(mixed), "machine": m2})
    blocks = blocks_of(joint_program_text(res, selection=mixed_sel))
    words = np.array([[w["X"], w["Y"], w["Z"]] for _, w in blocks])
    smp = mixed_sel.sample
    real = smp >= 0
    expect = ik(m.machine_to_kinematic(mixed.samples.p[smp[real]])) - np.array(off)
    np.testing.assert_allclose(words[real], expect, atol=0.5e-4 + 1e-9)


def test_post_options_letters_precision_numbers_preamble(mixed, mixed_sel):
    m = mixed.machine
    post = dataclasses.replace(m.post, axis_letters=("A", "B", "C"), precision=6,
                               line_numbers=True, line_number_start=100, line_number_step=5,
                               preamble="G17\n(warm up)", postamble="G0 A300 B300 C300")
    res = type(mixed)(**{**vars(mixed), "machine": dataclasses.replace(m, post=post)})
    text = joint_program_text(res, selection=mixed_sel)
    body = [x for x in text.splitlines() if not x.startswith("(")]
    assert body[0] == "N100 G21 G90 G93 G61"
    assert body[1] == "G17" and "(warm up)" in text
    nums = [int(x.split()[0][1:]) for x in body if x.startswith("N")]
    assert nums == list(range(100, 100 + 5 * len(nums), 5))
    g1 = [x for x in body if " G1 " in x]
    assert re.fullmatch(r"N\d+ G1 A-?\d+\.\d{6} B-?\d+\.\d{6} C-?\d+\.\d{6} F[\d.]+", g1[0])
    assert body[-2] == "G0 A300 B300 C300" and body[-1].endswith("M2")


def test_events_dwells_and_comments_carried_over(mixed):
    plain = joint_program_text(mixed)
    with_comments = joint_program_text(mixed, comments=True)
    lines = plain.splitlines()
    assert "S12000 M3" in lines and "M8" in lines and "M5 M9" in lines
    assert "T2 M6" in lines  # the tool length offset (G43 H2) is not carried to the joints
    assert not any("G43" in x or "H2" in x for x in lines)
    assert "G4 P0.5" in lines
    assert "(finish the bore)" not in plain and "(finish the bore)" in with_comments
    # order: spindle before the first feed move, dwell after the line it follows,
    # the tool change before the arcs, M5 M9 after the last move
    first_g1 = next(i for i, x in enumerate(lines) if x.startswith("G1"))
    assert lines.index("S12000 M3") < first_g1
    g4 = lines.index("G4 P0.5")
    assert lines[g4 - 1].startswith("G1") and lines.index("T2 M6") > g4
    last_move = max(i for i, x in enumerate(lines) if x.startswith(("G0", "G1")))
    assert lines.index("M5 M9") > last_move


def test_rapids_as_timed_g1(mixed, mixed_sel):
    text = joint_program_text(mixed, selection=mixed_sel, rapids="G1")
    kinds = [g for g, _ in blocks_of(text)]
    assert kinds[0] == 0 and set(kinds[1:]) == {1}


def test_write_is_atomic_and_refuses_inputs(tmp_path, mixed):
    out = tmp_path / "joints.ngc"
    summ = write_joint_program(out, mixed)
    assert summ.written and out.read_text().endswith("M2\n")
    assert summ.n_points == len(select_points(mixed))
    assert summ.max_deviation <= mixed.machine.post.chord_tolerance
    src = tmp_path / "part.ngc"
    src.write_text("G0 X0\n")
    with pytest.raises(OutputRefused):
        write_joint_program(src, mixed, inputs=(str(src),))
    assert src.read_text() == "G0 X0\n"
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_unreachable_points_are_not_written(tmp_path):
    res = result_from_records([line((0, 0, 0), (400, 0, 0), feed=1000)])
    out = tmp_path / "x.ngc"
    summ = write_joint_program(out, res)
    assert not summ.written and not out.exists()
    assert [d.code for d in summ.diagnostics] == ["PT005"]


def test_default_tolerance_is_the_machine_files(mixed):
    m = mixed.machine
    loose = type(mixed)(**{**vars(mixed), "machine": dataclasses.replace(
        m, post=dataclasses.replace(m.post, chord_tolerance=0.01))})
    a = select_points(loose)
    b = select_points(mixed, chord_tolerance=0.01)
    np.testing.assert_array_equal(a.sample, b.sample)
    assert a.deviation.max() > 1e-3 >= select_points(mixed).deviation.max()


def test_too_coarse_precision_is_refused(tmp_path, mixed):
    m = mixed.machine
    coarse = type(mixed)(**{**vars(mixed), "machine": dataclasses.replace(
        m, post=dataclasses.replace(m.post, precision=2))})  # rounding alone: up to 8.7 um
    summ = write_joint_program(tmp_path / "c.ngc", coarse)
    assert not summ.written and "PT003" in [d.code for d in summ.diagnostics]


def test_write_verifies_by_replay(tmp_path, mixed):
    summ = write_joint_program(tmp_path / "v.ngc", mixed)
    assert summ.replay is not None and summ.replay.passed and summ.replay.n_checked > 1000
    assert summ.max_deviation == max(summ.replay.max_deviation, select_points(mixed).deviation.max())
    unverified = write_joint_program(tmp_path / "u.ngc", mixed, verify=False)
    assert unverified.replay is None
    assert (tmp_path / "u.ngc").read_text() == (tmp_path / "v.ngc").read_text()


@pytest.mark.parametrize("precision", [0, 1, 3, 4, 6, 8])
def test_integer_formatting_equals_percent_formatting(precision):
    """The motion lines built with integer arithmetic are byte for byte what Python's
    % formatting writes ('%.{p}f' words, '%.10g' F words, positional), on random values
    and on the hard ones: exact rounding ties, negative values rounding to zero, F next
    to powers of ten, F that %g would write with an exponent."""
    from orthopost.outputs.program import _motion_text

    rng = np.random.default_rng(precision)
    k = 4000
    cmd = rng.uniform(-600, 600, (k, 3)) * 10.0 ** rng.integers(-6, 1, (k, 1))
    cmd[:20] = [[0.03125, -0.03125, 2.5], [-0.00001, -0.0, 0.0], [999.99995, 9999.5, -0.5],
                [1e-9, -1e-9, 123.456789], *([[1.0, 2.0, 3.0]] * 16)]
    feed = 10.0 ** rng.uniform(-5, 11, k)
    feed[:16] = [1e-4, 9.9999999999e-5, 1e10, 9999999999.4, 9999999999.6, 1.0, 10.0, 100.0,
                 0.1, 60.0, 4833.685635, 1.00000000005, 2.5, 0.00012345678905, 123456.78905,
                 7.241379310]
    g0 = rng.random(k) < 0.2
    letters = ("X", "Y", "Z")
    xyz = f"X%.{precision}f Y%.{precision}f Z%.{precision}f"
    want = []
    for (x, y, z), f, r in zip(cmd.tolist(), feed.tolist(), g0.tolist()):
        line = ("G0 " if r else "G1 ") + xyz % (x, y, z)
        if not r:
            fw = f"{f:.10g}"
            if "e" in fw:
                fw = np.format_float_positional(f, precision=10, unique=False,
                                                fractional=False, trim="-")
            line += " F" + fw
        want.append(line)
    text, ends = _motion_text(cmd, g0, feed, letters, precision, xyz)
    got = text.split("\n")[:-1]
    assert got == want
    np.testing.assert_array_equal(ends, np.cumsum([len(x) + 1 for x in want]))
