"""The interpreter's output: a :class:`Toolpath`, segments as structure-of-arrays.

Positions are Cartesian **machine coordinates** of the controlled point, in mm:
work offsets (G54..), G92 and tool length offsets already applied, units
converted (G20 programs are scaled to mm here, once).

Segment geometry
----------------
* ``RAPID`` / ``LINE``: straight from ``start`` to ``end``.
* ``ARC``: circular (or helical) about the axis through ``center`` along the
  unit ``normal``; ``center`` lies in the plane of ``start`` (its component along
  ``normal`` equals start's).  At parameter u in [0, 1]::

      p(u) = center + Rot(normal, u * sweep) @ (start - center) + u * h * normal,
      h = (end - start) . normal

  ``sweep`` is signed (rad, positive counter-clockwise about ``normal``), full
  turns included.
* ``DWELL``: no motion (``start == end``), ``dwell`` seconds.

Every segment keeps its source ``line`` and ``column`` (1-based), so every
sample downstream traces back to the program text.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from ..diagnostics import Diagnostic

__all__ = ["SegmentKind", "PathMode", "Source", "Event", "Toolpath", "toolpath_from_records"]


class SegmentKind(enum.IntEnum):
    RAPID = 0
    LINE = 1
    ARC = 2
    DWELL = 3


class PathMode(enum.IntEnum):
    """Path control mode (G61 / G61.1 / G64) in force for a segment."""

    EXACT_PATH = 0  # G61
    EXACT_STOP = 1  # G61.1
    BLEND = 2  # G64 [P tol] [Q tol]


@dataclass(frozen=True)
class Source:
    """The program a toolpath came from."""

    path: str  # as given by the user; "<stdin>" for a pipe
    sha256: str  # of the raw bytes
    n_lines: int
    text: str | None = None  # kept when outputs need it (attachments); may be None


@dataclass(frozen=True)
class Event:
    """A non-motion action to carry over to the joint-space program.

    ``segment`` is the index of the first segment *after* the event (``n`` if
    it comes after the last motion).  ``kind`` is one of ``"spindle"``,
    ``"coolant"``, ``"tool"``, ``"message"``, ``"comment"``, ``"stop"``;
    ``words`` is the G-code text to emit (e.g. ``"S12000 M3"``).
    """

    segment: int
    line: int
    kind: str
    words: str


def _ro(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Toolpath:
    """Interpreted program: ``n`` segments as read-only arrays.

    Attributes
    ----------
    kind : (n,) int8, :class:`SegmentKind`
    start, end : (n, 3) float64, mm, machine coordinates
    center : (n, 3) float64, mm (arcs; zeros elsewhere)
    normal : (n, 3) float64, unit (arcs; zeros elsewhere)
    sweep : (n,) float64, rad, signed (arcs; 0 elsewhere)
    feed : (n,) float64, mm/min; NaN for rapids and dwells.  G93 feeds are
        converted to mm/min of the segment's path length.
    inverse_time : (n,) bool, True where the block was programmed in G93
    dwell : (n,) float64, s (DWELL; 0 elsewhere)
    line, column : (n,) int32, 1-based source position of the block / motion word
    path_mode : (n,) int8, :class:`PathMode`
    blend_tolerance : (n,) float64, mm (G64 P; NaN = no tolerance given)
    tool : (n,) int32, tool number in the spindle (0 = none)
    events : tuple of Event
    source : Source
    diagnostics : tuple of Diagnostic, everything the interpreter found
    """

    kind: np.ndarray
    start: np.ndarray
    end: np.ndarray
    center: np.ndarray
    normal: np.ndarray
    sweep: np.ndarray
    feed: np.ndarray
    inverse_time: np.ndarray
    dwell: np.ndarray
    line: np.ndarray
    column: np.ndarray
    path_mode: np.ndarray
    blend_tolerance: np.ndarray
    tool: np.ndarray
    source: Source
    events: tuple[Event, ...] = ()
    diagnostics: tuple[Diagnostic, ...] = field(default=())

    def __post_init__(self):
        n = len(self.kind)
        for name in ("start", "end", "center", "normal"):
            a = getattr(self, name)
            if a.shape != (n, 3):
                raise ValueError(f"Toolpath.{name} must be ({n}, 3), got {a.shape}")
        for name in ("sweep", "feed", "inverse_time", "dwell", "line", "column", "path_mode",
                     "blend_tolerance", "tool"):
            a = getattr(self, name)
            if a.shape != (n,):
                raise ValueError(f"Toolpath.{name} must be ({n},), got {a.shape}")
        for name in ("kind", "start", "end", "center", "normal", "sweep", "feed", "inverse_time",
                     "dwell", "line", "column", "path_mode", "blend_tolerance", "tool"):
            _ro(getattr(self, name))

    def __len__(self) -> int:
        return len(self.kind)

    @property
    def length(self) -> np.ndarray:
        """(n,) float64, mm: path length of each segment (helical arcs included)."""
        chord = np.linalg.norm(self.end - self.start, axis=1)
        arc = self.kind == SegmentKind.ARC
        if not arc.any():
            return chord
        r = np.linalg.norm(self.start[arc] - self.center[arc], axis=1)
        h = np.einsum("ij,ij->i", self.end[arc] - self.start[arc], self.normal[arc])
        out = chord.copy()
        out[arc] = np.hypot(r * self.sweep[arc], h)
        return out

    def to_records(self):
        """Yield one JSON-ready dict per segment (the ``orthopost toolpath`` format)."""
        names = {k: k.name.lower() for k in SegmentKind}
        for i in range(len(self)):
            k = SegmentKind(int(self.kind[i]))
            if k == SegmentKind.DWELL:
                yield {"kind": "dwell", "line": int(self.line[i]), "seconds": float(self.dwell[i])}
                continue
            rec = {"kind": names[k], "line": int(self.line[i]),
                   "start": self.start[i].tolist(), "end": self.end[i].tolist()}
            if k == SegmentKind.ARC:
                rec["center"] = self.center[i].tolist()
                rec["normal"] = self.normal[i].tolist()
                rec["sweep"] = float(self.sweep[i])
            rec["feed"] = None if k == SegmentKind.RAPID else float(self.feed[i])
            yield rec


def toolpath_from_records(records: list[dict], source: Source, events=(), diagnostics=()) -> Toolpath:
    """Build a :class:`Toolpath` from per-segment dicts (the general interpreter's path).

    Each record has ``kind`` (SegmentKind), ``start``, ``end``, ``line`` and
    optionally ``column``, ``center``, ``normal``, ``sweep``, ``feed``,
    ``inverse_time``, ``dwell``, ``path_mode``, ``blend_tolerance``, ``tool``.
    """
    n = len(records)

    def col(name, default, dtype, shape=()):
        out = np.empty((n, *shape), dtype=dtype)
        for i, r in enumerate(records):
            out[i] = r.get(name, default)
        return out

    zero3 = (0.0, 0.0, 0.0)
    return Toolpath(
        kind=col("kind", 0, np.int8),
        start=col("start", zero3, np.float64, (3,)),
        end=col("end", zero3, np.float64, (3,)),
        center=col("center", zero3, np.float64, (3,)),
        normal=col("normal", zero3, np.float64, (3,)),
        sweep=col("sweep", 0.0, np.float64),
        feed=col("feed", np.nan, np.float64),
        inverse_time=col("inverse_time", False, bool),
        dwell=col("dwell", 0.0, np.float64),
        line=col("line", 0, np.int32),
        column=col("column", 1, np.int32),
        path_mode=col("path_mode", PathMode.EXACT_PATH, np.int8),
        blend_tolerance=col("blend_tolerance", np.nan, np.float64),
        tool=col("tool", 0, np.int32),
        source=source,
        events=tuple(events),
        diagnostics=tuple(diagnostics),
    )
