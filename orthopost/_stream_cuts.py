"""Where a streamed run cuts a program, and how far each chunk's planning window reaches
(docs/architecture.md "Chunks").

Every figure here is decided from the segments read so far (:class:`~orthopost._stream_read.Segments`)
and is the one the whole program would give: :func:`next_edge` puts a cut at the first
junction where the samples before it reach the next multiple of ``chunk_samples``;
:func:`window_of` extends a chunk to certain exact stops (:func:`certain_stops`) or a
braking distance (:func:`braking_length`) on both sides.  Each returns None while what
it needs lies beyond the segments read.
"""

from __future__ import annotations

import numpy as np

from .gcode.toolpath import SegmentKind, Toolpath

__all__ = ["certain_stops", "braking_length", "next_edge", "window_of", "start_of_window",
           "STOP_MARGIN", "BRAKING_SAFETY"]

#: whole moves kept on the far side of an exact stop that bounds a planning window
STOP_MARGIN = 2

#: the braking overlap is this many times the distance from the highest speed to rest
#: at the reference deceleration (see :func:`braking_length`)
BRAKING_SAFETY = 4.0


def _end_tangents(tp: Toolpath, moving: np.ndarray, length: np.ndarray | None = None):
    """Unit tangents (m, 3) at the start and end of every segment (zeros where not moving);
    ``length`` (m,) mm is ``tp.length`` when the caller has it."""
    from .densify import spiral_arc_points

    length = tp.length if length is None else length
    safe = np.where(length > 0, length, 1.0)[:, None]
    t_in = np.where(moving[:, None], (tp.end - tp.start) / safe, 0.0)
    t_out = t_in.copy()
    arc = np.flatnonzero(moving & (tp.kind == SegmentKind.ARC))
    if arc.size:
        args = (tp.start[arc], tp.end[arc], tp.center[arc], tp.normal[arc], tp.sweep[arc])
        for u0, out in ((0.0, t_in), (1.0, t_out)):
            _, dp, _ = spiral_arc_points(*args, np.full(arc.size, u0))
            out[arc] = dp / safe[arc]
    return t_in, t_out


def certain_stops(tp: Toolpath, counts: np.ndarray, length: np.ndarray | None = None) -> np.ndarray:
    """(m+1,) bool: the junction before segment ``i`` is an exact stop (``x = 0``) under
    every time law with corners (docs/time-law.md §3), ``i = m`` the program's end.

    A stop here is one of: the program's start and end; a dwell before the segment;
    the arriving move in G61.1; the arriving move in G61 with a deflection above
    ``CORNER_ANGLE``; a reversal.  Only junctions between moves with samples count (a
    zero-length move or a dwell is no junction of its own).  The time law may stop at
    more places (a blend radius of 0); these are the ones it never passes at speed.
    ``length`` (m,) mm: ``tp.length``, when the caller has it already.
    """
    from . import tolerances
    from .gcode.toolpath import PathMode

    m = len(tp)
    out = np.zeros(m + 1, dtype=bool)
    out[0] = out[m] = True
    moving = counts > 0
    mv = np.flatnonzero(moving)
    if mv.size < 2:
        return out
    t_in, t_out = _end_tangents(tp, moving, length)
    prev, nxt = mv[:-1], mv[1:]
    cosphi = np.clip(np.einsum("ij,ij->i", t_out[prev], t_in[nxt]), -1.0, 1.0)
    phi = np.arccos(cosphi)
    mode = tp.path_mode[prev]
    dwell_between = np.zeros(mv.size - 1, dtype=bool)
    dw = np.flatnonzero((tp.kind == SegmentKind.DWELL) & (tp.dwell > 0))
    if dw.size:  # a dwell between two moves: the move after it starts from rest
        after = np.searchsorted(mv, dw)  # index into mv of the first move after the dwell
        ok = (after > 0) & (after < mv.size)
        dwell_between[after[ok] - 1] = True
    stop = (dwell_between | (mode == PathMode.EXACT_STOP)
            | ((mode == PathMode.EXACT_PATH) & (phi > tolerances.CORNER_ANGLE))
            | (phi >= np.pi * (1 - 1e-12)))
    # the stop sample is where the arriving move ends; every segment from the one after
    # it up to the leaving move starts there
    hit = np.flatnonzero(stop)
    mark = np.zeros(m + 2, dtype=np.int64)  # +1 at each range's start, -1 past its end
    np.add.at(mark, prev[hit] + 1, 1)
    np.add.at(mark, nxt[hit] + 1, -1)
    out[:m + 1] |= np.cumsum(mark)[:m + 1] > 0
    return out


def braking_length(machine, mode: str) -> float:
    """mm of path after which the rest at a window's end cannot reach the kept part.

    The highest tool speed any law plans is ``v_top = max(rapid_feed, max_feed) / 60``.
    Slowing down from it at a deceleration of at least ``a_ref`` takes
    ``v_top² / (2 a_ref)`` of path.  ``a_ref`` is the tool's deceleration when one
    actuator at its acceleration limit holds it with ``|rho'(s)| <= 1 / psi_min`` (the
    prescribed workspace), or the Cartesian acceleration for the programmed law; the
    overlap is :data:`BRAKING_SAFETY` times that distance (the centripetal terms
    ``rho''(s) s_dot²`` eat into the deceleration on curved stretches).
    """
    mo = machine.motion
    v_top = max(mo.rapid_feed, mo.max_feed) / 60.0
    if mode == "programmed":
        a_ref = mo.cartesian_acceleration
    else:
        a_ref = float(np.min(machine.acceleration_max)) * float(machine.limits.psi_min)
    return BRAKING_SAFETY * v_top * v_top / (2.0 * a_ref)



def next_edge(segs, a: int, target: int) -> int | None:
    """The end of the chunk that starts at segment ``a``, or None until it is known.

    The cut goes before the first segment ``j > a`` whose samples before it (``cum[j]``)
    reach ``g``, the first multiple of ``target`` above ``cum[a]``; the last chunk ends
    at the program's end ``m`` (when ``g`` is not below the program's samples).  A
    segment of more than ``target`` samples makes one chunk of its own.  Cuts depend
    only on what comes before them, so reading in pieces finds the same ones.
    """
    ca = segs.cum_at(a)
    g = (ca // max(int(target), 1) + 1) * max(int(target), 1)
    top_cum = int(segs.cum[-1])
    if segs.m is None and top_cum <= g:
        return None  # the cut lies beyond the segments read (or this is the last chunk)
    if segs.m is not None and g >= top_cum:
        return segs.m
    return segs.base + int(np.searchsorted(segs.cum, g, side="left"))


def start_of_window(segs, a: int, overlap: float) -> int:
    """First segment of the planning window of a chunk starting at ``a``: ``STOP_MARGIN``
    moves before the last certain stop at or before ``a``, or ``overlap`` mm of path
    before ``a``, whichever is later (never before the held segments: a window of an
    earlier chunk starts no later, and the held ones begin at it)."""
    base = segs.base
    stops = np.flatnonzero(segs.stops[:a - base + 1])
    wa_stop = -1
    if len(stops):
        k = int(np.searchsorted(segs.moving, base + int(stops[-1]))) - STOP_MARGIN
        if k >= 0:
            wa_stop = int(segs.moving[k])
        elif base == 0:
            wa_stop = 0
    wa_brake = base + int(np.searchsorted(segs.path, segs.path_at(a) - overlap, side="right")) - 1
    wa = max(wa_stop, wa_brake, 0)
    if wa < base:
        raise AssertionError(f"window start {wa} before the held segments ({base})")
    return min(wa, a)


def window_of(segs, a: int, b: int, overlap: float) -> tuple[int, int] | None:
    """(wa, wb): the segments the chunk ``[a, b)`` is planned on, or None until known.

    Forwards the window reaches ``STOP_MARGIN`` moves past the first certain stop at or
    after ``b``, or ``overlap`` mm of path past ``b``, whichever comes first.  A bound
    that lies beyond the segments read is larger than any bound found among them (the
    stops after the last moving segment read wait for the next one), so the first one
    found is the whole program's.
    """
    base, top, m = segs.base, segs.top, segs.m
    found = []
    stops = np.flatnonzero(segs.stops[b - base:segs.final - base + 1])
    if len(stops):
        k = int(np.searchsorted(segs.moving, b + int(stops[0]))) + STOP_MARGIN
        if k < len(segs.moving):
            found.append(int(segs.moving[k]) + 1)
        elif m is not None:
            found.append(m)
    j = base + int(np.searchsorted(segs.path, segs.path_at(b) + overlap, side="left"))
    if j <= top:
        found.append(j)
    if m is not None:
        found.append(m)
    if not found:
        return None
    return start_of_window(segs, a, overlap), max(min(found), b)
