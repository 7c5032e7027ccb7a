"""The joint-space program's compiled kernels (orthopost.outputs._program_kernels).

Oracles: orthopost's numpy direct kinematics and the numpy path distance (sample-first,
``path_distance``), the numpy formulation of the chord distance the kernel replaced,
numpy's nan-reductions, a sort, numpy's cumulative sum and norm; and the writer run on
one thread against two.
"""

from __future__ import annotations

import numpy as np
import pytest

from orthopost.gcode.toolpath import SegmentKind
from orthopost.kinematics.orthoglide import direct
from orthopost.outputs import _program_kernels as K
from orthopost.outputs import _selection as S
from orthopost.outputs import replay as R
from orthopost.outputs.program import build_joint_program, select_points

from ._synthetic import mixed_result

# -- the reference: the numpy formulation the compiled chord distance replaced ---------------
#: points per pass of the chunked kernels: their temporaries stay in the CPU caches
#: (a pass over millions of points at once is memory-bound and ~3x slower)
_KERNEL_CHUNK = 1 << 13


def _line_distance_soa(pack, seg, P):
    """Distance of points ``P`` (3, k) to their line segments ``seg`` (k,); ``pack`` (7, m)."""
    g = np.take(pack, seg, axis=1)  # (np.take: ~5x faster than pack[:, seg])
    r = P - g[0:3]
    d = g[3:6]
    w = (r[0] * d[0] + r[1] * d[1] + r[2] * d[2]) * g[6]
    np.clip(w, 0.0, 1.0, out=w)
    e = r - w * d
    e *= e
    return np.sqrt(e[0] + e[1] + e[2])


def _arc_distance_soa(pack, seg, P, hint):
    """``replay._arc_distance`` on points ``P`` (3, k); ``pack`` (15, m), ``hint`` (k,) or None."""
    g = np.take(pack, seg, axis=1)
    v0, w0, nrm = g[3:6], g[6:9], g[9:12]
    sweep, rise, spread = g[12], g[13], g[14]
    r = P - g[0:3]
    raw = np.arctan2(r[0] * w0[0] + r[1] * w0[1] + r[2] * w0[2],
                     r[0] * v0[0] + r[1] * v0[1] + r[2] * v0[2])
    mid = (0.5 if hint is None else hint) * sweep
    # the turn nearest the hint: raw + 2 pi k within pi of mid (rint, not %: ~10x faster)
    x = raw - mid
    theta = mid + (x - _TWO_PI * np.rint(x * (1.0 / _TWO_PI)))
    theta = np.clip(theta, np.minimum(sweep, 0.0), np.maximum(sweep, 0.0))
    frac = np.divide(theta, sweep, out=np.zeros_like(theta), where=sweep != 0)
    grow = 1.0 + frac * spread
    c, sn = np.cos(theta) * grow, np.sin(theta) * grow
    h = frac * rise
    acc = None
    for i in range(3):  # one row at a time: no (3, k) temporaries
        e = r[i] - v0[i] * c - w0[i] * sn - h * nrm[i]
        e *= e
        acc = e if acc is None else acc + e
    return np.sqrt(acc)


_TWO_PI = 2.0 * np.pi


def _distance_soa(geom, seg, P, hint):
    """``replay.path_distance`` of points ``P`` (3, k) (component-first), one chunk."""
    arc = geom.kind[seg] == SegmentKind.ARC
    line_soa = geom.line_soa if geom.line_soa is not None else np.ascontiguousarray(
        geom.line_pack.T)
    arc_soa = geom.arc_soa if geom.arc_soa is not None else np.ascontiguousarray(geom.arc_pack.T)
    if not arc.any():
        return _line_distance_soa(line_soa, seg, P)
    if arc.all():
        return _arc_distance_soa(arc_soa, seg, P, hint)
    out = np.empty(len(seg))
    li = np.flatnonzero(~arc)
    out[li] = _line_distance_soa(line_soa, seg[li], np.take(P, li, axis=1))
    ai = np.flatnonzero(arc)
    out[ai] = _arc_distance_soa(arc_soa, seg[ai], np.take(P, ai, axis=1),
                                None if hint is None else hint[ai])
    return out


def _direct_chunk(Q, L):
    """Direct kinematics of (3, k) joint points, the formula of
    :func:`orthopost.kinematics.orthoglide.direct` (same operations in the same
    order, so the same bits) written out per component for short chunks.
    Returns ``P`` (3, k) and ``ok`` (k,)."""
    r2 = Q * Q
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        B = 0.25 / r2[0] + 0.25 / r2[1] + 0.25 / r2[2]
        A = 0.25 * (r2[0] + r2[1] + r2[2])
        disc = 0.25 - 4.0 * B * (A - L * L)
        w = (-0.5 - np.sqrt(disc)) / (2.0 * B)
        P = (r2 + w) / (2.0 * Q)
    ok = (disc >= 0) & (Q[0] > 0) & (Q[1] > 0) & (Q[2] > 0)
    return P, ok




def chord_distance_numpy(geom, L: float, R: np.ndarray, a, b, lam, seg=None,
                          hint=None, *, cand_seg=None, cand_u=None) -> np.ndarray:
    """The numpy formulation of ``replay.chord_distance`` (in chunks of ``_KERNEL_CHUNK``
    points, component-first): the reference the tests compare the compiled kernel with."""
    k = len(a)
    out = np.empty(k)
    step = _KERNEL_CHUNK
    for lo in range(0, k, step):
        hi = min(lo + step, k)
        aa, bb, ll = a[lo:hi], b[lo:hi], lam[lo:hi]
        if cand_seg is not None:
            sg = cand_seg[bb]
            ua = np.where(cand_seg[aa] == sg, cand_u[aa], 0.0)
            hn = ua + ll * (cand_u[bb] - ua)
        else:
            sg = seg[lo:hi]
            hn = None if hint is None else hint[lo:hi]
        Ra = np.take(R, aa, axis=1)
        Q = Ra + ll * (np.take(R, bb, axis=1) - Ra)
        P, ok = _direct_chunk(Q, L)
        d = _distance_soa(geom, sg, P, hn)
        out[lo:hi] = np.where(ok, d, np.inf)
    return out


@pytest.fixture(scope="module")
def mixed():
    return mixed_result()


def test_arc_code_is_the_enum():
    assert K._ARC == int(SegmentKind.ARC)


def random_chords(res, k, rng):
    """Chords between samples up to 12 steps apart, at random parameters (and the ends)."""
    n = len(res.samples)
    a = rng.integers(0, n - 13, k)
    b = a + rng.integers(1, 13, k)
    lam = rng.random(k)
    lam[:10] = [0.0, 1.0, 0.5, 0.25, 0.75, 1e-9, 1 - 1e-9, 0.5, 0.5, 0.5]
    return a.astype(np.int64), b.astype(np.int64), lam


def test_chord_distance_against_numpy_direct_kinematics_and_path_distance(mixed):
    """Lines, planar arcs in three planes and a helix: the compiled chord distance equals
    DK by numpy then the numpy distance to the segment, to 1e-12 mm."""
    rng = np.random.default_rng(7)
    m = mixed.machine
    g = R.path_geometry(mixed.toolpath, m)
    rho = np.asarray(mixed.joints.rho)
    a, b, lam = random_chords(mixed, 20000, rng)
    seg = np.asarray(mixed.samples.segment, np.int64)[b]
    u = rng.random(len(a))
    got = R.chord_distance(g, m.L, np.ascontiguousarray(rho.T), a, b, lam, seg, u)
    p, _ = direct(rho[a] + lam[:, None] * (rho[b] - rho[a]), m.L)
    want = R.path_distance(g, seg, p, u)
    assert (g.kind[seg] == SegmentKind.ARC).sum() > 5000  # arcs are well represented
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    # the candidate form: the end's segment, the hint interpolated between the ends
    cs, cu = np.asarray(mixed.samples.segment, np.int64), np.asarray(mixed.samples.u)
    got2 = R.chord_distance(g, m.L, np.ascontiguousarray(rho.T), a, b, lam, cand_seg=cs,
                            cand_u=cu)
    ua = np.where(cs[a] == cs[b], cu[a], 0.0)
    want2 = R.path_distance(g, cs[b], p, ua + lam * (cu[b] - ua))
    np.testing.assert_allclose(got2, want2, rtol=0, atol=1e-12)
    # and the numpy formulation the kernel replaced: the same operations on lines; on
    # arcs the C library's atan2 against numpy's, and the point's own direction for
    # cos and sin of its angle, move the last bits (1e-14 mm)
    ref = chord_distance_numpy(g, m.L, np.ascontiguousarray(rho.T), a, b, lam, seg, u)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-14)
    lines = g.kind[seg] != SegmentKind.ARC
    np.testing.assert_array_equal(got[lines], ref[lines])  # no transcendental function there


def test_chord_distance_is_inf_without_a_pose(mixed):
    m = mixed.machine
    g = R.path_geometry(mixed.toolpath, m)
    # columns: beyond the legs' reach, a negative and a zero actuator coordinate
    Rm = np.array([[m.L * 3, -5.0, 0.0], [m.L * 3, 300.0, 300.0], [m.L * 3, 300.0, 300.0]])
    d = R.chord_distance(g, m.L, Rm, np.array([0, 1, 2]), np.array([0, 1, 2]),
                         np.zeros(3), np.zeros(3, np.int64), np.zeros(3))
    assert np.isinf(d).all()


def test_column_extrema_are_numpys_nan_reductions():
    from orthopost.outputs.program import _extrema

    rng = np.random.default_rng(1)
    a = rng.normal(size=(1000, 3)) * 50
    a[rng.random((1000, 3)) < 0.1] = np.nan
    a[:, 2] = np.nan
    a[3, 0] = -np.inf
    out = _extrema(np.asfortranarray(a))  # (stored by columns, as the stages store them)
    with np.errstate(all="ignore"), pytest.warns(RuntimeWarning):
        want = (np.nanmin(a, axis=0), np.nanmax(a, axis=0), np.nanmax(np.abs(a), axis=0))
    for got, w in zip(out, want):
        np.testing.assert_array_equal(got, w)


def test_refined_runs_apart_select_what_all_candidates_in_path_order_select(tmp_path):
    """The refined segments' runs are kept apart from the samples' candidates (no copy of
    the whole): the selection equals the one over all candidates put together in path
    order (the samples less the refined segments' interior ones, and the new points,
    sorted by path length) -- with a refined segment first, refined segments in a row,
    lines between them and a helix."""
    from orthopost.outputs.replay import path_geometry
    from orthopost.pipeline import Options, run

    lines = ["G21 G90 G17 G94", "G0 X5 Y0 Z0", "G3 X5.5 Y0 I0.25 J0 F400", "G3 X6 Y0 I0.25 J0",
             "G1 X7 F900", "G2 X7.6 Y0 I0.3 J0", "G1 X9 Y1", "G3 X9 Y1 Z-1 I0.5 J0 F500",
             "G3 X9.4 Y1 I0.2 J0", "G1 X12 Y3", "M30"]
    res = run(str(tmp_path / "arcs.ngc"), text="".join(x + "\n" for x in lines),
              options=Options(max_step=0.25))
    m = res.machine
    tol, rb = m.post.chord_tolerance, S.rounding_bound(m.post.precision)
    geom = path_geometry(res.toolpath, m)
    cand = S._onto_path(S._base_candidates(res), res, geom)
    side, n_all = S._refine(cand, res, geom, m.L, tol, rb)
    assert side is not None and len(np.unique(side.key)) >= 4
    # all candidates in path order: the oracle's plain concatenation and sort
    refined = np.zeros(len(res.toolpath), bool)
    refined[side.key] = True
    stay = ~(refined[cand.seg] & (cand.u < 1.0))
    stay[0] = True
    inner = np.flatnonzero(side.c.sample < 0)
    both = cand.take(np.flatnonzero(stay)).concat(side.c.take(inner))
    allc = both.take(np.argsort(both.s, kind="stable"))
    # (nothing measured before: the one-step blocks are measured afresh at their middles)
    allc = S._Candidates(**{**{f: getattr(allc, f) for f in allc.__dataclass_fields__},
                            "rho": np.asfortranarray(allc.rho),
                            "step_mid": np.full(len(allc.s), np.nan)})
    assert len(allc.s) == n_all
    ba, bb, _ = S._runs(allc)
    keep, rec_dev, rec_bud = S._greedy(allc, geom, m.L, *S._chunks(ba, bb), tol, rb)
    dev, bud = S._kept_deviation(allc, geom, m.L, keep[:-1], keep[1:], rec_dev, rec_bud, tol, rb)
    sel = S.select_points(res)
    assert sel.n_candidates == n_all and (sel.sample < 0).any()
    np.testing.assert_array_equal(sel.sample, allc.sample[keep])
    np.testing.assert_array_equal(sel.rho, allc.rho[keep])
    np.testing.assert_array_equal(sel.t, allc.t_arr[keep])
    np.testing.assert_array_equal(sel.duration, allc.t_arr[keep[1:]] - allc.t_dep[keep[:-1]])
    np.testing.assert_array_equal(sel.segment, allc.seg[keep[1:]])
    np.testing.assert_array_equal(sel.deviation, dev)
    np.testing.assert_array_equal(sel.budget, bud)


def test_block_deviations_are_the_numpy_block_check(mixed):
    """The compiled full check of kept blocks against _check_blocks (numpy): the same
    points, so the same worst deviation and budget, bit for bit -- on blocks of one to
    forty steps, zero-length steps and blocks with a point without a pose (NaN psi)."""
    from orthopost.outputs.replay import path_geometry

    m = mixed.machine
    tol, rb = m.post.chord_tolerance, S.rounding_bound(m.post.precision)
    geom = path_geometry(mixed.toolpath, m)
    c = S._onto_path(S._base_candidates(mixed), mixed, geom)
    rng = np.random.default_rng(2)
    n = len(c.s)
    a = rng.integers(0, n - 41, 3000)
    b = a + rng.integers(1, 41, 3000)
    psi = c.psi.copy()
    psi[rng.integers(0, n, 20)] = np.nan
    s = c.s.copy()
    s[a[:50] + 1] = s[a[:50]]  # zero-length steps
    c = S._Candidates(**{**{f: getattr(c, f) for f in c.__dataclass_fields__}, "psi": psi,
                         "s": s})
    want_dev, want_bud, *_ = S._check_blocks(c, geom, m.L, a, b, lambda p: tol - rb * p)
    dev, bud = np.empty(len(a)), np.empty(len(a))
    K.block_deviations(geom.kind, geom.line_pack, geom.arc_pack, float(m.L), c.R, c.seg, c.u,
                       c.s, c.psi, tol, rb, a, b, dev, bud)
    assert np.isnan(bud).any() and np.isfinite(dev).sum() > 2900
    np.testing.assert_array_equal(dev, want_dev)
    np.testing.assert_array_equal(bud, want_bud)


def test_block_clocks_are_the_numpy_cumsum_and_run_scaling():
    """The replay's block clocks against the numpy formulas they replaced (cumulative
    sum, times relative to each run's first block, each run scaled to its toolpath
    length), bit for bit: random durations, dwells between motion blocks, runs of one
    block, a run that lasts no time."""
    rng = np.random.default_rng(4)
    for trial in range(20):
        b = int(rng.integers(2, 400))
        dur = rng.random(b) * 10.0 ** rng.uniform(-4, 1, b)
        motion = np.flatnonzero(rng.random(b) < 0.8)
        motion = motion[motion > 0] if len(motion) > 1 else np.arange(1, b)
        mv_run = np.concatenate(([0], np.cumsum(rng.random(len(motion) - 1) < 0.1))).astype(np.int64)
        if trial == 3:
            dur[motion[mv_run == 0]] = 0.0  # a run that lasts no time
        n_runs = int(mv_run[-1]) + 1
        run_len_seg = rng.random(n_runs) * 5
        t_end = np.cumsum(dur)
        t_beg = t_end - dur
        run_first_mv = motion[np.concatenate(([0], np.flatnonzero(np.diff(mv_run)) + 1))]
        want_b = t_beg[motion] - t_beg[run_first_mv][mv_run]
        want_e = t_end[motion] - t_beg[run_first_mv][mv_run]
        first_pos = np.concatenate(([0], np.flatnonzero(np.diff(mv_run)) + 1))
        run_len_mv = want_e[np.concatenate((first_pos[1:] - 1, [len(motion) - 1]))]
        scale = np.divide(run_len_seg, run_len_mv, out=np.ones_like(run_len_seg),
                          where=run_len_mv > 0)
        want_b, want_e = want_b * scale[mv_run], want_e * scale[mv_run]
        tb, te = np.empty(len(motion)), np.empty(len(motion))
        K.block_clocks(dur, motion, mv_run, run_len_seg, tb, te)
        np.testing.assert_array_equal(tb, want_b, err_msg=str(trial))
        np.testing.assert_array_equal(te, want_e, err_msg=str(trial))


def test_rapid_clock_and_block_points_against_numpy(mixed):
    rho = np.ascontiguousarray(mixed.joints.rho)
    vmax = np.asarray(mixed.machine.velocity_max, np.float64)
    cum = np.empty(len(rho))
    K.rapid_clock(np.ascontiguousarray(rho.T), vmax, cum)
    want = np.concatenate(([0.0], np.cumsum(np.max(np.abs(np.diff(rho, axis=0)) / vmax, axis=1))))
    np.testing.assert_array_equal(cum, want)
    mv = np.arange(1, len(rho), dtype=np.int64)
    nb = np.empty(len(mv), np.int64)
    K.block_points(np.ascontiguousarray(rho.T), mv, float(mixed.machine.L), 0.05, nb)
    p, _ = direct(rho, mixed.machine.L)
    want = np.maximum(2 * np.ceil(np.linalg.norm(np.diff(p, axis=0), axis=1) / 0.05) + 1, 3)
    np.testing.assert_array_equal(nb, want.astype(np.int64))


def test_two_threads_give_what_one_gives(mixed, monkeypatch):
    """The greedy search and the replay shared out between threads (forced, even on a
    short program) give the same points, bytes and replay figures as one thread."""
    import numba

    from orthopost.outputs.replay import parse_joint_program, replay

    m = mixed.machine

    def run():
        sel = select_points(mixed)
        prog = build_joint_program(mixed, selection=sel)
        mv, _ = parse_joint_program(prog.text, m.post.axis_letters, m.joints.encoder_offset)
        return sel, prog.text, replay(mv, mixed)

    monkeypatch.setattr(K, "_MIN_SHARED_WORK", 0)
    calls = []
    real = K.share_out

    def counting(fn, n, weight=None):
        calls.append(n)
        return real(fn, n, weight)

    monkeypatch.setattr(K, "share_out", counting)
    two = run()
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        one = run()
    finally:
        numba.set_num_threads(before)
    assert len(calls) >= 4 and min(calls) > 1
    np.testing.assert_array_equal(one[0].rho, two[0].rho)
    np.testing.assert_array_equal(one[0].deviation, two[0].deviation)
    assert one[1] == two[1]
    np.testing.assert_array_equal(one[2].deviation, two[2].deviation)
    assert one[2].max_deviation == two[2].max_deviation > 0


def test_feed_ratios_against_numpy():
    rng = np.random.default_rng(11)
    b = 3000
    drho = rng.normal(size=(b, 3)) * 0.5
    dur = rng.uniform(1e-4, 1e-2, b)
    vmax = np.array([500.0, 600.0, 700.0])
    feed = np.flatnonzero(rng.random(b) < 0.8).astype(np.int64)
    util, over = np.zeros(3), np.empty(len(feed), np.int64)
    n = K.feed_ratios(drho, dur, feed, 1e-4, vmax, 1.0 + 1e-9, util, over)
    ratio = np.maximum(np.abs(drho[feed]) - 1e-4, 0.0) / dur[feed, None] / vmax
    np.testing.assert_array_equal(util, ratio.max(axis=0))
    want = np.flatnonzero(ratio.max(axis=1) > 1.0 + 1e-9)
    assert 0 < len(want) < len(feed)
    np.testing.assert_array_equal(over[:n], want)


def test_the_replay_thread_keeps_the_callers_thread_bound(mixed, tmp_path, monkeypatch):
    """numba's thread count is per thread: a writer whose caller is bound to one thread
    (a batch worker) replays on its own thread with one thread too."""
    import numba

    from orthopost.outputs.program import JointProgramWriter

    seen = []
    real = K.share_out

    def spy(fn, n, weight=None):
        seen.append(numba.get_num_threads())
        return real(fn, n, weight)

    monkeypatch.setattr(K, "share_out", spy)
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        w = JointProgramWriter(tmp_path / "p.ngc")
        w.add(mixed)
        summary = w.close()
    finally:
        numba.set_num_threads(before)
    assert summary.written and summary.replay is not None
    assert len(seen) >= 2 and set(seen) == {1}


def _child_writes(path, queue):
    """In a forked child: the writer with the kernels shared out and the replay thread."""
    K._MIN_SHARED_WORK = 0
    from orthopost.outputs.program import write_joint_program

    queue.put(write_joint_program(path, mixed_result()).written)


def test_a_forked_child_makes_its_own_threads(mixed, tmp_path, monkeypatch):
    """The thread pools exist in the parent (their threads do not in a forked child):
    the child still writes its program instead of waiting forever."""
    import multiprocessing

    from orthopost.outputs.program import write_joint_program

    monkeypatch.setattr(K, "_MIN_SHARED_WORK", 0)
    assert write_joint_program(tmp_path / "parent.ngc", mixed).written  # pools made here
    ctx = multiprocessing.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=_child_writes, args=(str(tmp_path / "child.ngc"), q))
    p.start()
    p.join(120)
    alive = p.is_alive()
    if alive:
        p.kill()
    assert not alive and p.exitcode == 0 and q.get(timeout=5) is True
    assert (tmp_path / "child.ngc").read_bytes() == (tmp_path / "parent.ngc").read_bytes()


def test_kept_figures_are_the_numpy_gathers():
    """``kept_figures`` against the numpy formulas it replaced (one-step blocks of positive
    length: the step's middle and ``tol - rb * max(psi)``; else the greedy's records;
    NaN sends a block to the full check)."""
    rng = np.random.default_rng(5)
    c = 400
    s = np.cumsum(rng.uniform(0, 1, c) * (rng.uniform(size=c) > 0.1))  # some zero steps
    step_mid = np.where(rng.uniform(size=c) < 0.2, np.nan, rng.uniform(0, 1e-3, c))
    psi = rng.uniform(0.5, 2.0, c)
    rec_dev = np.where(rng.uniform(size=c) < 0.3, np.nan, rng.uniform(0, 1e-3, c))
    rec_bud = np.where(np.isnan(rec_dev), np.nan, rng.uniform(0, 1e-3, c))
    a = np.sort(rng.choice(c - 20, 150, replace=False)).astype(np.int64)
    b = a + rng.integers(1, 4, len(a))
    tol, rb = 1e-3, 0.866e-4
    want_dev, want_bud = rec_dev[a], rec_bud[a]
    one = (b - a == 1) & (s[b] > s[a])
    want_dev[one] = step_mid[b[one]]
    want_bud[one] = tol - rb * np.maximum(psi[a[one]], psi[b[one]])
    dev, bud, redo = np.empty(len(a)), np.empty(len(a)), np.empty(len(a), np.int64)
    m = K.kept_figures(a, b, rec_dev, rec_bud, s, step_mid, psi, tol, rb, dev, bud, redo)
    np.testing.assert_array_equal(dev, want_dev)
    np.testing.assert_array_equal(bud, want_bud)
    np.testing.assert_array_equal(redo[:m], np.flatnonzero(np.isnan(want_dev) | np.isnan(want_bud)))
    assert 0 < m < len(a) and one.any() and (~one).any()


def test_count_newlines_is_bytes_count():
    from orthopost.outputs import _program_text as T

    rng = np.random.default_rng(2)
    for n in (0, 1, 63, 64, 65, 10_001):
        data = bytes(rng.choice([10, 13, 32, 48, 71], n).astype(np.uint8))
        assert T.count_newlines(np.frombuffer(data, np.uint8)) == data.count(b"\n")


def test_all_finite_is_numpys_isfinite_all():
    from orthopost.outputs._selection import all_finite

    rng = np.random.default_rng(5)
    cases = [np.zeros((0, 3)), rng.uniform(0, 500, (1000, 3)), np.full((4, 3), 1e308),
             np.asfortranarray(rng.uniform(0, 500, (999, 3)))]
    for bad in (np.nan, np.inf, -np.inf):
        a = np.asfortranarray(rng.uniform(0, 500, (500, 3)))
        a[rng.integers(500), rng.integers(3)] = bad
        cases.append(a)
    b = np.full((3, 3), 1e308)
    b[1, 1] = -np.inf  # an overflowing sum and an infinity
    cases.append(b)
    for a in cases:
        assert all_finite(a) == bool(np.isfinite(a).all())
