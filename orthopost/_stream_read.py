"""A streamed run's program, read in pieces (docs/architecture.md "Chunks").

:func:`fast_pieces` reads a program file (or text) in pieces of whole lines and
interprets each with the fast path's :func:`~orthopost.gcode.fast.read_piece`,
carrying its modal state; :class:`Segments` holds the segments read so far from
the first one a planning window still needs (a bounded look-ahead), with the
per-segment figures the chunking needs (samples before each segment, path length
before it, the certain exact stops), computed piece by piece to the same bits as
over the whole Toolpath.  No numerics of the chain here.
"""

from __future__ import annotations

import hashlib
import threading
from dataclasses import dataclass, replace

import numpy as np

from .gcode.source import line_pieces
from .gcode.toolpath import Source, Toolpath

__all__ = ["Segments", "FileFacts", "fast_pieces", "line_pieces", "spool_stdin", "PIECE_FIELDS",
           "Refused", "OverLimit"]

#: the per-segment arrays of a Toolpath
PIECE_FIELDS = ("kind", "start", "end", "center", "normal", "sweep", "feed", "inverse_time",
                "dwell", "line", "column", "path_mode", "blend_tolerance", "tool")


class Refused(Exception):
    """The fast path left a piece to the general interpreter: the program is read whole."""


class OverLimit(Exception):
    """The program needs more samples than a streamed run may take (GC023)."""


def spool_stdin(limit: int, stream=None, block: int = 1 << 20):
    """Copy standard input (``stream``: a binary file, default ``sys.stdin.buffer``) to a
    temporary file, in blocks of ``block`` bytes, so that a streamed run reads it in
    pieces (and the general interpreter finds its lines again) as it reads a file.

    Returns ``(path, None)`` (the caller removes the file) or ``(None, toolpath)``: the
    empty Toolpath of ``read_program``'s IO001 (unreadable) or IO007 (more than
    ``limit`` bytes) error.
    """
    import os
    import sys
    import tempfile

    from .diagnostics import make
    from .gcode.source import empty_toolpath, too_large

    stream = sys.stdin.buffer if stream is None else stream
    fd, path = tempfile.mkstemp(prefix="orthopost-stdin-", suffix=".ngc")
    size = 0
    try:
        with os.fdopen(fd, "wb") as out:
            while size <= limit:
                data = stream.read(min(block, limit + 1 - size))
                if not data:
                    break
                out.write(data)
                size += len(data)
    except OSError as exc:
        os.unlink(path)
        reason = exc.strerror or str(exc)
        return None, empty_toolpath("<stdin>", "", [make("IO001", f"cannot read <stdin>: {reason}",
                                                         file="<stdin>")])
    if size > limit:
        os.unlink(path)
        return None, too_large("<stdin>", limit)
    return path, None


class FileFacts:
    """SHA-256, line count and plain-ASCII-LF test of a program file, read in blocks on a
    thread of its own (hashlib releases the GIL) beside the piece reading.

    ``n_lines`` counts as the fast path does (line feeds, plus one for a last line
    without one); ``plain`` is False when a byte is not ASCII, a CR or a NUL (the
    general interpreter's, after decoding).
    """

    BLOCK = 1 << 20

    def __init__(self, path: str):
        self.sha256 = None
        self.n_lines = 0
        self.plain = True
        self.error = None
        self._thread = threading.Thread(target=self._scan, args=(path,), daemon=True,
                                        name="orthopost-sha256")
        self._thread.start()

    def _scan(self, path):
        h = hashlib.sha256()
        lines, last = 0, b"\n"
        try:
            with open(path, "rb") as f:
                while block := f.read(self.BLOCK):
                    h.update(block)
                    lines += block.count(b"\n")
                    if self.plain and (not block.isascii() or b"\r" in block or b"\x00" in block):
                        self.plain = False
                    last = block[-1:]
        except OSError as exc:
            self.error = exc
            return
        self.n_lines = lines + (last != b"\n")
        self.sha256 = h.hexdigest()

    def wait(self) -> "FileFacts":
        self._thread.join()
        return self


@dataclass
class _Part:
    first: int  # whole-program index of its segment 0
    tp: Toolpath
    length: np.ndarray  # (len(tp),) mm, tp.length, computed once


def fast_pieces(read, size: int, nl, gcode_options, source_name: str):
    """Yield the Toolpath of each piece of a program (:func:`line_pieces` of ``read``),
    read with the fast path, then return the last piece's diagnostics (GC022).

    Raises :class:`Refused` at the first piece the fast path leaves to the general
    interpreter (then so is the whole program).
    """
    from .gcode.fast import read_piece

    state = None
    for text, last in line_pieces(read, size, nl):
        got = read_piece(text, state, gcode_options, file=source_name, last=last, sha256="")
        if got is None:
            raise Refused(f"line {(state.line if state else 0) + 1} on")
        tp, state = got
        del text
        yield tp
    return tp.diagnostics


class Segments:
    """The segments of a program read so far, from ``base`` on, piece by piece.

    Attributes (whole-program segment indices)
    ----------
    base, top : int, segments ``[base, top)`` are held
    m : int or None, the program's segment count once the last piece is in
    cum : (top - base + 1,) int64, samples before each held segment and ``top``
        (``densify``'s counts: the streamed run's sample indices)
    path : (top - base + 1,) float64, mm, path length of the moving segments before each
    stops : (top - base + 1,) bool, :func:`~orthopost._stream_run.certain_stops`, final
        up to ``final``
    moving : (k,) int64, the held segments with samples
    """

    def __init__(self, pieces, options, source: Source | None = None, *, limits: bool = False):
        self._pieces = iter(pieces)
        self.options = options
        self.source = source
        self.diagnostics = ()
        self.base = self.top = 0
        self.m = None
        self._parts: list[_Part] = []
        self._events: list = []  # (whole-program segment, Event)
        self.cum = np.zeros(1, np.int64)
        self.path = np.zeros(1)
        self.stops = np.zeros(1, bool)
        self.stops[0] = True  # the program's start
        self.final = 0
        self.moving = np.zeros(0, np.int64)
        #: (samples, most of one move, its line, its column) so far, as floats counted by
        #: ``pipeline.sample_counts``; with ``limits``, :meth:`read` raises OverLimit
        self.count_limit = None
        self._limits = limits

    # -- reading
    def read(self) -> bool:
        """Read the next piece; False once the program has ended (nothing more to read)."""
        if self.m is not None:
            return False
        try:
            tp = next(self._pieces)
        except StopIteration as end:
            self.diagnostics = tuple(end.value or ())
            self._end()
            return True
        self._add(tp)
        if self._limits and self.over_limit():
            raise OverLimit()
        return True

    def drain(self) -> None:
        """Read the rest of the program counting its samples only (``count_limit``)."""
        for tp in self._pieces_left():
            if len(tp):
                self._limit(tp, tp.length)
        self._parts, self._events = [], []

    def _pieces_left(self):
        while True:
            try:
                yield next(self._pieces)
            except StopIteration as end:
                self.diagnostics = tuple(end.value or ())
                return

    def _add(self, tp: Toolpath) -> None:
        from .densify import _counts

        n = len(tp)
        if self.source is None:
            self.source = tp.source
        first = self.top
        self._events.extend((first + e.segment, e) for e in tp.events)
        if n == 0:
            return
        length = tp.length
        self._parts.append(_Part(first, tp, length))
        counts = _counts(tp, length, self.options.max_step, self.options.chord_tolerance)
        self._limit(tp, length, counts)
        moving = counts > 0
        # cumulative sums continued from the last value: the whole program's, bit for bit
        self.cum = np.concatenate((self.cum, np.cumsum(np.concatenate(([self.cum[-1]], counts)))[1:]))
        pb = np.cumsum(np.concatenate(([self.path[-1]], np.where(moving, length, 0.0))))
        self.path = np.concatenate((self.path, pb[1:]))
        self.stops = np.concatenate((self.stops, np.zeros(n, bool)))
        self.top += n
        prev = int(self.moving[-1]) if len(self.moving) else None
        self.moving = np.concatenate((self.moving, first + np.flatnonzero(moving)))
        self._stops_from(prev)

    def _limit(self, tp, length, counts=None) -> None:
        """Track the sample limits (``pipeline._within_sample_limit``) over the pieces
        (``counts``: densify's counts of ``tp``, already made; as ``sample_counts`` makes
        them then: floats, inf where an absurd length overflowed)."""
        from .pipeline import sample_counts

        o = self.options
        if counts is None:
            count = sample_counts(tp, length, o)
        else:
            count = counts.astype(float)
            count[(count < 0) | ~np.isfinite(length)] = np.inf
        worst = int(np.argmax(count))
        total = float(count.sum()) + (self.count_limit[0] if self.count_limit else 0.0)
        best = self.count_limit
        if best is None or count[worst] > best[1]:
            best = (total, float(count[worst]), int(tp.line[worst]), int(tp.column[worst]))
        self.count_limit = (total, *best[1:])

    def over_limit(self) -> bool:
        """The program needs more samples than a streamed run may take, or one move more
        than ``max_samples`` (GC023)."""
        if self.count_limit is None:
            return False
        total, worst = self.count_limit[:2]
        return total > self.options.max_streamed_samples or worst > self.options.max_samples

    def _stops_from(self, prev) -> None:
        """The certain stops of the junctions after the moving segment ``prev`` (None: the
        program's start), from the held segments ``[prev, top)``."""
        from ._stream_run import certain_stops

        if not len(self.moving):
            return
        lo = 0 if prev is None else prev
        tp = self.cut(lo, self.top, events=False)
        out = certain_stops(tp, self._counts(lo, self.top), length=self._lengths(lo, self.top))
        last = int(self.moving[-1])  # stops after it wait for the next moving segment
        a, b = (lo if prev is None else lo + 1), last + 1
        self.stops[a - self.base:b - self.base] = out[a - lo:b - lo]
        if prev is None:
            self.stops[0 - self.base] = True
        self.final = last

    def _end(self) -> None:
        self.m = self.top
        self.stops[-1] = True  # the program's end
        self.final = self.m

    def _counts(self, a: int, b: int) -> np.ndarray:
        return np.diff(self.cum[a - self.base:b - self.base + 1])

    # -- access
    def cum_at(self, i: int) -> int:
        return int(self.cum[i - self.base])

    def path_at(self, i: int) -> float:
        return float(self.path[i - self.base])

    def cut(self, a: int, b: int, *, events: bool = True, whole: bool = False) -> Toolpath:
        """The Toolpath of segments ``[a, b)`` (held), events re-based to ``a``; with
        ``whole`` the program's source and diagnostics (else none)."""
        parts = [(max(a, p.first) - p.first, min(b, p.first + len(p.tp)) - p.first, p.tp)
                 for p in self._parts if p.first < b and p.first + len(p.tp) > a]
        if len(parts) == 1 and parts[0][0] == 0 and parts[0][1] == len(parts[0][2]):
            arrays = {f: getattr(parts[0][2], f) for f in PIECE_FIELDS}
        elif parts:
            arrays = {f: np.concatenate([getattr(tp, f)[i:j] for i, j, tp in parts])
                      for f in PIECE_FIELDS}
        else:
            empty = Toolpath(**{f: np.zeros((0, 3) if f in ("start", "end", "center", "normal")
                                          else 0, _DTYPES[f]) for f in PIECE_FIELDS},
                             source=self.source)
            arrays = {f: getattr(empty, f) for f in PIECE_FIELDS}
        ev = ()
        if events:
            at_end = self.m is not None and b == self.m
            ev = tuple(replace(e, segment=s - a) for s, e in self._events
                       if a <= s < b or (at_end and s == b))
        return Toolpath(**arrays, source=self.source, events=ev,
                        diagnostics=self.diagnostics if whole else ())

    def _lengths(self, a: int, b: int) -> np.ndarray:
        """(b - a,) mm: ``Toolpath.length`` of the held segments ``[a, b)``."""
        parts = [p.length[max(a, p.first) - p.first:min(b, p.first + len(p.tp)) - p.first]
                 for p in self._parts if p.first < b and p.first + len(p.tp) > a]
        return parts[0] if len(parts) == 1 else np.concatenate(parts) if parts else np.zeros(0)

    def drop_before(self, i: int) -> None:
        """Forget the segments before ``i`` (no window reaches them any more)."""
        k = i - self.base
        if k <= 0:
            return
        self.base = i
        self.cum, self.path, self.stops = self.cum[k:].copy(), self.path[k:].copy(), self.stops[k:].copy()
        self.moving = self.moving[np.searchsorted(self.moving, i):]
        self._parts = [p for p in self._parts if p.first + len(p.tp) > i]
        self._events = [(s, e) for s, e in self._events if s >= i]


_DTYPES = {"kind": np.int8, "start": np.float64, "end": np.float64, "center": np.float64,
           "normal": np.float64, "sweep": np.float64, "feed": np.float64, "inverse_time": bool,
           "dwell": np.float64, "line": np.int32, "column": np.int32, "path_mode": np.int8,
           "blend_tolerance": np.float64, "tool": np.int32}
