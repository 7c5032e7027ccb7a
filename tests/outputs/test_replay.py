"""The replay check: the emitted program read back alone, against the programmed path."""

from __future__ import annotations

import glob
import os

import numpy as np
import pytest

from orthopost.gcode.toolpath import SegmentKind
from orthopost.machine import default_machine
from orthopost.outputs.program import build_joint_program
from orthopost.outputs.replay import (
    DWELL,
    FEED,
    RAPID,
    Moves,
    parse_joint_program,
    path_distance,
    path_geometry,
    replay,
    replay_path,
)

from ._synthetic import arc, line, mixed_result, result_from_records

SAMPLES = sorted(glob.glob(os.path.join(os.path.dirname(__file__), "..", "..", "samples",
                                        "programs", "*.ngc")))


@pytest.fixture(scope="module")
def mixed():
    return mixed_result()


@pytest.fixture(scope="module")
def mixed_prog(mixed):
    return build_joint_program(mixed)


def moves_of(prog, res):
    m = res.machine
    mv, problems = parse_joint_program(prog.text, m.post.axis_letters, m.joints.encoder_offset)
    assert problems == []
    return mv


# -- geometry -------------------------------------------------------------------------------
def test_distance_to_lines_and_arcs_in_closed_form():
    m = default_machine()
    R = 12.0
    recs = [line((0, 0, 0), (10, 0, 0)),
            arc((10, 0, 0), (10 - R, 0, 0), (0, 0, 1), np.pi / 2),
            arc((-2, 12, 0), (-2, 12, -5), (0, 1, 0), np.pi, rise=3.0)]
    res = result_from_records(recs, m)
    g = path_geometry(res.toolpath, m)
    K = m.machine_to_kinematic
    # line: 0.3 mm off its middle, and 2 mm beyond its end along it
    q = K(np.array([[5, 0.3, 0], [12, 0, 0], [5, 0, -0.4]]))
    np.testing.assert_allclose(path_distance(g, [0, 0, 0], q), [0.3, 2.0, 0.4], atol=1e-12)
    # planar arc: at 30 degrees, 0.01 mm outside the circle and 0.02 above its plane
    c = np.array([10 - R, 0, 0])
    a = np.radians(30)
    q = K(c + [(R + 0.01) * np.cos(a), (R + 0.01) * np.sin(a), 0.02])[None]
    assert path_distance(g, [1], q, [1 / 3])[0] == pytest.approx(np.hypot(0.01, 0.02), abs=1e-12)
    # beyond the arc's end angle (120 deg): the distance to its end point
    q = K(c + [R * np.cos(np.radians(120)), R * np.sin(np.radians(120)), 0.0])[None]
    end = np.array([10 - R, R, 0])
    assert path_distance(g, [1], q, [1.0])[0] == pytest.approx(
        np.linalg.norm(c + [R * np.cos(np.radians(120)), R * np.sin(np.radians(120)), 0] - end))
    # helix: points on it are at 0; 0.01 mm radially off, between 0.01 cos(pitch) and 0.01
    tp = res.toolpath
    u = np.linspace(0.05, 0.95, 7)
    v0 = tp.start[2] - tp.center[2]
    w0 = np.cross(tp.normal[2], v0)
    th = u * tp.sweep[2]
    on = tp.center[2] + np.outer(np.cos(th), v0) + np.outer(np.sin(th), w0) + np.outer(u * 3.0, tp.normal[2])
    assert path_distance(g, np.full(7, 2), K(on), u).max() < 1e-12
    rad = (on - tp.center[2] - np.outer(u * 3.0, tp.normal[2])) / 5.0
    d = path_distance(g, np.full(7, 2), K(on + 0.01 * rad), u)
    pitch = np.arctan(3.0 / (5.0 * np.pi))
    assert np.all(d <= 0.01 + 1e-12) and np.all(d >= 0.01 * np.cos(pitch) - 1e-12)


# -- reading back -----------------------------------------------------------------------------
def test_parse_reads_what_the_writer_meant(mixed, mixed_prog):
    mv = moves_of(mixed_prog, mixed)
    sel = mixed_prog.selection
    motion = mv.kind != DWELL
    np.testing.assert_allclose(mv.rho[motion], sel.rho, atol=0.5e-4 + 1e-12)
    feed = mv.kind[motion][1:] == FEED
    np.testing.assert_allclose(mv.duration[motion][1:][feed], sel.duration[feed], rtol=1e-9)
    assert list(mv.duration[mv.kind == DWELL]) == [0.5]


def test_parse_reports_malformed_blocks():
    mv, problems = parse_joint_program("G21 G90 G94\nG0 X1 Y2 Z3\nG1 X2 F100\nG4\n")
    assert [ln for ln, _ in problems] == [3, 4]
    assert list(mv.kind) == [RAPID, FEED, DWELL]
    np.testing.assert_array_equal(mv.rho[1], [2, 2, 3])


# -- replay ----------------------------------------------------------------------------------
def test_replay_passes_on_the_written_program(mixed, mixed_prog):
    rep = replay(moves_of(mixed_prog, mixed), mixed)
    assert rep.passed, [d.format() for d in rep.diagnostics]
    # dense check, finer than the writer's own (4 points per 0.5 mm of block)
    dense = replay(moves_of(mixed_prog, mixed), mixed, points_per_step=16, screen=False)
    assert dense.passed and dense.max_deviation <= 1e-3
    assert dense.n_checked > 3 * rep.n_checked


def test_replay_path_holds_the_segments_windows_and_no_sample_array(mixed, mixed_prog):
    """What the streamed writer's replay thread keeps of a chunk: per moving segment its
    planned window and its window on the fastest clock, computed here from their
    definitions (a segment's samples run from the sample before its first to its last;
    the fastest clock sums max_i |d rho_i| / v_i,max over sample steps), and no array
    of the samples' -- the replay of the program against it passes as against the run."""
    smp, plan, rho = mixed.samples, mixed.plan, np.asarray(mixed.joints.rho)
    path = replay_path(mixed)
    moving = [g for g in range(len(mixed.toolpath)) if smp.seg_count[g] > 0]
    assert path.moving.tolist() == moving and path.n_samples == len(smp)
    vmax = np.asarray(mixed.machine.velocity_max)
    clock = np.concatenate(([0.0], np.cumsum(np.max(np.abs(np.diff(rho, axis=0)) / vmax, axis=1))))
    for k, g in enumerate(moving):
        first, last = smp.seg_first[g] - 1, smp.seg_first[g] + smp.seg_count[g] - 1
        assert path.T0[k] == plan.t[first] + smp.dwell[first] and path.T1[k] == plan.t[last]
        assert path.rapid[k] == (mixed.toolpath.kind[g] == SegmentKind.RAPID)
        np.testing.assert_allclose([path.C0[k], path.C1[k]], clock[[first, last]], rtol=1e-12)
    assert path.rapid.any()  # (the fixture has rapids: the fastest clock is made)
    for arr in (path.moving, path.rapid, path.T0, path.T1, path.C0, path.C1):
        assert len(arr) == len(moving)
        assert not any(np.shares_memory(arr, x) for x in (rho, plan.t, smp.dwell))
    rep = replay(moves_of(mixed_prog, mixed), path)
    assert rep.passed, [d.format() for d in rep.diagnostics]
    assert rep.max_deviation <= 1e-3 and rep.n_checked > len(moving)


def test_replay_catches_points_left_out(mixed, mixed_prog):
    mv = moves_of(mixed_prog, mixed)
    motion = np.flatnonzero(mv.kind != DWELL)
    sel = mixed_prog.selection
    # drop every other interior point of the 3000 mm/min line, keeping the block times
    on_line = np.flatnonzero(sel.segment == 2) + 1  # kept points ending blocks on segment 2
    drop = motion[on_line[:-1][::2]]
    keep = np.setdiff1d(np.arange(len(mv)), drop)
    dur = mv.duration.copy()
    dur[drop + 1] += mv.duration[drop]
    bad = Moves(mv.kind[keep], mv.rho[keep], dur[keep], mv.line[keep])
    rep = replay(bad, mixed)
    assert [d.code for d in rep.diagnostics] == ["PT003"]
    assert rep.max_deviation > 1.5e-3  # twice the length: about four times the deviation


def test_replay_catches_a_too_fast_program(mixed, mixed_prog):
    mv = moves_of(mixed_prog, mixed)
    fast = Moves(mv.kind, mv.rho, mv.duration / 40.0, mv.line)
    rep = replay(fast, mixed)
    assert [d.code for d in rep.diagnostics] == ["PT004"]
    assert rep.velocity_utilisation.max() > 1.0


def test_replay_catches_a_program_of_another_shape(mixed, mixed_prog):
    """The program's first moves (the rapid in) are missing: it starts with feed
    moves where the toolpath starts with a rapid."""
    mv = moves_of(mixed_prog, mixed)
    first_feed = int(np.flatnonzero(mv.kind == FEED)[0])
    keep = np.r_[0, first_feed:len(mv)]
    rep = replay(Moves(mv.kind[keep], mv.rho[keep], mv.duration[keep], mv.line[keep]), mixed)
    assert [d.code for d in rep.diagnostics] == ["PT005"]
    assert not rep.passed


@pytest.mark.parametrize("path", SAMPLES, ids=os.path.basename)
def test_replay_passes_on_every_sample_program(path):
    from orthopost.pipeline import run

    res = run(path)
    prog = build_joint_program(res)
    assert not [d for d in prog.diagnostics if d.code in ("PT003", "PT005")]
    rep = replay(moves_of(prog, res), res, points_per_step=8)
    assert rep.passed, [d.format() for d in rep.diagnostics]
    assert rep.max_deviation <= res.machine.post.chord_tolerance


@pytest.mark.rs274
@pytest.mark.parametrize("path", SAMPLES, ids=os.path.basename)
def test_rs274_reads_every_sample_program_and_its_replay_passes(path):
    from orthopost.pipeline import run

    from .test_program_rs274 import rs274_moves

    res = run(path)
    prog = build_joint_program(res)
    mv = rs274_moves(prog.text)
    np.testing.assert_allclose(mv.rho[mv.kind != DWELL], prog.selection.rho, atol=1e-4)
    rep = replay(mv, res)
    assert rep.passed, [d.format() for d in rep.diagnostics]


def _hsm_result(tmp_path, n_lines=400, seed=3, inch=False):
    """A CAM-style program (bench/gen_hsm.py): short G1 runs, small arcs in three planes,
    helices, rounded coordinates (so arc end radii differ from start radii by ~1 µm)."""
    from orthopost.pipeline import run
    from tests.conftest import gen_hsm

    src = tmp_path / "hsm.ngc"
    src.write_text(gen_hsm().generate(n_lines, seed=seed, inch=inch))
    return run(str(src))


@pytest.mark.parametrize("inch", [False, True], ids=["mm", "inch"])
def test_replay_passes_on_a_cam_style_program(tmp_path, inch):
    # inch programs (4 decimals of an inch) have arcs whose end radius differs from
    # the start radius by up to a few µm: the arc's every point must be on the path
    res = _hsm_result(tmp_path, n_lines=3000 if inch else 400, seed=12 if inch else 3, inch=inch)
    assert np.isfinite(res.joints.rho).all()
    prog = build_joint_program(res)
    assert not [d for d in prog.diagnostics if d.code in ("PT003", "PT005")]
    rep = replay(moves_of(prog, res), res, points_per_step=16)
    assert rep.max_deviation <= res.machine.post.chord_tolerance
    assert not [d for d in rep.diagnostics if d.code != "PT004"], rep.diagnostics
    # arc ends are the programmed end points, not the start radius's
    tp = res.toolpath
    from orthopost.kinematics import direct

    ends = np.flatnonzero(prog.selection.sample >= 0)
    seg_end = (res.samples.seg_first + res.samples.seg_count - 1)
    is_end = np.isin(prog.selection.sample[ends], seg_end[res.samples.seg_count > 0])
    p, _ = direct(prog.selection.rho[ends[is_end]], res.machine.L)
    segs = res.samples.segment[prog.selection.sample[ends[is_end]]]
    np.testing.assert_allclose(res.machine.kinematic_to_machine(p), tp.end[segs], atol=1e-9)


@pytest.mark.rs274
def test_rs274_replay_of_a_cam_style_program(tmp_path):
    from .test_program_rs274 import rs274_moves

    res = _hsm_result(tmp_path, seed=5)
    prog = build_joint_program(res)
    rep = replay(rs274_moves(prog.text), res)
    assert rep.passed, [d.format() for d in rep.diagnostics]


@pytest.mark.parametrize("rotation", [
    ((0.0, 1.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),   # machine X along K's y
    ((0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),    # a reflection (X and Y swapped)
], ids=["rotated", "reflected"])
def test_replay_with_a_rotated_work_frame(rotation):
    import dataclasses

    m = default_machine()
    m = dataclasses.replace(m, frame=dataclasses.replace(m.frame, rotation=rotation))
    res = mixed_result(m)
    prog = build_joint_program(res)
    rep = replay(moves_of(prog, res), res, points_per_step=8)
    assert rep.passed, [d.format() for d in rep.diagnostics]
    assert rep.max_deviation > 0.5e-3


def test_plain_g1_reader_equals_the_general_word_loop(monkeypatch):
    """parse_joint_program reads its own plain G1 lines as arrays (and by one regex match
    where that does not apply); forcing every line through the general word loop must
    give the same moves."""
    import re
    from dataclasses import replace

    import numpy as np

    import orthopost
    from orthopost.outputs import replay as R
    from orthopost.outputs.program import build_joint_program
    from tests.conftest import SAMPLES

    for name, post in (("arcs.ngc", {}), ("pocket.ngc", {"line_numbers": True,
                                                        "axis_letters": ("A", "B", "C")})):
        r = orthopost.run(str(SAMPLES / name))
        m = r.machine
        if post:
            m = replace(m, post=replace(m.post, **post))
            r = replace(r, machine=m)
        text = build_joint_program(r).text
        fast = R.parse_joint_program(text, m.post.axis_letters, m.joints.encoder_offset)
        with monkeypatch.context() as mp:
            mp.setattr(R, "_PLAIN_G1", re.compile(r"(?!)"))  # matches nothing
            mp.setattr(R, "_VECTOR_READER", False)
            slow = R.parse_joint_program(text, m.post.axis_letters, m.joints.encoder_offset)
        assert fast[1] == slow[1] == []
        assert len(fast[0].kind) > 100
        for f in ("kind", "rho", "duration", "line"):
            np.testing.assert_array_equal(getattr(fast[0], f), getattr(slow[0], f))


def test_array_reader_reads_numbers_as_float_does_and_leaves_odd_lines_to_the_word_loop():
    """The plain-line reader against Python's float() on every number (random values of
    every magnitude and sign the writer can produce), and odd lines (wrong letters, a
    double point, a plus sign, an exponent, a missing word, F = 0, before G93) read by the
    word loop exactly as before."""
    import numpy as np

    from orthopost.outputs import replay as R

    rng = np.random.default_rng(3)
    vals = rng.uniform(-500, 500, (400, 3))
    f = 10.0 ** rng.uniform(-4, 6, 400)
    good = [f"G1 X{x:.4f} Y{y:.6f} Z{z:.1f} F{g:.10g}" for (x, y, z), g in zip(vals, f)]
    good += ["G1 X-0.0000 Y0 Z-12 F60", "G1 X.5 Y-.25 Z7. F1."]
    odd = ["G1 X1.2.3 Y2 Z3 F4", "G1 X+1 Y2 Z3 F4", "G1 X1e2 Y2 Z3 F4", "G1 X1 Y2 F4",
           "G1 X1 Z2 Y3 F4", "G1 X1 Y2 Z3 F0", "G1 X1 Y2 Z3 F4 (note)", "G1  X1 Y2 Z3 F4"]
    lines = ["G1 X1 Y2 Z3 F4", "G21 G90 G93 G61"] + good[:200] + odd + good[200:]
    lines += [f"N{10 * i} {x}" for i, x in enumerate(good[:50] + odd[:3])]
    text = "\n".join(lines) + "\n"
    fast = R.parse_joint_program(text)
    R_vec = R._VECTOR_READER
    try:
        R._VECTOR_READER = False
        slow = R.parse_joint_program(text)
    finally:
        R._VECTOR_READER = R_vec
    assert fast[1] == slow[1] and len(fast[1]) >= 2  # the line before G93, F0, missing Z...
    for name in ("kind", "rho", "duration", "line"):
        np.testing.assert_array_equal(getattr(fast[0], name), getattr(slow[0], name))
    # the oracle: float() of each word of the good lines
    rows = {no: x for no, x in enumerate(lines, 1)}
    by_line = dict(zip(fast[0].line.tolist(), range(len(fast[0].line))))
    checked = 0
    for no, x in rows.items():
        words = x.split()
        if x in good or (words[0].startswith("N") and " ".join(words[1:]) in good):
            k = by_line[no]
            w = {t[0]: float(t[1:]) for t in words if t[0] in "XYZF"}
            assert fast[0].rho[k].tolist() == [w["X"], w["Y"], w["Z"]]
            assert fast[0].duration[k] == 60.0 / w["F"]
            checked += 1
    assert checked == len(good) + 50
    rows_plain, _ = R._plain_lines(lines, ("X", "Y", "Z"))
    assert len(rows_plain) >= len(good) + 50  # the good lines were read as arrays


def test_reader_takes_bytes_and_leaves_other_line_breaks_to_the_word_loop():
    """The writer hands the reader its UTF-8 bytes: they read as the text does; a text
    with line breaks other than \\n (where str.splitlines cuts too: \\r\\n ends, a form
    feed) is read line by line exactly as the word loop alone reads it."""
    import numpy as np

    import orthopost
    from orthopost.outputs import replay as R
    from orthopost.outputs.program import build_joint_program
    from tests.conftest import SAMPLES

    r = orthopost.run(str(SAMPLES / "arcs.ngc"))
    text = build_joint_program(r).text
    lines = text.split("\n")
    odd = {"crlf": "\r\n".join(lines), "ff": "\n".join(lines[:40] + ["(page)\x0c"] + lines[40:]),
           "vt": "\n".join(lines[:60]) + "\x0bG1 X1 Y2 Z3 F4\n" + "\n".join(lines[60:])}
    want_plain = R.parse_joint_program(text)
    for name, t in {"plain": text, **odd}.items():
        got = R.parse_joint_program(t.encode("utf-8"))
        same = R.parse_joint_program(t)
        vec = R._VECTOR_READER
        try:
            R._VECTOR_READER = False
            slow = R.parse_joint_program(t)
        finally:
            R._VECTOR_READER = vec
        assert got[1] == same[1] == slow[1], name
        for f in ("kind", "rho", "duration", "line"):
            np.testing.assert_array_equal(getattr(got[0], f), getattr(slow[0], f), err_msg=name)
            np.testing.assert_array_equal(getattr(same[0], f), getattr(slow[0], f), err_msg=name)
    assert len(want_plain[0]) > 100
    # the vertical tab cuts a line in two: one more move than the plain text
    assert len(R.parse_joint_program(odd["vt"].encode())[0]) == len(want_plain[0]) + 1


def test_reader_start_is_a_leading_positioning_move():
    """``start=`` (a chunk read on its own) gives the moves of the text with one RAPID
    move to ``start`` (line 0, not offset) in front."""
    import numpy as np

    from orthopost.outputs import replay as R

    text = "G21 G90 G93 G61\nG0 X1 Y2 Z3\nG1 X2 Y2 Z3 F60\nG4 P0.5\nG1 X2 Y3 Z3 F30\n"
    off = (0.5, -1.0, 2.0)
    plain, p1 = R.parse_joint_program(text, offsets=off)
    led, p2 = R.parse_joint_program(text, offsets=off, start=(7.0, 8.0, 9.0))
    assert p1 == p2 == []
    assert led.kind.tolist() == [R.RAPID] + plain.kind.tolist()
    np.testing.assert_array_equal(led.rho, np.vstack(([7.0, 8.0, 9.0], plain.rho)))
    np.testing.assert_array_equal(led.duration, np.concatenate(([np.nan], plain.duration)))
    assert led.line.tolist() == [0] + plain.line.tolist() == [0, 2, 3, 4, 5]
    np.testing.assert_array_equal(plain.rho[0], [1.5, 1.0, 5.0])  # words plus offsets


# -- the screening of the replay (fewer points first, the dense count where it must) -------
def _fine_grid_deviation(mv, res, sel, n=401):
    """Independent oracle: each feed block's largest distance from its own segment on a
    fine grid of ``n`` chord parameters -- numpy's direct kinematics, checked here by
    the inverse kinematics written out (|p - rho_i e_i| = L), and the numpy path
    distance (tested in closed form above; for a helix the nearest of its turns at the
    point's angle); the block's segment from the selection, not from the replay's time
    association."""
    from orthopost.kinematics.orthoglide import direct

    m = res.machine
    L = m.L
    motion = np.flatnonzero(mv.kind != DWELL)
    ends = motion[1:]  # block j ends at move ends[j]; it starts at the move before it
    starts = motion[:-1]
    lam = np.linspace(0.0, 1.0, n)
    g = path_geometry(res.toolpath, m)
    out = np.zeros(len(ends))
    for j, (a, b) in enumerate(zip(starts, ends)):
        if mv.kind[b] != FEED:
            continue
        rho = mv.rho[a] + lam[:, None] * (mv.rho[b] - mv.rho[a])
        p = direct(rho, L)
        p = np.asarray(p[0] if isinstance(p, tuple) else p)
        back = p + np.sqrt(L * L - (np.sum(p * p, axis=1)[:, None] - p * p))  # rho_i of p
        np.testing.assert_allclose(back, rho, atol=1e-9)
        seg = np.full(n, int(sel.segment[j]))
        out[j] = np.min([path_distance(g, seg, p, np.full(n, h)) for h in np.linspace(0, 1, 6)],
                        axis=0).max()
    return ends, out


def test_screened_replay_flags_every_block_a_fine_grid_finds_beyond_the_tolerance(mixed):
    """A point set that violates the tolerance (selected for 1.3 um, checked at 1 um):
    every block that direct kinematics on a fine grid finds beyond the tolerance is
    flagged by the screened replay, which measures far fewer points than the dense one
    and flags the same blocks."""
    tol = 1e-3
    prog = build_joint_program(mixed, chord_tolerance=1.3e-3)
    mv = moves_of(prog, mixed)
    ends, truth = _fine_grid_deviation(mv, mixed, prog.selection)
    rep = replay(mv, mixed, chord_tolerance=tol, points_per_step=16)
    dense = replay(mv, mixed, chord_tolerance=tol, points_per_step=16, screen=False)
    over = truth > tol + 2e-6  # beyond the tolerance by more than the grids' difference
    assert over.sum() >= 20 and np.any(over & (truth < 1.05 * tol))  # subtle ones too
    flagged = rep.deviation[ends] > tol * (1 + 1e-9)
    assert np.all(flagged[over])
    assert np.array_equal(flagged, dense.deviation[ends] > tol * (1 + 1e-9))
    assert [d.code for d in rep.diagnostics] == ["PT003"]
    assert rep.tallies["PT003"][0] == dense.tallies["PT003"][0] == int(flagged.sum())
    assert rep.n_checked < dense.n_checked  # (the blocks near the tolerance: measured twice)
    # a block the replay measured but did not flag is within the tolerance on the fine grid
    assert np.all(truth[~flagged] <= tol + 2e-6)


def test_screened_replay_estimate_covers_the_fine_grid_on_a_valid_program(mixed):
    """On the writer's own program: the screened replay passes, measures fewer points
    than the dense count, and its per-block figures are within 1 % (or 0.01 um) of the
    fine grid's (the screening only adds points where its estimate nears the tolerance)."""
    prog = build_joint_program(mixed)
    mv = moves_of(prog, mixed)
    ends, truth = _fine_grid_deviation(mv, mixed, prog.selection)
    rep = replay(mv, mixed, points_per_step=16)
    dense = replay(mv, mixed, points_per_step=16, screen=False)
    assert rep.passed and dense.passed
    assert rep.n_checked < 0.6 * dense.n_checked
    got = rep.deviation[ends]
    feed = mv.kind[ends] == FEED
    assert np.all(got[feed] <= truth[feed] + 1e-9)  # (the replay's points are on the chord)
    assert np.all(truth[feed] - got[feed] <= np.maximum(0.01 * truth[feed], 1e-5))


def test_screened_replay_measures_again_where_its_points_could_miss_the_tolerance(
        mixed, monkeypatch):
    """A block whose deviation peaks off its middle (one kept point moved 0.8 um off
    the path in joint space), screened at 3 points a block (a screening step longer
    than any block): its screening points fall short of the fine grid's maximum, and
    at a tolerance between the two the screened replay still flags it (its estimate
    sends it to the dense count)."""
    import orthopost.outputs.replay as replay_module

    monkeypatch.setattr(replay_module, "_SCREEN_STEP", 50.0)
    prog = build_joint_program(mixed)
    mv = moves_of(prog, mixed)
    motion = np.flatnonzero(mv.kind != DWELL)
    on_line = np.flatnonzero(prog.selection.segment == 2)  # blocks of the long line
    j = int(on_line[len(on_line) // 2])  # block j ends at motion[j + 1]
    best = None
    for axis in range(3):
        for sign in (1.0, -1.0):
            rho = mv.rho.copy()
            rho[motion[j + 1], axis] += sign * 0.8e-3
            moved = Moves(mv.kind, rho, mv.duration, mv.line)
            ends, truth = _fine_grid_deviation(moved, mixed, prog.selection)
            coarse = replay(moved, mixed, chord_tolerance=1.0,  # (no block nears it)
                            points_per_step=16).deviation[ends]
            for k in (j, j + 1):
                gap = truth[k] - coarse[k]
                if best is None or gap > best[0]:
                    best = (gap, moved, ends[k], coarse[k], truth[k])
    gap, moved, end, c, t = best
    assert gap > 5e-6  # the screening points miss the peak by more than 5 nm
    tol = 0.5 * (c + t)
    rep = replay(moved, mixed, chord_tolerance=tol, points_per_step=16)
    assert rep.deviation[end] > tol
    assert "PT003" in [d.code for d in rep.diagnostics]


def test_reader_scratch_is_reused_and_the_moves_never_refer_to_it():
    """A streamed writer's reader keeps its work arrays from chunk to chunk: a short text
    read after a long one (the buffers dirty and too long) gives the words written in it
    (read by ``float``, plus the offsets), and the long text's moves are not overwritten."""
    rng = np.random.default_rng(3)
    off = np.array([1.5, -2.0, 0.25])

    def text_of(k):
        w = np.round(rng.uniform(100, 400, (k, 3)), 4)
        f = np.round(rng.uniform(10, 5000, k), 3)
        lines = [f"G1 X{a:.4f} Y{b:.4f} Z{c:.4f} F{x:.3f}" for (a, b, c), x in zip(w, f)]
        return ("G93\n" + "\n".join(lines) + "\n").encode("ascii"), lines

    def expected(lines):
        vals = np.array([[float(t[1:]) for t in x.split()[1:]] for x in lines])
        return vals[:, :3] + off, 60.0 / vals[:, 3]

    scratch: dict = {}
    long_text, long_lines = text_of(3000)
    short_text, short_lines = text_of(700)
    mv_long, p1 = parse_joint_program(long_text, offsets=off, scratch=scratch)
    size = {k: len(v) for k, v in scratch.items()}
    assert size and min(size.values()) >= 3000  # (the work arrays are kept)
    mv_short, p2 = parse_joint_program(short_text, offsets=off, scratch=scratch)
    assert p1 == p2 == [] and {k: len(v) for k, v in scratch.items()} == size  # (reused)
    for mv, lines in ((mv_short, short_lines), (mv_long, long_lines)):
        rho, dur = expected(lines)
        assert (mv.kind == FEED).all()
        np.testing.assert_array_equal(mv.rho, rho)
        np.testing.assert_array_equal(mv.duration, dur)
        np.testing.assert_array_equal(mv.line, np.arange(2, len(lines) + 2))
