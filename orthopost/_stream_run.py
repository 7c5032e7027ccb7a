"""The streamed run: a program through the chain in chunks (docs/architecture.md "Chunks").

:func:`run_chunks` (re-exported by :mod:`orthopost.stream`) reads the program in
pieces of whole lines (:data:`PIECE_BYTES`), interprets each with the fast
path (:func:`orthopost.gcode.fast.read_piece`) and keeps only the segments the
next planning windows need (:class:`~orthopost._stream_read.Segments`); it plans,
checks and yields one chunk of whole moves at a time, each planned on a window
that reaches past it to certain exact stops or a braking distance
(:mod:`orthopost._stream_cuts`), so that the look-ahead of the time law crosses
the cuts; the last item is the program's :class:`~orthopost.stream.Summary`.
A program the fast path leaves to the general interpreter is read by it in pieces too
(:func:`orthopost.gcode._lazy.read_pieces`: lines lexed lazily, segments handed on in
pieces), with the same chunks; an interpreted Toolpath streams with
:func:`stream_toolpath`.
"""

from __future__ import annotations

import io
import os
import re
import stat
from dataclasses import dataclass, replace

import numpy as np

from .checks import CheckResult
from .densify import PathSamples
from .diagnostics import Diagnostic, sort_key
from .gcode.toolpath import Source, Toolpath
from .kinematics.joints import JointSamples
from .stream import (MORE_SUFFIX, PROGRAM_CODES, Restart, Span, Summary, _cut_joints,
                     _cut_samples, sample_bounds, slice_result, summary_of, tool_runs)
from .timing.plan import Plan, ToolTime, Utilisation
from ._stream_cuts import (BRAKING_SAFETY, STOP_MARGIN, braking_length, certain_stops,
                           next_edge, start_of_window, window_of)
from ._stream_exec import TrimBudget, prefetched, release_memory
from ._stream_read import FileFacts, OverLimit, Refused, Segments, fast_pieces

__all__ = ["run_chunks", "prefetched", "stream_toolpath", "certain_stops", "braking_length",
           "STOP_MARGIN", "BRAKING_SAFETY", "PIECE_BYTES"]

#: bytes of program text a streamed run reads and interprets at a time (whole lines; a
#: line longer than that is read whole); 0 interprets the whole file first.  Not an
#: ``Options`` field: the pieces change no result (the trace records the Options), only
#: memory and speed.  1 MiB is ~35 k lines of CAM output, ~5 MB of segments.
PIECE_BYTES = 1 << 20


def _rows(obj, cls, rows):
    """A per-sample dataclass (PathSamples fields excepted) restricted to ``rows`` (views)."""
    return cls(**{k: getattr(obj, k)[rows] for k in cls.__dataclass_fields__})


def _check_view(smp_c: PathSamples, joints_c: JointSamples, plan_c: Plan, skip_first: bool):
    """The chunk without its sample 0 (the previous chunk's last), for the checks."""
    if not skip_first:
        return smp_c, joints_c, plan_c
    rows = slice(1, None)
    seg = smp_c.segment[1:]
    view = PathSamples(p=smp_c.p[rows], tangent=smp_c.tangent[rows],
                       curvature=smp_c.curvature[rows], s=smp_c.s[rows], u=smp_c.u[rows],
                       segment=seg, dwell=smp_c.dwell[rows], seg_first=smp_c.seg_first - 1,
                       seg_count=smp_c.seg_count, tangent_in=smp_c.tangent_in,
                       tangent_out=smp_c.tangent_out)
    jv = _rows(joints_c, JointSamples, rows)
    pv = None if plan_c is None else replace(
        plan_c, t=plan_c.t[rows], speed=plan_c.speed[rows], rho_dot=plan_c.rho_dot[rows],
        rho_ddot=plan_c.rho_ddot[rows])
    return view, jv, pv


_SAMPLE_IN_MESSAGE = re.compile(r"\(sample (\d+),")


def _shift(d: Diagnostic, by: int) -> Diagnostic:
    """``d`` with its sample indices (and a "(sample N," in its message) moved by ``by``."""
    if d.worst_sample is None or by == 0:
        return d
    msg = _SAMPLE_IN_MESSAGE.sub(lambda mt: f"(sample {int(mt.group(1)) + by},", d.message)
    return d.with_(first_sample=d.first_sample + by, worst_sample=d.worst_sample + by,
                   last_sample=d.last_sample + by, message=msg)


class _Cap:
    """The per-program cap (``_runs.MAX_RUNS``) applied across chunks, per (code, unit)."""

    def __init__(self):
        from ._runs import MAX_RUNS

        self.limit = MAX_RUNS
        self.listed: dict = {}
        self.more: dict = {}
        self.last: dict = {}  # key -> the last listed diagnostic (gets the suffix)

    def take(self, diags) -> list:
        out = []
        for d in diags:
            key = (d.code, d.unit)
            mt = MORE_SUFFIX.search(d.message)
            if mt is not None:  # the chunk's own cap: these many more in the chunk
                self.more[key] = self.more.get(key, 0) + int(mt.group(1))
                d = d.with_(message=d.message[:mt.start()])
            if self.listed.get(key, 0) >= self.limit:
                self.more[key] = self.more.get(key, 0) + 1
                continue
            self.listed[key] = self.listed.get(key, 0) + 1
            self.last[key] = d
            out.append(d)
        return out

    def room(self) -> dict:
        """{(code, unit): how many more may be listed} for the kinds seen so far
        (``run_checks(room=...)``: a kind not in it may list ``limit``)."""
        return {k: self.limit - n for k, n in self.listed.items()}

    def finish(self, diags) -> list:
        """``diags`` with the suffix on the last listed diagnostic of every capped kind."""
        tag = {id(self.last[k]): n for k, n in self.more.items() if n and k in self.last}
        return [d.with_(message=d.message + f" ({tag[id(d)]} more such places not listed)")
                if id(d) in tag else d for d in diags]


def _line_owned(d: Diagnostic, tp_w: Toolpath, a_w: int, b_w: int) -> bool:
    """A diagnostic without samples belongs to segments [a_w, b_w) of the window when the
    window's first segment at its line and column is one of them."""
    at = np.flatnonzero((tp_w.line == (d.line or 0)) & (tp_w.column == (d.column or 1)))
    return at.size > 0 and a_w <= int(at[0]) < b_w


@dataclass
class _Carry:
    """What one chunk hands to the next: where it ended, and the last samples' rho and t
    (the finite-difference stencils of the utilisation cross the cut)."""

    s: float = 0.0  # mm, path length at the shared sample
    t: float = 0.0  # s, arrival time at the shared sample
    end: float = 0.0  # s, when the chunk ended (its own dwells at the shared sample done)
    rho: np.ndarray | None = None  # (k, 3) mm, the last samples (the shared one last)
    dt_tail: np.ndarray | None = None  # (k-1,) s, motion time of the steps between them


@dataclass
class _Window:
    """A chunk ``[a, b)`` and its planning window ``[wa, wb)``, read and sampled: what the
    first stage of the pipeline hands to the time law (whole-program indices)."""

    a: int
    b: int
    wa: int
    wb: int
    f: int  # whole-program sample where segment a starts
    offset: int  # whole-program sample where segment wa starts
    last: bool  # the chunk ends the program
    source: Source
    tp_c: Toolpath  # the chunk's segments (views of the window's)
    sampled: tuple  # (tp_w, smp_w, j_w): the window's toolpath, densify and kinematics
    bounds: tuple = ()  # (f_w, l_w): the chunk's samples in the window (inclusive)
    smp_c: PathSamples | None = None  # the chunk's samples (s the whole program's)
    joints_c: JointSamples | None = None  # the chunk's joints (views of the window's)
    early: tuple | None = None  # the checks without the plan (EARLY_CHECKS), or None


@dataclass
class _Planned:
    """A chunk planned and cut out of its window (checks not yet run): the second stage's
    item.  ``t_arr`` (n,) s is the chunk's arrival times (``plan.t`` with ``t[0]`` the
    arrival at the shared sample, not the chunk's start), ``dt_c`` the motion time of its
    steps from the window's own clock."""

    chunk: object
    pd_samples: list
    pd_program: list
    dt_c: np.ndarray
    util_w: object
    t_arr: np.ndarray
    early: tuple | None  # the window stage's checks (EARLY_CHECKS) of the chunk


def _sub_toolpath(tp: Toolpath, i: int, j: int, at_end: bool) -> Toolpath:
    """Segments ``[i, j)`` of ``tp`` as views, events re-based to ``i`` (``at_end``: those
    after the last segment too): what ``Segments.cut`` gives for the same segments."""
    from ._stream_read import PIECE_FIELDS

    sl = slice(i, j)
    ev = tuple(replace(e, segment=e.segment - i) for e in tp.events
               if i <= e.segment < j or (at_end and e.segment == j))
    return Toolpath(**{k: getattr(tp, k)[sl] for k in PIECE_FIELDS}, source=tp.source,
                    events=ev, diagnostics=())


def _window_chunk(win: _Window, machine, options, carry: _Carry) -> _Planned:
    """Plan the window ``[wa, wb)`` and cut chunk ``[a, b)`` out of it (module docstring).

    Returns the chunk Result (checks not yet run), the window's plan diagnostics owned by
    the chunk (sample indices whole-program), and what the checks and the Summary need;
    ``carry`` (the previous chunk's end) is updated to this chunk's.
    """
    from .pipeline import Result
    from .timing import plan

    a, b, wa = win.a, win.b, win.wa
    tp_w, smp_w, j_w = win.sampled
    p_w = plan(tp_w, smp_w, j_w, machine, mode=options.feed_mode, jerk=options.jerk)
    a_w, b_w = a - wa, b - wa
    f_w, l_w = win.bounds
    tp_c, smp_c = win.tp_c, win.smp_c
    rows = slice(f_w, l_w + 1)
    t_w = p_w.t[rows]
    t = t_w - t_w[0] + carry.t if a else np.array(t_w)
    t_arr = np.array(t)  # arrival times (t[0] of a chunk is when it starts)
    t[0] = carry.end if a else t_w[0]
    seg_time = np.array(p_w.seg_time[a_w:b_w])
    plan_c = Plan(mode=p_w.mode, t=t, speed=p_w.speed[rows],
                  rho_dot=p_w.rho_dot[rows], rho_ddot=p_w.rho_ddot[rows],
                  seg_time=seg_time, limiting=np.array(p_w.limiting[a_w:b_w]),
                  cycle_time=float(t[-1] + smp_c.dwell[-1]), diagnostics=(),
                  feed_planned=(None if p_w.feed_planned is None
                                else np.array(p_w.feed_planned[a_w:b_w])),
                  tool_times=(tool_runs(np.asarray(tp_c.tool), np.asarray(tp_c.line),
                                        seg_time, float(t[0])) if p_w.tool_times else ()),
                  utilisation=None)
    offset = win.offset  # window sample i is whole sample offset + i
    with_samples, program_wide = [], []
    for d in p_w.diagnostics:
        if d.worst_sample is not None:
            if a_w <= int(smp_w.segment[d.worst_sample]) < b_w:
                with_samples.append(_shift(d, offset))
        elif _line_owned(d, tp_w, a_w, b_w):
            program_wide.append(d)
    joints_c = win.joints_c
    chunk = Result(win.source, machine, options, tp_c, smp_c, joints_c, plan_c,
                   (), (), span=Span(a, win.f, win.last))
    # motion time of each step, from the window's own clock (smaller than the absolute
    # times, so less rounding for the finite differences of the utilisation)
    dt_c = np.diff(t_w) - smp_w.dwell[rows][:-1]
    carry.t, carry.end = float(t_arr[-1]), float(plan_c.cycle_time)
    return _Planned(chunk, with_samples, program_wide, dt_c, p_w.utilisation, t_arr, win.early)


def _peaks(parts, machine):
    """Peak |rate| / limit (3,) of velocity, acceleration and jerk by finite differences of
    rho(t) (orthopost.timing.verify's), over the stencils of every part ``(rho, dt)``
    (rho (k, 3) mm, the steps' motion times dt (k-1,) s): one compiled pass per part
    (``_stream_kernels.rate_peaks``), the peaks joined before the limits are applied, as
    one pass over the parts' stencils together gives them."""
    from ._stream_kernels import rate_peaks

    top = None
    for rho, dt in parts:
        if len(rho) < 2:
            continue
        got = np.empty((3, 3))
        rate_peaks(rho, np.ascontiguousarray(dt, dtype=np.float64), got)
        top = got if top is None else np.fmax(top, got)
    if top is None:
        return np.zeros(3), np.zeros(3), np.zeros(3)
    lims = (machine.velocity_max, machine.acceleration_max, machine.jerk_max)
    out = []
    with np.errstate(invalid="ignore", divide="ignore"):
        for pk, lim in zip(top, lims):
            pk = pk / np.asarray(lim)
            out.append(np.where(np.isfinite(pk), pk, 0.0))
    return tuple(out)


def _merge_extrema(acc: dict | None, new: dict | None) -> dict | None:
    if acc is None or new is None:
        return new if acc is None else acc
    out = {}
    for k, v in acc.items():
        w = new[k]
        pick = min if ("min" in k and "utilisation" not in k) else max
        if isinstance(v, list):
            out[k] = [x if y is None else y if x is None else pick(x, y) for x, y in zip(v, w)]
        else:
            out[k] = w if v is None else v if w is None else pick(v, w)
    return out


def _join_tool_times(runs: list, new) -> None:
    """Append a chunk's tool runs to ``runs``, joining a run split by the cut."""
    for tt in new:
        if runs and runs[-1].tool == tt.tool:  # runs inside a chunk are maximal
            prev = runs[-1]
            runs[-1] = ToolTime(prev.tool, prev.line, prev.start, tt.start + tt.duration - prev.start)
        else:
            runs.append(tt)



def _sampled_window(tp_w: Toolpath, machine, options):
    """Densify and kinematics of a planning window's toolpath: ``(tp_w, smp_w, j_w)``."""
    from .densify import densify
    from .kinematics import evaluate

    smp_w = densify(tp_w, options.max_step, options.chord_tolerance)
    return tp_w, smp_w, evaluate(smp_w, machine)


def _fill(segs, find):
    """``find()``, reading pieces of the program until it knows (not None)."""
    while True:
        got = find()
        if got is not None:
            return got
        if not segs.read():
            raise AssertionError("the program has ended and a chunk is still open")


def stream_toolpath(toolpath: Toolpath, machine, options):
    """Stream an interpreted program: yield chunk Results, then its :class:`Summary`.

    See :func:`run_chunks` (the same chunks as the program read in pieces).
    """
    def whole():
        yield toolpath
        return toolpath.diagnostics

    yield from _stream(Segments(whole(), options, toolpath.source), machine, options)


#: the checks that need no plan: run in the window stage, the others after the time law
EARLY_CHECKS = frozenset({"reach", "conditioning", "bar-stress", "collision", "workspace-margin"})


def _windows(segs: Segments, b: int, target: int, overlap: float, machine, options, ready,
             room: dict):
    """The pipeline's first stage: read the program, cut it into chunks and sample each
    chunk's planning window (densify, kinematics); yield a :class:`_Window` per chunk.

    ``b`` is the first chunk's end; ``ready()`` is called once before the first window is
    cut (the piece run waits there for the file's hash and line count: every chunk's
    Source has them).  Only this stage reads and drops ``segs``' segments.  It also cuts
    the chunk's samples and joints out of the window and runs the checks that need no
    plan (:data:`EARLY_CHECKS`) on them, with ``room["room"]``, the per-program cap's room
    the last stage published (it is at or behind this stage, so the room it saw is at
    least the room left when the chunk's diagnostics reach the cap).
    """
    from .checks import run_checks

    a = 0
    s_end = 0.0  # mm, path length where the chunk before ended
    best_margin = None  # the smallest WS001 margin of the chunks so far (mm)
    while True:
        wa, wb = _fill(segs, lambda: window_of(segs, a, b, overlap))
        if ready is not None:
            ready()
            ready = None
        last = b == segs.m
        tp_w = segs.cut(wa, wb)
        win = _Window(a, b, wa, wb, segs.cum_at(a), segs.cum_at(wa), last, segs.source,
                      _sub_toolpath(tp_w, a - wa, b - wa, last), None)
        if not last:  # what no later window reaches
            segs.drop_before(start_of_window(segs, b, overlap))
        win.sampled = _sampled_window(tp_w, machine, options)
        _, smp_w, j_w = win.sampled
        # the chunk's samples and joints: views of the window's where they keep the values
        # as they are (the window is dropped with the chunk, so they hold about the
        # chunk's memory, uncopied); s continues the whole program's
        a_w, b_w = a - wa, b - wa
        f_w, l_w = win.bounds = sample_bounds(smp_w.seg_count, a_w, b_w)
        smp_c = _cut_samples(smp_w, tp_w, a_w, b_w, f_w, l_w, copy=False)
        s_w = smp_w.s[f_w:l_w + 1]
        smp_c = win.smp_c = replace(smp_c, s=s_w - s_w[0] + s_end if a else np.array(s_w))
        s_end = float(smp_c.s[-1])
        win.joints_c = _cut_joints(j_w, f_w, l_w, copy=False)
        view = _check_view(smp_c, win.joints_c, None, skip_first=a > 0)
        if len(view[0]):  # the checks that need no plan, here, beside the time law's stage
            win.early = run_checks(win.tp_c, *view, machine, only=EARLY_CHECKS,
                                   fixtures=options.fixtures, margin=options.workspace_margin,
                                   margin_to_beat=best_margin, room=room.get("room"))
            for c in win.early:
                for d in c.diagnostics:
                    if d.code == "WS001" and d.value is not None:
                        best_margin = (d.value if best_margin is None
                                       else min(best_margin, d.value))
        del tp_w, smp_w, j_w, smp_c, view
        yield win
        del win
        if last:
            return
        a = b
        b = _fill(segs, lambda: next_edge(segs, a, target))


def _plans(windows, machine, options):
    """The pipeline's second stage: the time law on each window, the chunk cut out of it
    (:func:`_window_chunk`); yield a :class:`_Planned` per chunk."""
    carry = _Carry()
    for win in windows:
        planned = _window_chunk(win, machine, options, carry)
        del win
        yield planned
        del planned


def _stage(items, options, name):
    """``items`` advanced on a thread of its own, in lockstep with its consumer (one item
    made ahead), when the run computes ahead (``options.prefetch > 0``)."""
    return prefetched(items, 1, name=name, lockstep=True) if options.prefetch > 0 else items


def _stream(segs: Segments, machine, options, ready=None):
    """Yield the chunks of the program ``segs`` reads, then its Summary.

    ``ready()`` is called once before the first chunk is made (the piece run waits
    there for the file's hash and line count: every chunk's Source has them).

    The chunks are made by a pipeline of stages (docs/architecture.md "Chunks"): reading
    and sampling the windows (:func:`_windows`, on a thread of its own when
    ``options.prefetch > 0``), then here the time law (:func:`_plans`), the checks and
    the Summary's figures (:func:`_checked`); every stage runs the same sequential code
    on the items in order, so the items are the same wherever it runs.
    """
    from .pipeline import run_toolpath

    target = options.chunk_samples
    # the jerk-limited law filters each stretch between exact stops as a whole: its
    # windows reach the certain stops on both sides, however far
    overlap = np.inf if options.jerk else braking_length(machine, options.feed_mode)
    b = _fill(segs, lambda: next_edge(segs, 0, target))
    if b == segs.m:  # one chunk: the whole-file run itself
        if ready is not None:
            ready()
        whole = run_toolpath(segs.cut(0, b, whole=True), machine, options)
        yield slice_result(whole, 0, b) if b else replace(whole, span=Span(0, 0, True))
        yield summary_of(whole)
        return
    release_memory()  # what the interpreter freed
    trim = TrimBudget(target)
    room: dict = {}  # the cap's room, published by the last stage after each chunk
    windows = _stage(_windows(segs, b, target, overlap, machine, options, ready, room),
                     options, "orthopost-sample")
    planned = _plans(windows, machine, options)  # in this thread: one window less in flight
    state: list = []
    try:
        yield from _checked(planned, machine, options, trim, state, room)
    finally:
        planned.close()
        windows.close()
    # the first stage has read the whole program by now (the last chunk was cut)
    yield _summary(segs, machine, options, segs.cum_at(segs.m) + 1, *state)


def _checked(planned, machine, options, trim, state: list, room: dict):
    """The pipeline's last stage: the checks that need the plan on each planned chunk,
    joined to the window stage's in their order, the per-program cap and the Summary's
    running figures; yield the chunks.  When done, ``state`` holds the Summary's
    arguments after the sample count; after each chunk ``room["room"]`` the cap's room."""
    from .checks import CHECKS, run_checks

    carry = _Carry()
    cap = _Cap()
    times: dict = {}  # id(diagnostic) -> time of its worst sample
    keep: list = []
    check_diags: dict = {}
    plan_diags: list = []
    applicable: dict = {}
    titles: dict = {}
    tools: list = []
    extrema = None
    peaks = [np.zeros(3), np.zeros(3), np.zeros(3)]
    jerk_checked = False
    end = 0.0
    order = {name: i for i, name in enumerate(CHECKS)}
    late = frozenset(CHECKS) - EARLY_CHECKS
    for item in planned:
        chunk, pd_samples, pd_program, dt_c, util_w, t_arr = (
            item.chunk, item.pd_samples, item.pd_program, item.dt_c, item.util_w, item.t_arr)
        item_early = item.early or ()
        del item
        a = chunk.span.first_segment
        last = chunk.span.last
        if util_w is not None:
            jerk_checked = util_w.jerk_checked
        else:
            peaks = None  # a law that does not verify its plan (constant feed)
        f = chunk.span.first_sample
        smp_c, j_c, p_c = chunk.samples, chunk.joints, chunk.plan
        view = _check_view(smp_c, j_c, p_c, skip_first=a > 0)
        by = f + (1 if a > 0 else 0)
        checks = []
        if len(view[0]):
            found = run_checks(chunk.toolpath, *view, machine, only=late,
                               fixtures=options.fixtures, room=cap.room())
            found = tuple(sorted((*item_early, *found), key=lambda c: order[c.name]))
        else:  # no samples of its own (dwells only): nothing to check, as the first chunk said
            found = tuple(CheckResult(k, titles[k], (), applicable=applicable[k]) for k in titles)
        for c in found:
            titles[c.name] = c.title
            applicable[c.name] = applicable.get(c.name, False) or c.applicable
            mine, wide = [], []
            for d in c.diagnostics:
                d = _shift(d, by)
                (wide if d.code in PROGRAM_CODES or d.worst_sample is None else mine).append(d)
            mine = cap.take(mine)
            for d in wide:
                if d.worst_sample is not None:
                    times[id(d)] = float(t_arr[d.worst_sample - f])
            keep.extend(wide)
            check_diags.setdefault(c.name, []).extend(mine)
            check_diags.setdefault(("wide", c.name), []).extend(wide)
            checks.append(replace(c, diagnostics=tuple(mine)))
        pd_samples = cap.take(pd_samples)
        plan_diags.extend(pd_samples)
        plan_diags.extend(cap.take(pd_program))
        own = [*pd_samples, *(d for c in checks for d in c.diagnostics)]
        timed = [d.with_(time=float(t_arr[d.worst_sample - f])) for d in own]
        times.update((id(d), td.time) for d, td in zip(own, timed))
        keep.extend(own)  # the ids above stay valid while these live
        chunk = replace(chunk, checks=tuple(checks), plan=replace(p_c, diagnostics=tuple(pd_samples)),
                        diagnostics=tuple(sorted(timed, key=sort_key)))
        # summary quantities
        _join_tool_times(tools, p_c.tool_times)
        extrema = _merge_extrema(extrema, _extrema_of(chunk))
        if peaks is not None:
            parts = [(j_c.rho, dt_c)]
            if carry.rho is not None:  # the stencils across the cut: the carried samples and
                # the chunk's first four (a stencil spans four samples at most)
                parts.append((np.concatenate((carry.rho[:-1], j_c.rho[:4])),
                              np.concatenate((carry.dt_tail, dt_c[:3]))))
            for i, pk in enumerate(_peaks(parts, machine)):
                peaks[i] = np.fmax(peaks[i], pk)
            del parts
        carry = _Carry(rho=np.array(j_c.rho[-4:]), dt_tail=np.array(dt_c[-3:]))
        end = float(p_c.cycle_time)
        del view, found, checks, smp_c, j_c, p_c, own, timed, dt_c, t_arr, item_early
        room["room"] = cap.room()  # for the window stage's checks (a new dict: no race)
        yield chunk
        del chunk
        release_memory(trim)
        if last:
            break
    state.extend((end, tools, peaks, jerk_checked, check_diags, plan_diags, applicable,
                  titles, extrema, cap, times))

_CONTACT = re.compile(r"^(?P<names>.+?) (?:touches|touch) the (?P<what>\w+) (?P<rest>.+)$")


def _join_contacts(pieces: list, times: dict) -> list:
    """CL001 contact runs of all chunks, with the pieces a cut split joined again.

    A contact run is a run of consecutive samples (across segments) where a body
    meets one fixture (``geometry.interference.contacts``); a cut splits it into a
    piece ending at a chunk's last sample and one starting at the next sample of
    the next chunk.  The joined run spans both, has the deeper piece's worst sample,
    depth and wording, the bodies of both (in the interference check's order) and
    the first piece's line.  Returned fixture by fixture (the order of their first
    contact), each in program order, as the whole-file check lists them.
    """
    from .geometry.interference import BODY_NAMES

    def fixture(d):
        m = _CONTACT.match(d.message)
        return (m.group("what"), m.group("rest").split(": penetration")[0]) if m else d.message

    runs: dict = {}
    for d in pieces:
        prev = runs.setdefault(fixture(d), [])
        if prev and prev[-1].last_sample + 1 == d.first_sample:
            a = prev[-1]
            deep = a if a.value >= d.value else d
            ma, md, mw = _CONTACT.match(a.message), _CONTACT.match(d.message), _CONTACT.match(
                deep.message)
            names = set(ma.group("names").split(", ")) | set(md.group("names").split(", "))
            names = [b for b in BODY_NAMES if b in names]
            verb = "touches" if len(names) == 1 else "touch"
            joined = a.with_(message=f"{', '.join(names)} {verb} the {mw.group('what')} "
                                     f"{mw.group('rest')}",
                             last_sample=d.last_sample, worst_sample=deep.worst_sample,
                             value=deep.value)
            if id(deep) in times:
                times[id(joined)] = times[id(deep)]
            prev[-1] = joined
        else:
            prev.append(d)
    return [d for group in runs.values() for d in group]


def _extrema_of(chunk):
    """``outputs.report.extrema(chunk)`` (None without samples), in one compiled pass
    (``_stream_kernels.extrema_into``): the same values, NaN-aware minima and maxima."""
    from .outputs.report import _f
    from ._stream_kernels import extrema_into

    if not len(chunk.samples):
        return None
    j, plan, m = chunk.joints, chunk.plan, chunk.machine
    out = np.empty(17)
    extrema_into(j.psi, j.kappa, j.rho, j.alpha, j.stress, plan.rho_dot, plan.rho_ddot, out)
    v = out.tolist()
    vmax, amax = np.asarray(m.velocity_max, float), np.asarray(m.acceleration_max, float)
    alpha = _f(v[9]) if v[9] == v[9] else None  # report.extrema: nanmax(|alpha|) or 0
    return {
        "psi_min": _f(v[0]),
        "psi_max": _f(v[1]),
        "kappa_max": _f(v[2]),
        "rho_min": [_f(x) for x in v[3:6]],
        "rho_max": [_f(x) for x in v[6:9]],
        "alpha_max_deg": _f(np.degrees(alpha or 0.0)),
        "stress_max": _f(v[10]),
        "velocity_utilisation": [_f(x / lim) for x, lim in zip(v[11:14], vmax.tolist())],
        "acceleration_utilisation": (None if plan.mode == "constant" else
                                     [_f(x / lim) for x, lim in zip(v[14:17], amax.tolist())]),
        "jerk_checked": False,  # a chunk's plan has no utilisation (the Summary's has)
        "jerk_utilisation": None,
    }


def _summary(segs, machine, options, n, cycle, tools, peaks, jerk_checked, check_diags,
             plan_diags, applicable, titles, extrema, cap, times) -> Summary:
    from .checks import CheckResult

    def timed(found):
        out = cap.finish(found)  # same order and length
        return [d if id(g) not in times else d.with_(time=times[id(g)])
                for g, d in zip(found, out)]

    checks = []
    everything = [*segs.diagnostics, *timed(plan_diags)]
    for name, title in titles.items():
        wide = check_diags.get(("wide", name), [])
        margins = [d for d in wide if d.code == "WS001"]
        wide = [d for d in wide if d.code != "WS001"]
        if margins:  # one per program: the smallest over the chunks (first on ties)
            best = margins[0]
            for d in margins[1:]:
                if (d.value if d.value is not None else np.inf) < best.value:
                    best = d
            margins = [best]
        contacts = _join_contacts([d for d in wide if d.code == "CL001"], times)
        wide = [d for d in wide if d.code != "CL001"] + margins
        found = check_diags.get(name, [])
        order = lambda d: (d.code, d.first_sample or 0)  # noqa: E731 - the checks' own order
        listed = sorted(cap.finish(found) + wide, key=order) + contacts  # fixture by fixture
        checks.append(CheckResult(name, title, tuple(listed), applicable=applicable[name]))
        wide = wide + contacts
        everything.extend(timed(found))
        everything.extend(d if id(d) not in times else d.with_(time=times[id(d)]) for d in wide)
    mode = options.feed_mode
    util = None if peaks is None else Utilisation(velocity=peaks[0], acceleration=peaks[1],
                                                  jerk=peaks[2], jerk_checked=jerk_checked)
    if extrema is not None and "jerk_checked" in extrema:  # the report's, from the whole plan
        from .outputs.report import _f

        checked = util is not None and util.jerk_checked
        extrema = {**extrema, "jerk_checked": bool(checked),
                   "jerk_utilisation": [_f(v) for v in util.jerk] if checked else None}
    return Summary(source=segs.source, machine=machine, options=options, segments=segs.m,
                   n_samples=n, cycle_time=float(cycle), tool_times=tuple(tools),
                   utilisation=util, mode=mode, checks=tuple(checks),
                   diagnostics=tuple(sorted(everything, key=sort_key)), extrema=extrema)



def run_chunks(path: str, machine=None, options=None, *, text: str | None = None):
    """Run the chain on one program in chunks: yield chunk Results, then its Summary.

    The program is read and interpreted in pieces of about :data:`PIECE_BYTES`
    (whole lines, :func:`orthopost.gcode.fast.read_piece`), and only the segments
    the next planning windows reach stay in memory; densify, kinematics, the time
    law and the checks run on one chunk of about ``options.chunk_samples`` samples
    at a time, so peak memory depends on the piece and chunk sizes, not on the
    program's length.  Each chunk equals ``slice_result(run(...), a, b)``
    (docs/architecture.md "Chunks"); the :class:`Summary` equals
    ``summary_of(run(...))``.

    A program the fast path does not read (parameters, O-words, canned cycles, a
    byte that is not ASCII, ...; ``keep_text``) is read by the general interpreter
    in bounded memory (:func:`orthopost.gcode._lazy.read_pieces`: a line index,
    lines lexed when reached, segments handed on in pieces) and streamed the same
    way; standard input is first spooled to a temporary file in blocks.  With
    ``PIECE_BYTES = 0`` (and for files that are not text, too large, or an invalid
    ``tool_direction``) the program is interpreted whole first.  When the fast path
    refuses a piece after chunks have been yielded, a
    :class:`~orthopost.stream.Restart` item says that they are void, and the general
    interpreter's chunks follow (docs/architecture.md "Chunks").

    With ``options.prefetch`` > 0 the chunks are made by two stages on threads of their
    own (:func:`_windows`: reading, densify, kinematics; then :func:`_plans` and
    :func:`_checked`: the time law, the checks and the Summary's figures), each one
    chunk ahead of the next (:func:`prefetched` in lockstep), so that what the caller
    does with a chunk (the writers) and the stages overlap on the two cores; the same
    items in the same order either way.
    """
    from .pipeline import Options

    options = options or Options()
    chunks = _run_chunks(path, machine, options, text)
    if options.prefetch <= 0:
        return chunks
    # one chunk ahead: the next one is made while the caller has this one (lockstep, so
    # no finished chunk waits besides the one in the making: each is ~0.5 kB per sample)
    return prefetched(chunks, options.prefetch, lockstep=options.prefetch == 1)


class _TextFacts:
    """:class:`~orthopost._stream_read.FileFacts` of a program given as text."""

    error = None

    def __init__(self, text: str):
        import hashlib

        self.sha256 = hashlib.sha256(text.encode("utf-8")).hexdigest()
        self.n_lines = text.count("\n") + (not text.endswith("\n"))
        self.plain = text.isascii() and "\r" not in text and "\x00" not in text

    def wait(self):
        return self


def _piece_source(path, options, text):
    """(read, line feed, facts) to read the program in pieces, or None: read it whole."""
    g = options.gcode
    d = g.tool_direction
    if (PIECE_BYTES <= 0 or g.keep_text
            or (d is not None and (len(d) != 3 or abs(sum(c * c for c in d) ** 0.5 - 1.0) > 1e-9))):
        return None
    if text is not None:
        facts = _TextFacts(text)
        return (io.StringIO(text), "\n", facts) if facts.plain else None
    if path == "-":
        return None
    try:
        f = open(path, "rb")
    except OSError:
        return None  # the whole-file read reports it (IO001)
    try:
        st = os.fstat(f.fileno())
    except OSError:
        st = None
    if st is None or not stat.S_ISREG(st.st_mode) or st.st_size > g.max_file_bytes:
        f.close()
        return None
    return f, b"\n", FileFacts(path)


def _run_chunks(path, machine, options, text):
    name = "<stdin>" if path == "-" and text is None else str(path)
    if name != "<stdin>" or PIECE_BYTES <= 0:
        yield from _run_named(path, name, machine, options, text)
        return
    # standard input: spooled to a file in blocks, then read as one (general interpreter's)
    from ._stream_read import spool_stdin

    spooled, failed = spool_stdin(options.gcode.max_file_bytes)
    if spooled is None:
        from .machine import default_machine

        yield from stream_toolpath(failed, machine or default_machine(), options)
        return
    try:
        yield from _run_named(spooled, name, machine, options, None)
    finally:
        os.unlink(spooled)


def _run_named(path, name, machine, options, text):
    from .gcode import read_program
    from .machine import default_machine
    from .pipeline import _within_sample_limit

    machine = machine or default_machine()
    how = _piece_source(path, options, text)
    if how is not None:
        f, nl, facts = how
        segs = Segments(fast_pieces(f.read, PIECE_BYTES, nl, options.gcode, name),
                        options, Source(name, "", 0), limits=True)

        def ready():
            facts.wait()
            if facts.error is not None or not facts.plain:
                raise Refused("not plain ASCII text with LF line ends")
            segs.source = Source(name, facts.sha256, facts.n_lines)

        sent = over = False
        try:
            for item in _stream(segs, machine, options, ready):
                sent = True
                yield item
            return
        except Refused:  # the general interpreter's: read the program whole
            why = "the fast path left the program to the general interpreter"
        except OverLimit:  # GC023, with the whole program's figures: count the rest
            why = "the program needs more samples than a streamed run may take"
            try:
                segs.drain()
                ready()
                over = True
            except Refused:
                pass
        finally:
            f.close()
        if sent:
            yield Restart(why)
        if over:
            yield from _over_limit(segs, machine, options)
            return
    if PIECE_BYTES > 0:  # the general interpreter's pieces (docs/gcode.md "Bounded memory")
        from .gcode._lazy import ProgramPieces, read_pieces

        got = read_pieces(path, options.gcode, text=text, name=name, fast=how is None)
        if isinstance(got, ProgramPieces):
            yield from _general_run(got, machine, options)
            return
    else:
        got = read_program(path, options.gcode, text=text, name=name)
    toolpath = _within_sample_limit(got, options, limit=options.max_streamed_samples,
                                    per_segment=options.max_samples)
    yield from stream_toolpath(toolpath, machine, options)


def _general_run(got, machine, options):
    """The chunks of a program the general interpreter hands on in pieces (``got``:
    :class:`~orthopost.gcode._lazy.ProgramPieces`), then its Summary; a GC023 program's
    (the whole program's sample figures, as the fast path's pieces count them)."""
    segs = Segments(got.pieces, options, got.source, limits=True)
    sent = False
    try:
        for item in _stream(segs, machine, options):
            sent = True
            yield item
        return
    except OverLimit:
        segs.drain()
    if sent:
        yield Restart("the program needs more samples than a streamed run may take")
    yield from _over_limit(segs, machine, options)


def _over_limit(segs: Segments, machine, options):
    """The run of a program over the streamed sample limit (GC023), with the whole
    program's sample figures (``segs`` read to its end)."""
    from .pipeline import gc023_toolpath

    yield from stream_toolpath(gc023_toolpath(segs.source, segs.diagnostics, *segs.count_limit,
                                              options, limit=options.max_streamed_samples,
                                              per_segment=options.max_samples),
                               machine, options)
