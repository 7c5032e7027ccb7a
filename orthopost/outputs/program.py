"""The joint-space program: RS-274/NGC for a controller whose axes are the three actuators.

A controller with trivial kinematics interpolates **linearly in joint space**
between the points it is given.  On the Orthoglide a straight joint-space
line is a curve in Cartesian space, so the points are chosen
(:func:`select_points`) such that every joint-space block stays within a chord
tolerance (default 1 µm, ``machine.post.chord_tolerance``) of the programmed
Cartesian path, measured with direct kinematics against the analytic lines and
arcs (docs/joint-program.md gives the format and the error bound).

Point selection (:mod:`orthopost.outputs._selection`)
------------------------------------------------------
:func:`select_points` keeps the start, every segment end, and between them, greedily,
the longest blocks that hold the chord tolerance (less what
rounding the words to ``precision`` decimals can move the tool).

Program text
------------
:func:`joint_program_text` writes a provenance header, ``G21 G90 G93 G61``,
the machine file's preamble, a positioning ``G0`` to the start point, one
``G1`` per kept point with the inverse-time ``F`` of its planned duration
(``G0`` for rapids), the events and dwells at their points, the postamble and
``M2``.

Streaming
---------
:class:`JointProgramWriter` writes a program chunk by chunk (chunks of whole
segments, ``orthopost.stream``): ``add(chunk)`` selects the chunk's points,
writes its blocks to a spool file beside the target and replays them (on a
thread of its own, while the caller goes on with the next chunk);
``close(summary)`` writes the header (which needs the whole program: cycle
time, peak utilisation, point count) and the spooled body into the target
atomically.  The modal state (N numbers, the last point, the reader's modes)
carries over from chunk to chunk, so the text is the same bytes for any cut;
:func:`write_joint_program` is the one-chunk case.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import os
import re
import shutil
import tempfile
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from .._version import __version__
from ..diagnostics import Diagnostic, make
from ..gcode.toolpath import SegmentKind
from ._selection import Selection, all_finite, select_points, unmet_diagnostic

__all__ = [
    "LINE_LIMIT",
    "JointProgram",
    "JointProgramWriter",
    "ProgramSummary",
    "Selection",
    "build_joint_program",
    "joint_program_text",
    "select_points",
    "write_joint_program",
]

#: rs274 (LinuxCNC) rejects lines longer than this (characters).
LINE_LIMIT = 252

# -- text --------------------------------------------------------------------------------
@dataclass(frozen=True)
class JointProgram:
    """A joint-space program and what went into it."""

    text: str
    selection: Selection
    n_blocks: int  # motion blocks (the positioning G0 included)
    cycle_time: float  # s, the plan's
    diagnostics: tuple[Diagnostic, ...]


@dataclass(frozen=True)
class ProgramSummary:
    """What :func:`write_joint_program` wrote (``written`` False when it refused).

    ``max_deviation`` (mm) is the larger of the selection's and the replay's measurement.
    """

    path: str
    written: bool
    n_blocks: int
    n_points: int
    n_samples: int
    cycle_time: float
    max_deviation: float
    chord_tolerance: float
    diagnostics: tuple[Diagnostic, ...] = field(default=())
    replay: object = None  # ReplayReport of the verification (None when not run)


def _comment(text: str, limit: int = LINE_LIMIT) -> str:
    """One comment line: parentheses inside become brackets, long text is cut."""
    body = text.replace("(", "[").replace(")", "]").replace("\n", " ").strip()
    if len(body) + 2 > limit:
        body = body[: limit - 5] + "..."
    return f"({body})"


_LENGTH_OFFSET = re.compile(r"\bG\s*4\s*[39](?:\.\d)?\b|\bH\s*[-+]?\d+(?:\.\d*)?", re.IGNORECASE)


#: the program's own end: the joint-space program ends with its own M2, after the postamble
_PROGRAM_END = re.compile(r"\bM\s*0*(?:2|30)\b(?!\.)", re.IGNORECASE)


def _event_lines(ev, comments: bool) -> list[str]:
    """G-code lines for one toolpath event (tool length offsets are dropped: the Cartesian
    stage already applied them, on the joint axes they would shift an actuator; program
    ends are dropped: the joint-space program writes its own M2 last)."""
    words = ev.words.strip()
    if ev.kind in ("comment", "message"):
        inner = words[1:-1] if words.startswith("(") and words.endswith(")") else words
        if ev.kind == "message":
            if not inner.upper().startswith("MSG"):
                inner = f"MSG, {inner}"
            return [_comment(inner)]
        return [_comment(inner)] if comments else []
    words = " ".join(_PROGRAM_END.sub(" ", _LENGTH_OFFSET.sub(" ", words)).split())
    return [words] if words else []


def _fmt_feed(f: np.ndarray) -> list[str]:
    """Inverse-time F words with 10 significant digits, never in exponent form.

    All values are formatted by one ``%`` operation (C speed); the rare value
    that ``%g`` writes with an exponent (F < 1e-4 or >= 1e10) is redone positionally.
    """
    if not len(f):
        return []
    out = (("%.10g\n" * len(f)) % tuple(f.tolist())).split("\n")[:-1]
    for i in [i for i, x in enumerate(out) if "e" in x]:
        out[i] = np.format_float_positional(f[i], precision=10, unique=False, fractional=False,
                                            trim="-")
    return out


def _fmt_blocks(cmd: np.ndarray, g0: np.ndarray, fwords: list[str], xyz: str) -> list[str]:
    """One motion line per row of ``cmd`` (k, 3), by one ``%`` operation over all of them
    (the reference formatting; :func:`_motion_text` does the same with integer arithmetic)."""
    k = len(cmd)
    if not k:
        return []
    rapid = g0.tolist()
    pre = [("G0" if r else "G1") for r in rapid]
    suf = [("" if r else " F" + f) for r, f in zip(rapid, fwords)]
    x, y, z = cmd[:, 0].tolist(), cmd[:, 1].tolist(), cmd[:, 2].tolist()
    flat = tuple(itertools.chain.from_iterable(zip(pre, x, y, z, suf)))
    return ((("%s " + xyz + "%s\n") * k) % flat).split("\n")[:-1]


def _motion_text(cmd: np.ndarray, g0: np.ndarray, feed: np.ndarray, letters, p: int,
                 xyz: str) -> tuple[str, np.ndarray]:
    """:func:`_motion_bytes` as text."""
    data, ends = _motion_bytes(cmd, g0, feed, letters, p, xyz)
    return str(data, "ascii"), ends


def _motion_bytes(cmd: np.ndarray, g0: np.ndarray, feed: np.ndarray, letters, p: int,
                  xyz: str, scratch: dict | None = None) -> tuple[memoryview, np.ndarray]:
    """The motion lines ``G0|G1 <a>.. <b>.. <c>.. [F..]`` of :func:`_fmt_blocks` and
    :func:`_fmt_feed`, byte for byte, written into one byte buffer with integer
    arithmetic by a compiled loop (``_program_text.format_motion``; the rare number
    it cannot be sure of -- a rounding tie, an exponent -- sends its line to the ``%``
    formatting).

    cmd : (k, 3) mm; g0 : (k,) bool, rapid lines (no F); feed : (k,) 1/min, F > 0

    Returns the ASCII bytes (``k`` newline-terminated lines; a memoryview of the
    buffer the kernel wrote, not copied) and the offset of each line's end in them
    (k,) (after its newline).  ``scratch`` (a dict, optional): the buffers are kept
    there and written again by the next call (a streamed writer's chunks: fresh
    buffers every chunk would cost their page faults), so the caller is done with
    the returned views before that call.
    """
    from . import _program_text as T
    from .replay import _scratch_arrays

    k = len(cmd)
    if not k:
        return memoryview(b""), np.zeros(0, np.int64)
    p = int(p)
    if p > 18 or len(letters) != 3:  # beyond int64 digits: the reference formatting
        lines = _fmt_blocks(cmd, g0, _fmt_feed(feed), xyz)
        return (memoryview("".join(x + "\n" for x in lines).encode("ascii")),
                np.cumsum([len(x) + 1 for x in lines]))
    buf, ends, ok = _scratch_arrays(scratch, (("buf", k * T.line_bound(p), np.uint8),
                                              ("ends", k, np.int64), ("ok", k, bool)))
    codes = np.frombuffer("".join(letters).encode("ascii"), np.uint8).copy()
    size = T.format_motion(np.asarray(cmd, np.float64).T,  # (a view of a column-major cmd)
                           np.ascontiguousarray(g0, bool),
                           np.ascontiguousarray(feed, np.float64), codes, p, float(10 ** p),
                           buf, ends, ok)
    data = memoryview(buf[:size])
    redo = np.flatnonzero(~ok)
    if len(redo):  # rare: those lines by the reference formatting, spliced in
        new = _fmt_blocks(cmd[redo], g0[redo], _fmt_feed(feed[redo]), xyz)
        parts, at = [], 0
        for j, line in zip(redo.tolist(), new):
            cut = int(ends[j])  # the line was left out: its place
            parts += [data[at:cut], line.encode("ascii"), b"\n"]
            at = cut
        parts.append(data[at:])
        data = memoryview(b"".join(parts))
        delta = np.zeros(k, np.int64)
        delta[redo] = np.fromiter((len(x) + 1 for x in new), np.int64, len(new))
        ends = ends + np.cumsum(delta)
    return data, ends


def _peaks(result):
    """What the header's utilisation line needs from one chunk (maxima and minima
    combine exactly over chunks): peak |rate| per actuator when the plan has no
    re-derived utilisation, and the range of each stroke fraction (NaN ignored)."""
    m, plan = result.machine, result.plan
    out = {}
    with np.errstate(invalid="ignore", all="ignore"):
        for name, arr, lim in (("velocity", plan.rho_dot, m.velocity_max),
                               ("acceleration", plan.rho_ddot, m.acceleration_max)):
            if len(arr):
                out[name] = _extrema(arr)[2] / lim
        rho = result.joints.rho
        if len(rho):
            lo, hi = m.stroke
            ext = _extrema(rho)
            # the fraction is monotonic in rho (rounding too): its extremes are the
            # extremes' fractions
            f_lo, f_hi = (ext[0] - lo) / (hi - lo), (ext[1] - lo) / (hi - lo)
            out["stroke_lo"] = np.fmin(f_lo, f_hi)
            out["stroke_hi"] = np.fmax(f_lo, f_hi)
    return out


def _extrema(arr) -> np.ndarray:
    """(3, k): per column of ``arr`` (n, k), n >= 1, its smallest and largest value and
    largest ``|value|``, NaN ignored (NaN for a column of NaN only): ``np.nanmin``,
    ``np.nanmax`` and ``np.nanmax(np.abs(arr))`` along axis 0, by numpy's NaN-skipping
    reductions (``fmin``, ``fmax``: vectorized, no copy of the column-major array, no
    warning for a column of NaN).  Extremes are exact: the same values whichever way
    they are found."""
    arr = np.asarray(arr, np.float64)
    lo, hi = np.fmin.reduce(arr, axis=0), np.fmax.reduce(arr, axis=0)
    return np.stack((lo, hi, np.fmax(np.abs(lo), np.abs(hi))))


def _merge_peaks(acc: dict, new: dict) -> dict:
    for k, v in new.items():
        if k not in acc:
            acc[k] = v
        else:
            acc[k] = (np.fmin if k == "stroke_lo" else np.fmax)(acc[k], v)
    return acc


def _utilisation(machine, util, peaks: dict) -> str:
    """Peak |rate| / limit per actuator (the plan's re-derived figures ``util`` when it
    has them, else ``peaks``) and where in its stroke each actuator goes."""
    letters = machine.post.axis_letters
    if util is not None:
        rows = [("velocity", util.velocity), ("acceleration", util.acceleration)]
        rows.append(("jerk" if util.jerk_checked else "jerk [not planned]", util.jerk))
    else:
        rows = [(name, peaks[name]) for name in ("velocity", "acceleration") if name in peaks]
    parts = [name + " " + " ".join(f"{c} {100 * float(v):.1f}%" for c, v in zip(letters, peak))
             for name, peak in rows]
    if "stroke_lo" in peaks:
        parts.append("stroke " + " ".join(
            f"{c} {100 * a:.1f}-{100 * b:.1f}%" for c, a, b in
            zip(letters, peaks["stroke_lo"], peaks["stroke_hi"])))
    return "; ".join(parts)


#: the header's line count (fixed: the body's line numbers are known before it is written)
_HEADER_LINES = 10


def _header(source, machine, tol: float, rapids: str, n_points: int, n_samples: int,
            dev: float, cycle_time: float, mode: str, utilisation: str) -> list[str]:
    m, src = machine, source
    letters = m.post.axis_letters
    off = m.joints.encoder_offset
    lines = [
        f"orthopost {__version__} joint-space program for {m.name}",
        f"source: {src.path}",
        f"source sha256: {src.sha256}",
        f"machine: {m.source}",
        f"machine sha256: {m.sha256 or 'n/a'}",
        "axes: " + ", ".join(f"{c} = rho_{i + 1} - {off[i]:g} mm" for i, c in enumerate(letters))
        + " [trivial kinematics]",
        (f"points: {n_points} of {n_samples} samples; chord tolerance {tol * 1e3:g} um, "
         f"largest checked deviation {dev * 1e3:.4f} um"),
        f"estimated cycle time: {cycle_time:.6g} s ({mode} time law)",
        f"peak utilisation (plan): {utilisation}",
        "F words: inverse time [G93], 1/min, one per G1; "
        + ("rapids as G0 at the controller's speed" if rapids == "G0"
           else "rapids as timed G1 blocks"),
    ]
    assert len(lines) == _HEADER_LINES
    return [_comment(x) for x in lines]


def _items(result, comments: bool):
    """Non-motion items keyed by the sample where they happen: (sample, order, lines)."""
    tp, smp = result.toolpath, result.samples
    n, m = len(smp), len(tp)
    first = np.concatenate((smp.seg_first, [n + 1]))

    def at(seg):
        return int(min(max(first[seg] - 1, 0), n - 1))

    items = []
    events = tp.events
    for k, ev in enumerate(events):
        nxt = events[k + 1] if k + 1 < len(events) else None
        if (nxt is not None and nxt.line == ev.line and nxt.segment == ev.segment
                and set(ev.words.split()) <= set(nxt.words.split())):
            continue  # e.g. "S1000" then "M3 S1000" from one block: the second says it all
        lines = _event_lines(ev, comments)
        if lines:
            items.append((at(min(ev.segment, m)), ev.segment, 0, lines))
    for k in np.flatnonzero(tp.kind == SegmentKind.DWELL).tolist():
        items.append((at(k), k, 1, [f"G4 P{tp.dwell[k]:.6f}".rstrip("0").rstrip(".")
                                    if tp.dwell[k] else "G4 P0"]))
    items.sort(key=lambda x: (x[0], x[1], x[2]))
    return items


class _Body:
    """The program's text after the header, chunk by chunk, and what the header and
    the summary need to know of it.  Holds the modal state that crosses chunks: the
    next N number, the last point (the next chunk's start), the line count."""

    def __init__(self, machine, tol: float, comments: bool, rapids: str):
        if rapids not in ("G0", "G1"):
            raise ValueError(f"rapids must be 'G0' or 'G1', got {rapids!r}")
        self.machine, self.tol, self.comments, self.rapids = machine, tol, comments, rapids
        post = machine.post
        self.post = post
        self.p = int(post.precision)
        a, b, c = post.axis_letters
        self.xyz = f"{a}%.{self.p}f {b}%.{self.p}f {c}%.{self.p}f"
        self.offset = np.asarray(machine.joints.encoder_offset, dtype=np.float64)
        self.nno = post.line_number_start
        self.n_lines = 0  # lines written after the header
        self.started = False  # the first chunk (modes, preamble, positioning G0) is out
        self.last_rho = None  # (3,) mm, the last point written
        self.n_points = 0
        self.n_samples = 0
        self.n_motion = 0  # motion blocks, the positioning G0 included
        self.max_dev = None
        self.unmet = None  # (blocks, dev, budget, line) summed over chunks
        self.short: list[Diagnostic] = []
        self.too_long: list[int] = []  # line numbers (in the whole program) over LINE_LIMIT
        self.peaks: dict = {}
        self.cycle_time = 0.0
        self.mode = ""
        self.source = None
        self.scratch: dict = {}  # the formatter's buffers, reused chunk after chunk

    # -- lines -------------------------------------------------------------------------
    def _emit(self, out: list, lines, verbatim=False):
        """Append generated lines (N-numbered when asked, except comments) or verbatim ones,
        as one piece of text."""
        if not lines:
            return
        post = self.post
        if verbatim or not post.line_numbers:
            done = list(lines)
        elif not any(x.startswith("(") for x in lines):  # motion chunks: one format operation
            step = post.line_number_step
            k = len(lines)
            nums = range(self.nno, self.nno + k * step, step)
            flat = tuple(itertools.chain.from_iterable(zip(nums, lines)))
            done = (("N%d %s\n" * k) % flat).split("\n")[:-1]
            self.nno += k * step
        else:
            step = post.line_number_step
            done = []
            for x in lines:
                if x.startswith("("):
                    done.append(x)
                else:
                    done.append(f"N{self.nno} {x}")
                    self.nno += step
        if max(map(len, done)) > LINE_LIMIT:
            base = _HEADER_LINES + self.n_lines + 1
            self.too_long.extend(base + i for i, x in enumerate(done) if len(x) > LINE_LIMIT)
        self.n_lines += len(done)
        out.append(("\n".join(done) + "\n").encode("utf-8"))

    def _emit_motion(self, out: list, data: memoryview, ends: np.ndarray, i: int, j: int):
        """Append motion lines ``i .. j - 1`` of a chunk's motion bytes (``ends``: the
        lines' end offsets), N-numbered when asked."""
        if j <= i:
            return
        piece = data[(ends[i - 1] if i else 0):ends[j - 1]]  # (a view)
        if self.post.line_numbers:
            self._emit(out, str(piece, "ascii").split("\n")[:-1])
            return
        # motion lines are far shorter than LINE_LIMIT (three words and an F)
        self.n_lines += j - i
        out.append(piece)

    def chunk(self, result, selection: Selection | None = None,
              geometry=None) -> tuple[bytes, Selection]:
        """The text of one chunk, UTF-8 encoded (the first also writes the modes, the
        preamble and the positioning G0), and its selection (``geometry``: the
        chunk's ``replay.path_geometry``, when the caller has it)."""
        post = self.post
        first = not self.started
        sel = selection if selection is not None else select_points(
            result, self.tol, post.precision, start=None if first else self.last_rho,
            geometry=geometry)
        kind = result.toolpath.kind[sel.segment] if len(sel.segment) else np.zeros(0, np.int8)
        g0 = (kind == SegmentKind.RAPID) & (self.rapids == "G0")
        # (the words of the blocks' ends, by columns as sel.rho: the formatter's view)
        body, ends = _motion_bytes(sel.rho[1:] - self.offset, g0,
                                   60.0 / np.maximum(sel.duration, 1e-9),
                                   post.axis_letters, self.p, self.xyz, self.scratch)
        n_body = len(ends)
        # events and dwells at their points (sample index -> kept point index: the kept
        # samples' indices increase, refinement points (-1) between them)
        real = np.flatnonzero(sel.sample >= 0)
        real_samples = sel.sample[real]
        out: list[str] = []
        if first:
            self._emit(out, ["G21 G90 G93 G61"])
            self._emit(out, [x.rstrip() for x in post.preamble.splitlines() if x.strip()],
                       verbatim=True)
            if len(sel.rho):  # a program without motion has no start point to go to
                self._emit(out, ["G0 " + self.xyz % tuple(sel.rho[0] - self.offset)])
                self.n_motion += 1
                self.n_points += 1
            self.n_samples = len(result.samples)
            self.started = True
            self.source = result.source
        else:
            self.n_samples += max(len(result.samples) - 1, 0)
        done = 0
        items = _items(result, self.comments)
        at = np.fromiter((x[0] for x in items), np.int64, len(items))
        pos = np.minimum(np.searchsorted(real_samples, at), max(len(real) - 1, 0))
        kept = (real[pos] if len(real) else pos)
        # always kept (events and dwells sit at segment ends); else (-1) where it is
        kept = np.where(real_samples[pos] == at, kept, -1) if len(real) else kept - 1
        for j, (_sample, _seg, _order, lines) in zip(kept.tolist(), items):
            if j > done:
                self._emit_motion(out, body, ends, done, j)
                done = j
            self._emit(out, lines)
        self._emit_motion(out, body, ends, done, n_body)
        # what the header and the summary need
        self.n_motion += n_body
        self.n_points += n_body
        if len(sel.rho):
            self.last_rho = sel.rho[-1].copy()
        if len(sel.deviation):
            d = float(sel.deviation.max())
            self.max_dev = d if self.max_dev is None else max(self.max_dev, d)
        if sel.unmet is not None:
            u = sel.unmet
            self.unmet = u if self.unmet is None else (
                self.unmet[0] + u[0], *(u[1:] if u[1] - u[2] > self.unmet[1] - self.unmet[2]
                                        else self.unmet[1:]))
        self.short.extend(d for d in sel.diagnostics if d.code == "PT001")
        _merge_peaks(self.peaks, _peaks(result))
        self.cycle_time, self.mode = float(result.plan.cycle_time), result.plan.mode
        return b"".join(out), sel

    def tail(self) -> bytes:
        """The postamble and ``M2``."""
        out: list[str] = []
        self._emit(out, [x.rstrip() for x in self.post.postamble.splitlines() if x.strip()],
                   verbatim=True)
        self._emit(out, ["M2"])
        return b"".join(out)

    def header(self, summary=None) -> list[str]:
        """The header, from what the chunks said and the ``summary`` of the run
        (cycle time, time law, utilisation; None: the last chunk's figures)."""
        cycle = float(getattr(summary, "cycle_time", self.cycle_time))
        mode = getattr(summary, "mode", self.mode)
        util = getattr(summary, "utilisation", None)
        n_samples = int(getattr(summary, "n_samples", self.n_samples))
        source = getattr(summary, "source", None) or self.source
        return _header(source, self.machine, self.tol, self.rapids, self.n_points, n_samples,
                       self.max_dev or 0.0, cycle, mode,
                       _utilisation(self.machine, util, self.peaks))

    def diagnostics(self, src) -> list[Diagnostic]:
        diags = []
        if self.unmet is not None:
            diags.append(unmet_diagnostic(self.unmet, self.tol, src))
        diags.extend(self.short)
        if self.too_long:
            diags.append(make("PT005", f"{len(self.too_long)} line(s) of the joint-space program "
                              f"are longer than {LINE_LIMIT} characters (first: line "
                              f"{self.too_long[0]}; check the machine file's "
                              "preamble/postamble)", file=src))
        return diags


def _tolerance(machine, chord_tolerance):
    return machine.post.chord_tolerance if chord_tolerance is None else float(chord_tolerance)


def build_joint_program(result, *, chord_tolerance: float | None = None, comments: bool = False,
                        rapids: str = "G0", selection: Selection | None = None) -> JointProgram:
    """Select the points and write the program text (no I/O).

    Parameters
    ----------
    result : orthopost.pipeline.Result
    chord_tolerance : float, mm (default ``machine.post.chord_tolerance``)
    comments : bool, carry the source program's comments over
    rapids : ``"G0"`` (rapids at the controller's own speed) or ``"G1"`` (rapids as
        timed G1 blocks with their planned durations)
    selection : Selection, optional, reuse points selected before
    """
    tol = _tolerance(result.machine, chord_tolerance)
    body = _Body(result.machine, tol, comments, rapids)
    data, sel = body.chunk(result, selection)
    tail = body.tail()
    head = "\n".join(body.header(_summary_of(result))) + "\n"
    return JointProgram(text=head + str(data + tail, "utf-8"), selection=sel,
                        n_blocks=body.n_motion,
                        cycle_time=float(result.plan.cycle_time),
                        diagnostics=tuple(body.diagnostics(result.source.path)))


def _summary_of(result):
    """What the header takes from ``orthopost.stream.summary_of(result)``."""
    p = result.plan
    return SimpleNamespace(cycle_time=float(p.cycle_time), mode=p.mode,
                           utilisation=getattr(p, "utilisation", None),
                           n_samples=len(result.samples), source=result.source)


def joint_program_text(result, **kwargs) -> str:
    """The joint-space program as text (see :func:`build_joint_program` for the options)."""
    return build_joint_program(result, **kwargs).text


class JointProgramWriter:
    """Write a joint-space program chunk by chunk (the chunk contract of ``orthopost.stream``).

    >>> w = JointProgramWriter("part-joints.ngc", inputs=("part.ngc",))  # doctest: +SKIP
    >>> for chunk in chunks:                                             # doctest: +SKIP
    ...     w.add(chunk)
    >>> summary = w.close(run_summary)                                   # doctest: +SKIP

    ``add(chunk)`` takes the chunks in program order (``pipeline.Result``
    objects of consecutive segment ranges; a whole-program Result is the one
    chunk of its program); ``close(summary)`` writes the program (header,
    then the body spooled by ``add``) atomically and returns a
    :class:`ProgramSummary`; ``abort()`` drops everything and leaves the
    target as it was.  The text is byte-identical to
    :func:`write_joint_program`'s on the whole program, however it is cut.

    With ``verify`` (default) every chunk's text is read back and replayed
    against the chunk's path -- on a thread of its own, while the caller goes on
    with the next chunk (one chunk in flight; ``close`` waits for it); nothing is
    written (the
    summary's ``written`` is False and an error diagnostic says why) when a
    sample is unreachable, a block cannot meet the chord tolerance, a line is
    too long, or the replay finds the program off the path.  Raises
    :class:`~orthopost.outputs.atomic.OutputRefused` at once if ``path`` is
    one of ``inputs``.
    """

    def __init__(self, path, *, chord_tolerance: float | None = None, comments: bool = False,
                 rapids: str = "G0", verify: bool = True, inputs=()):
        from .atomic import check_not_input

        if rapids not in ("G0", "G1"):
            raise ValueError(f"rapids must be 'G0' or 'G1', got {rapids!r}")
        self.path = os.fspath(path)
        check_not_input(self.path, inputs)
        self.inputs = tuple(inputs)
        self._chord_tolerance, self._comments, self._rapids = chord_tolerance, comments, rapids
        self._verify = verify
        self._pending = None  # the replay running on the replay thread (a Future)
        self._body: _Body | None = None
        self._spool = None
        self._spool_path = None
        self._reports = []
        self._parse_state: dict = {}
        self._parse_scratch: dict = {}  # the reader's work arrays, reused chunk after chunk
        self._last_move_rho = None
        self._unreachable = 0
        self._n_chunks = 0
        self._n_samples = 0
        self._closed = False

    # -- chunks --------------------------------------------------------------------------
    def add(self, chunk) -> None:
        """Select, write (to the spool) and replay one chunk."""
        if self._closed:
            raise ValueError("JointProgramWriter: add() after close() or abort()")
        m = chunk.machine
        if self._body is None:
            self._tol = _tolerance(m, self._chord_tolerance)
            self._body = _Body(m, self._tol, self._comments, self._rapids)
            self._src = chunk.source.path
            self._machine = m
            folder = os.path.dirname(os.path.abspath(self.path))
            fd, self._spool_path = tempfile.mkstemp(
                prefix=f".{os.path.basename(self.path)}.", suffix=".body.tmp", dir=folder)
            self._spool = os.fdopen(fd, "wb")
        n = len(chunk.samples)  # neighbouring chunks share a sample
        self._n_samples = n if not self._n_chunks else self._n_samples + max(n - 1, 0)
        self._n_chunks += 1
        rho = chunk.joints.rho
        if self._unreachable or not all_finite(rho):
            self._unreachable += int(np.count_nonzero(~np.isfinite(rho).all(axis=1)))
            return  # nothing is written: the rest only counts the samples
        from .replay import path_geometry, replay_path

        first_line = _HEADER_LINES + self._body.n_lines + 1
        geom = path_geometry(chunk.toolpath, m)  # the selection's and the replay's
        data, _sel = self._body.chunk(chunk, geometry=geom)
        if self._verify and self._body.unmet is None and not self._body.too_long:
            # the replay thread gets what it needs of the chunk, per segment: holding the
            # chunk itself would keep the stream's sample buffers from being reused
            self._submit_replay(replay_path(chunk), data, first_line, geom)
        self._spool.write(data)

    def _submit_replay(self, chunk, text: bytes, first_line: int, geom) -> None:
        """Replay the chunk (its ``replay.ReplayPath``) on the replay thread, after the
        chunk before it (the reader's state crosses chunks): while it runs, the caller
        goes on with the next chunk."""
        import numba

        self._wait_replay()  # at most one in flight; its failure is raised here
        threads = numba.get_num_threads()  # the caller's bound (numba's is per thread)
        self._pending = _replay_thread().submit(self._replay_bounded, threads, chunk, text,
                                                first_line, geom)

    def _replay_bounded(self, threads: int, chunk, text: bytes, first_line: int, geom) -> None:
        import numba

        numba.set_num_threads(threads)
        self._replay(chunk, text, first_line, geom)

    def _wait_replay(self, *, quiet: bool = False) -> None:
        pending, self._pending = self._pending, None
        if pending is not None:
            try:
                pending.result()
            except BaseException:
                if not quiet:
                    raise

    def _replay(self, chunk, text: bytes, first_line: int, geom=None) -> None:
        from .replay import parse_joint_program, replay

        m = self._machine
        # (a chunk after the first starts where the last one ended: a positioning move)
        moves, problems = parse_joint_program(text, m.post.axis_letters, m.joints.encoder_offset,
                                              state=self._parse_state, first_line=first_line,
                                              start=self._last_move_rho,
                                              scratch=self._parse_scratch)
        if problems:  # pragma: no cover - the writer emitting what its reader rejects is a bug
            raise RuntimeError(f"joint-space program unreadable: {problems[:3]}")
        if len(moves):
            self._last_move_rho = moves.rho[-1].copy()
        rep = replay(moves, chunk, chord_tolerance=self._tol, program_file=self.path,
                     geometry=geom)
        if self._reports:  # streamed: per-block figures are not kept (memory stays bounded)
            self._reports[0] = dataclasses.replace(self._reports[0], deviation=np.zeros(0))
            rep = dataclasses.replace(rep, deviation=np.zeros(0))
        self._reports.append(rep)

    # -- the end -------------------------------------------------------------------------
    def close(self, summary=None) -> ProgramSummary:
        """Write the program (header + spooled body + postamble + ``M2``) atomically.

        ``summary`` : ``orthopost.stream.Summary`` of the run (its cycle time,
        time law, utilisation and sample count go into the header), or None
        (the last chunk's figures).
        """
        from .atomic import atomic_open
        from .replay import merge_reports

        if self._closed:
            raise ValueError("JointProgramWriter: close() after close() or abort()")
        self._closed = True
        try:
            self._wait_replay()
            return self._finish(summary, atomic_open, merge_reports)
        finally:
            self._wait_replay(quiet=True)
            self._drop_spool()

    def _finish(self, summary, atomic_open, merge_reports) -> ProgramSummary:
        body = self._body
        n = int(getattr(summary, "n_samples", self._n_samples))
        if body is None:  # no chunk at all: an empty program
            raise ValueError("JointProgramWriter: close() without any chunk")
        tol = self._tol
        cycle = float(getattr(summary, "cycle_time", body.cycle_time))
        if self._unreachable:
            d = make("PT005", "joint-space program not written: "
                     f"{self._unreachable} sample(s) are unreachable", file=self._src)
            return ProgramSummary(self.path, False, 0, 0, n, cycle, float("nan"), tol, (d,))
        tail = body.tail()
        diags = body.diagnostics(self._src)
        maxdev = body.max_dev or 0.0
        rep = None
        if self._verify and not any(d.code in ("PT003", "PT005") for d in diags):
            rep = merge_reports(self._reports, chord_tolerance=tol, program_file=self.path)
            diags.extend(rep.diagnostics)
            maxdev = max(maxdev, rep.max_deviation)
        written = not any(d.code in ("PT003", "PT005") for d in diags)
        if written:
            head = ("\n".join(body.header(summary)) + "\n").encode("utf-8")
            self._spool.flush()
            with atomic_open(self.path, inputs=self.inputs) as f:
                f.write(head)
                with open(self._spool_path, "rb") as g:
                    _copy_file(g, f)
                f.write(tail)
        return ProgramSummary(self.path, written, body.n_motion, body.n_points, n, cycle,
                              maxdev, tol, tuple(diags), rep)

    def abort(self) -> None:
        """Drop the program: nothing is written, the target stays as it was."""
        self._closed = True
        self._wait_replay(quiet=True)
        self._drop_spool()

    def _drop_spool(self):
        if self._spool is not None:
            with contextlib.suppress(OSError):
                self._spool.close()
            self._spool = None
        if self._spool_path is not None:
            with contextlib.suppress(OSError):
                os.unlink(self._spool_path)
            self._spool_path = None

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self.abort()
        return False


def _copy_file(src, dst) -> None:
    """Append file ``src``'s bytes to ``dst`` (binary files): by ``os.sendfile``, in
    the kernel, where the platform has it, else through a buffer."""
    dst.flush()
    size = os.fstat(src.fileno()).st_size
    sent = 0
    try:
        while sent < size:
            n = os.sendfile(dst.fileno(), src.fileno(), sent, size - sent)
            if n <= 0:
                break
            sent += n
    except (AttributeError, OSError):
        pass
    if sent < size:
        src.seek(sent)
        shutil.copyfileobj(src, dst, 1 << 20)
        dst.flush()
    else:
        dst.seek(0, os.SEEK_END)  # (the file object's position follows the fd's)


_REPLAY_THREAD = None


def _replay_thread():
    """The one thread that replays streamed chunks (its own: the kernels' thread pool
    only runs kernel parts, which never wait)."""
    global _REPLAY_THREAD
    if _REPLAY_THREAD is None or _REPLAY_THREAD[1] != os.getpid():  # (not a forked child's)
        from concurrent.futures import ThreadPoolExecutor

        _REPLAY_THREAD = (ThreadPoolExecutor(max_workers=1, thread_name_prefix="orthopost-replay"),
                          os.getpid())
    return _REPLAY_THREAD[0]


def write_joint_program(path, result, *, chord_tolerance: float | None = None,
                        comments: bool = False, rapids: str = "G0", verify: bool = True,
                        inputs=()) -> ProgramSummary:
    """Write the joint-space program of ``result`` to ``path`` atomically.

    The one-chunk case of :class:`JointProgramWriter`: ``add(result)`` then
    ``close()`` with the result's own cycle time, time law and utilisation.
    With ``verify`` (default) the text is read back and replayed
    (:func:`orthopost.outputs.replay.replay`) before it is written; its
    diagnostics join the summary's.  Nothing is written (``written`` False, an
    error diagnostic says why) when a sample is unreachable, a block cannot
    meet the chord tolerance, or the replay finds the program off the path.
    Raises :class:`~orthopost.outputs.atomic.OutputRefused` if ``path`` is one
    of ``inputs`` (the run's input files).
    """
    w = JointProgramWriter(path, chord_tolerance=chord_tolerance, comments=comments,
                           rapids=rapids, verify=verify, inputs=inputs)
    try:
        w.add(result)
    except BaseException:
        w.abort()
        raise
    return w.close(_summary_of(result))
