"""Compiled kernels of the fast path's segment stage (:mod:`.fast`).

Imported lazily by :mod:`.fast` only (orthopost/_jit.py's rules).  Each kernel
does in one pass over the segments what numpy does in several (scatter,
forward fill, gathers), writing straight into the Toolpath's arrays.
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel


@kernel
def fill_axis(seg_of, line, value, pos, k_seg, first, out, col):
    """One axis of the segments' end points in G90 with no offset: the last value given.

    Parameters
    ----------
    seg_of : (n_lines,) int32, index of each line's (first) segment; every line in
        ``line`` has one, and they increase with the line.
    line : (m,) int32, increasing 0-based lines of the axis words; ``value`` : (m,)
        float64, their numbers (program units); ``pos`` : (m,) int32, byte offsets
        of their letters.
    k_seg : (n,) float64, mm per program unit of each segment (may be a broadcast of
        one value).
    first : float, the coordinate before the first word (mm: 0 at the program's
        start, where the previous piece ended for a piece).
    out : (n,) float64 (may be a strided view), set to ``value * k_seg`` at the
        words' segments and forward-filled between them (``first`` before the
        first), mm.
    col : (n,) int32, lowered to the word's offset where it is smaller (the
        segment's column candidate).
    """
    n = out.shape[0]
    m = line.shape[0]
    j = 0
    nxt = seg_of[line[0]] if m else n
    last = first
    for i in range(n):
        if i == nxt:
            last = value[j] * k_seg[i]
            if pos[j] < col[i]:
                col[i] = pos[j]
            j += 1
            nxt = seg_of[line[j]] if j < m else n
        out[i] = last


@kernel
def columns(col, line_start, seg_line, out):
    """``out[i] = col[i] - line_start[seg_line[i]] + 1``: 1-based columns from byte offsets.

    ``col`` : (n,) int32 byte offset of each segment's word; ``line_start`` :
    (n_lines + 1,) int32; ``seg_line`` : (n,) 0-based lines; ``out`` : (n,) int32,
    may be ``col`` itself.
    """
    for i in range(col.shape[0]):
        out[i] = col[i] - line_start[seg_line[i]] + 1


@kernel
def ffill_at(at, table, query, out):
    """``out[i] = table[k]``, k the number of ``at`` entries ``<= query[i]``.

    ``at`` : (m,) strictly increasing lines of the changes; ``table`` : (m + 1,),
    the value before the first change then after each; ``query`` : (q,)
    non-decreasing lines; ``out`` : (q,) of ``table``'s dtype.  One merge of the
    two sorted arrays (a forward fill read at the query lines).
    """
    j = 0
    m = at.shape[0]
    for i in range(query.shape[0]):
        q = query[i]
        while j < m and at[j] <= q:
            j += 1
        out[i] = table[j]


@kernel
def finish(mode, dwell, seg_line, line0, feed, kind, line):
    """Segment kinds and lines; rapids and dwells get a NaN feed.

    ``mode`` : (n,) int16 motion code x 10 of each segment (0, 10, 20, 30; -1 on a
    dwell); ``dwell`` : (n,) bool; ``seg_line`` : (n,) int64, 0-based lines of
    the piece, whose first line is the program's ``line0``; ``feed`` : (n,) float64 mm/min, NaN written where nothing feeds; ``kind`` : (n,)
    int8 :class:`~orthopost.gcode.toolpath.SegmentKind` out; ``line`` : (n,) int32,
    1-based lines of the program, out.  Returns False if a feed move has no feed rate (``feed <= 0``).
    """
    ok = True
    nan = np.nan
    for i in range(mode.shape[0]):
        md = mode[i]
        if dwell[i]:
            kind[i] = 3  # DWELL
            feed[i] = nan
        elif md == 0:
            kind[i] = 0  # RAPID
            feed[i] = nan
        else:
            if not feed[i] > 0.0:
                ok = False
            kind[i] = 1 if md == 10 else 2  # LINE, ARC
        line[i] = seg_line[i] + line0 + 1
    return ok
