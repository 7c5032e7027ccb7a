"""Streaming: a program cut into chunks of whole segments (docs/architecture.md, "Chunks").

This module holds the chunk contract; the streamed run (:func:`run_chunks`) lives in
``orthopost/_stream_run.py`` and is re-exported here.

A **chunk** is an ordinary :class:`~orthopost.pipeline.Result` for the
segments ``[a, b)`` of a program, with ``Result.span`` saying where it sits.
:func:`slice_result` cuts a whole-file Result into exactly the chunk the
streamed pipeline produces for ``[a, b)``; :class:`Summary` holds what is known
only after the last chunk, and :func:`summary_of` makes it from a whole-file
Result.  The conventions (also in /work/notes/chunks.md):

* **Samples.**  Chunk ``[a, b)`` holds the whole-program samples ``f .. l``
  (inclusive), ``f = span.first_sample`` the sample where segment ``a``
  starts (the last sample of the previous chunk: neighbouring chunks share
  one sample) and ``l`` the last sample of segment ``b - 1``.  Every numeric
  array (positions, tangents, ``s``, joints, plan rates) is the whole
  program's, value for value: ``s`` continues the whole-program path length
  (it does not restart at 0) and ``plan.t`` is absolute machine time.  Sample
  0 of a chunk is bookkept like sample 0 of a program: ``u[0] = 0`` and
  ``segment[0]`` is the chunk's first segment with samples (0 if none);
  its tangent, curvature and joint derivatives stay those of the whole
  program's sample (the segment arriving there).
* **Segment indices** in a chunk (``samples.segment``, ``seg_first``, events)
  are chunk-local: whole-program index minus ``span.first_segment``.
* **Dwells** belong to the chunk that holds their DWELL segment: a chunk's
  ``samples.dwell`` counts only its own dwells, so at the shared sample the
  previous chunk has the dwells before the cut and this chunk those after
  it.  ``plan.t[0]`` is the time the chunk starts, i.e. the previous chunk's
  end: its ``t[-1]`` plus its own dwell at its last sample (equal to the
  previous chunk's ``t[-1]`` when no dwell sits at the cut).
  ``plan.cycle_time`` of a chunk is the absolute time at which it ends
  (``t[-1] + samples.dwell[-1]``): the last chunk's is the program's.
* **Per-segment plan arrays** (``seg_time``, ``limiting``, ``feed_planned``)
  are the whole program's for ``[a, b)``; ``tool_times`` are the runs of one
  tool inside the chunk, with absolute ``start`` (a run crossing a cut is
  split; :class:`Summary` joins them again).
* **Diagnostics.**  As in a whole-file Result, ``checks`` and ``plan.diagnostics``
  hold them as their stage made them and ``diagnostics`` holds them sorted
  with ``time`` set.  A chunk carries the diagnostics that have samples
  (checks, plan verification) and whose worst sample lies in one of its
  segments, with **whole-program sample indices** and ``time`` set (local
  index = ``d.worst_sample - span.first_sample``).  Diagnostics without
  samples (the interpreter's, the time law's AV004 feed reductions) and those
  about the program as a whole (:data:`PROGRAM_CODES`: the WS001 margin; the
  CL001 contacts, whose runs of samples cross segments and so cuts) are
  only in the Summary, and so is the toolpath's ``diagnostics`` tuple (a chunk's is
  empty).  A chunk's diagnostics never carry the "(N more such places not
  listed)" suffix of the per-program cap (``orthopost._runs.MAX_RUNS``): the
  cap counts over the whole program, the chunks after it carry none of the
  capped kind, and the Summary's last listed one carries the suffix.
* ``span`` is ``None`` on a whole-program Result.  A writer treats such a
  Result as the one chunk of its program (``Span(0, 0, True)``): the
  one-shot writers are ``add(result)`` then ``close(summary_of(result))``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace

import numpy as np

from .checks import CheckResult
from .densify import PathSamples
from .diagnostics import Diagnostic, has_errors
from .gcode.toolpath import SegmentKind, Source, Toolpath
from .kinematics.joints import JointSamples
from .timing.plan import Plan, ToolTime, Utilisation

__all__ = ["Span", "Summary", "Restart", "summary_of", "slice_result", "run_chunks",
           "stream_toolpath", "sample_bounds", "certain_stops", "MORE_SUFFIX"]

#: diagnostics about the program as a whole (one per program, found by comparing every
#: sample): only in the Summary, like those without samples
PROGRAM_CODES = frozenset({"WS001", "CL001"})  # CL001: contact runs cross segments and cuts

#: The suffix the per-program cap appends to the last listed diagnostic of a kind.
MORE_SUFFIX = re.compile(r" \((\d+) more such places not listed\)$")


@dataclass(frozen=True)
class Span:
    """Where a chunk sits in its program.

    first_segment : int, whole-program index of the chunk's segment 0
    first_sample : int, whole-program index of the chunk's sample 0
    last : bool, the chunk ends the program
    """

    first_segment: int
    first_sample: int
    last: bool


@dataclass(frozen=True)
class Summary:
    """What is known only after a program's last chunk.

    Attributes
    ----------
    source, machine, options : as in the whole-file Result
    segments : int, segments of the whole program (``len(result.toolpath)``)
    n_samples : int, samples of the whole program
    cycle_time : float, s
    tool_times : tuple of ToolTime, as the whole-file plan's
    utilisation : Utilisation or None, peak actuator rates over the program
    mode : str, the time law
    checks : tuple of CheckResult, per check, every diagnostic of the program
    diagnostics : tuple of Diagnostic, every diagnostic, sorted (whole-program
        sample indices, ``time`` set)
    extrema : dict or None, the JSON report's ``extrema`` (None without samples)
    """

    source: Source
    machine: object
    options: object
    segments: int
    n_samples: int
    cycle_time: float
    tool_times: tuple[ToolTime, ...]
    utilisation: Utilisation | None
    mode: str
    checks: tuple[CheckResult, ...]
    diagnostics: tuple[Diagnostic, ...]
    extrema: dict | None = None

    @property
    def passed(self) -> bool:
        return not has_errors(self.diagnostics)


@dataclass(frozen=True)
class Restart:
    """An item of a streamed run: the chunks yielded before it are void.

    The run read the program in pieces with the fast path, which then refused a
    piece (``reason``); the chunks that follow are the whole-file run's, from the
    first one, and the Summary after them is the program's.  A consumer drops what it
    made of the chunks before (``api.post`` starts its outputs again).
    """

    reason: str


def summary_of(result) -> Summary:
    """The :class:`Summary` of a whole-file Result."""
    from .outputs.report import extrema

    p = result.plan
    return Summary(source=result.source, machine=result.machine, options=result.options,
                   segments=len(result.toolpath), n_samples=len(result.samples),
                   cycle_time=float(p.cycle_time), tool_times=tuple(p.tool_times),
                   utilisation=p.utilisation, mode=p.mode, checks=tuple(result.checks),
                   diagnostics=tuple(result.diagnostics),
                   extrema=extrema(result) if len(result.samples) else None)


# -- cutting a whole-file Result ----------------------------------------------------
def sample_bounds(seg_count: np.ndarray, a: int, b: int) -> tuple[int, int]:
    """Whole-program samples ``(f, l)`` (inclusive) of the chunk of segments ``[a, b)``.

    seg_count : (m,) int, samples of each segment (``PathSamples.seg_count``).
    Sample ``f`` is where segment ``a`` starts, ``l`` where segment ``b - 1`` ends.
    """
    before = int(seg_count[:a].sum())
    return before, before + int(seg_count[a:b].sum())


def _cut_toolpath(tp: Toolpath, a: int, b: int) -> Toolpath:
    m = len(tp)
    sl = slice(a, b)
    events = tuple(replace(e, segment=e.segment - a) for e in tp.events
                   if a <= e.segment < b or (b == m and e.segment == m))
    arrays = {name: np.array(getattr(tp, name)[sl]) for name in (
        "kind", "start", "end", "center", "normal", "sweep", "feed", "inverse_time", "dwell",
        "line", "column", "path_mode", "blend_tolerance", "tool")}
    return Toolpath(**arrays, source=tp.source, events=events, diagnostics=())


def own_dwell(tp: Toolpath, seg_count: np.ndarray, a: int, b: int, f: int, n_c: int) -> np.ndarray:
    """(n_c,) s: the dwells of segments ``[a, b)`` at the chunk's samples (chunk-local),
    accumulated in program order as densify accumulates them."""
    out = np.zeros(n_c)
    dw = a + np.flatnonzero(np.asarray(tp.kind[a:b]) == SegmentKind.DWELL)
    if len(dw):
        cum = np.concatenate(([0], np.cumsum(seg_count)))
        np.add.at(out, cum[dw] - f, np.asarray(tp.dwell)[dw])
    return out


def first_moving(seg_count_chunk: np.ndarray) -> int:
    """Chunk-local index of the first segment with samples (0 if none)."""
    moving = np.asarray(seg_count_chunk) > 0
    return int(np.argmax(moving)) if moving.any() else 0


def _cut_samples(smp: PathSamples, tp: Toolpath, a: int, b: int, f: int, l: int, *,
                 copy: bool = True) -> PathSamples:
    """Samples ``f .. l`` of segments ``[a, b)`` as a chunk's PathSamples (module docstring).

    ``copy=False`` leaves ``p``, ``tangent``, ``curvature`` and ``s`` views of ``smp``'s
    arrays (a streamed window's, dropped right after): the same values without copying."""
    rows = slice(f, l + 1)
    n_c = l - f + 1
    keep = np.array if copy else (lambda x: x)
    u = np.array(smp.u[rows])
    u[0] = 0.0
    seg = np.array(smp.segment[rows], dtype=smp.segment.dtype)
    seg -= a
    seg[0] = first_moving(smp.seg_count[a:b])
    return PathSamples(
        p=keep(smp.p[rows]), tangent=keep(smp.tangent[rows]),
        curvature=keep(smp.curvature[rows]), s=keep(smp.s[rows]), u=u,
        segment=seg,
        dwell=own_dwell(tp, smp.seg_count, a, b, f, n_c),
        seg_first=np.array(smp.seg_first[a:b]) - f, seg_count=np.array(smp.seg_count[a:b]),
        tangent_in=np.array(smp.tangent_in[a:b]), tangent_out=np.array(smp.tangent_out[a:b]))


def _cut_joints(j: JointSamples, f: int, l: int, *, copy: bool = True) -> JointSamples:
    """Samples ``f .. l`` of ``j``: copies, or (``copy=False``) views of its read-only arrays."""
    rows = slice(f, l + 1)
    keep = np.array if copy else (lambda x: x)
    return JointSamples(**{name: keep(getattr(j, name)[rows])
                           for name in JointSamples.__dataclass_fields__})


def tool_runs(tool: np.ndarray, line: np.ndarray, seg_time: np.ndarray, t0: float):
    """ToolTime runs of equal ``tool`` over segments with durations ``seg_time`` (m,) s,
    the first starting at absolute time ``t0`` s."""
    m = len(tool)
    if m == 0:
        return ()
    brk = np.flatnonzero(np.concatenate(([True], tool[1:] != tool[:-1])))
    ends = np.append(brk[1:], m)
    starts = np.concatenate(([0.0], np.cumsum(seg_time)))
    return tuple(ToolTime(tool=int(tool[s]), line=int(line[s]), start=float(t0 + starts[s]),
                          duration=float(starts[e] - starts[s])) for s, e in zip(brk, ends))


def _cut_plan(p: Plan, tp: Toolpath, smp_c: PathSamples, a: int, b: int, f: int, l: int,
              t_start: float) -> Plan:
    rows = slice(f, l + 1)
    t = np.array(p.t[rows])
    t[0] = t_start
    seg_time = np.array(p.seg_time[a:b])
    return Plan(mode=p.mode, t=t, speed=np.array(p.speed[rows]),
                rho_dot=np.array(p.rho_dot[rows]), rho_ddot=np.array(p.rho_ddot[rows]),
                seg_time=seg_time, limiting=np.array(p.limiting[a:b]),
                cycle_time=float(t[-1] + smp_c.dwell[-1]), diagnostics=(),
                feed_planned=None if p.feed_planned is None else np.array(p.feed_planned[a:b]),
                tool_times=(tool_runs(np.asarray(tp.tool[a:b]), np.asarray(tp.line[a:b]),
                                      seg_time, t_start) if p.tool_times else ()),
                utilisation=None)


def strip_more(d: Diagnostic) -> Diagnostic:
    """``d`` without the per-program cap's "(N more ...)" suffix."""
    m = MORE_SUFFIX.search(d.message)
    return d if m is None else d.with_(message=d.message[:m.start()])


def _owned(diags, segment: np.ndarray, a: int, b: int):
    """The diagnostics whose worst sample lies in segments [a, b), without the cap's suffix."""
    out = []
    for d in diags:
        if d.worst_sample is None or d.code in PROGRAM_CODES:
            continue
        if a <= int(segment[d.worst_sample]) < b:
            out.append(strip_more(d))
    return tuple(out)


def slice_result(result, a: int, b: int):
    """The chunk of segments ``[a, b)`` of a whole-file ``result``, as streaming makes it.

    Parameters
    ----------
    result : pipeline.Result of a whole program (``span is None``)
    a, b : int, ``0 <= a < b <= len(result.toolpath)`` (``a == b == 0`` for a
        program without segments)

    Returns
    -------
    pipeline.Result with ``span = Span(a, f, b == m)`` (see the module docstring)
    """
    tp = result.toolpath
    m = len(tp)
    if getattr(result, "span", None) is not None:
        raise ValueError("slice_result needs a whole-program Result")
    if not (0 <= a < b <= m or a == b == m == 0):
        raise ValueError(f"segments [{a}, {b}) are not a chunk of a {m}-segment program")
    span_last = b == m
    smp = result.samples
    if len(smp) == 0:  # no segment at all: nothing to cut
        return replace(result, span=Span(0, 0, True))
    f, l = sample_bounds(smp.seg_count, a, b)
    tp_c = _cut_toolpath(tp, a, b)
    smp_c = _cut_samples(smp, tp, a, b, f, l)
    # the chunk starts when the previous chunk ends: after the previous chunk's dwells at f
    before = own_dwell(tp, smp.seg_count, 0, a, 0, f + 1)[f] if a else 0.0
    t_start = float(result.plan.t[f] + before) if a else float(result.plan.t[0])
    plan_c = _cut_plan(result.plan, tp, smp_c, a, b, f, l, t_start)
    checks = tuple(replace(c, diagnostics=_owned(c.diagnostics, smp.segment, a, b))
                   for c in result.checks)
    plan_d = _owned(result.plan.diagnostics, smp.segment, a, b)
    plan_c = replace(plan_c, diagnostics=plan_d)
    return replace(result, toolpath=tp_c, samples=smp_c, joints=_cut_joints(result.joints, f, l),
                   plan=plan_c, checks=checks,
                   diagnostics=_owned(result.diagnostics, smp.segment, a, b),
                   span=Span(a, f, span_last))


from ._stream_cuts import certain_stops  # noqa: E402 - where the streamed run cuts


def __getattr__(name):
    """The streamed run itself (``orthopost._stream_run``, which imports the contract
    above): :func:`run_chunks` and :func:`stream_toolpath`, loaded when first asked for."""
    if name in ("run_chunks", "stream_toolpath"):
        from . import _stream_run

        return getattr(_stream_run, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
