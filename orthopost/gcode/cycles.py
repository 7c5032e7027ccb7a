"""Canned cycles G73, G74, G81-G87, G89: expansion into rapids, feeds and dwells.

The expansion follows RS-274/NGC as LinuxCNC 2.9 performs it, in the
coordinates of the selected plane: ``aa``, ``bb`` in the plane and ``cc``
along its normal (G17: X, Y, Z; G18: Z, X, Y; G19: Y, Z, X).  All lengths
here are program coordinates in program units (the interpreter scales the
emitted points to mm), so that the peck loops accumulate exactly as rs274's.

Per block (the block's words already resolved by the interpreter):

* ``il`` (initial level) is the ``cc`` where the first cycle of a run of
  cycles started; it is kept until a non-cycle motion mode is executed.
* G90: ``r`` and ``cc`` bottom are absolute; ``aa``, ``bb`` from the words or
  the current position.  G91: ``aa``, ``bb`` step by X/Y every repeat,
  ``r = R + il`` and bottom ``= r + Z``.
* ``r < bottom`` is an error.  If ``il < r`` the tool first rapids along the
  normal to ``r`` (and ``il`` becomes ``r``).  The retract level is ``r``
  (G99) or ``il`` (G98).
* Each of the ``L`` repeats positions at the retract level (the first one at
  the current level if that is above ``r``), descends to ``r``, then runs the
  cycle body; afterwards the tool is at the retract level.
"""

from __future__ import annotations

__all__ = ["CycleError", "expand_cycle", "G83_RAPID_DELTA_MM"]

#: Back-off of G73/G83 before the next peck: LinuxCNC's G83_RAPID_DELTA, 0.010 in.
G83_RAPID_DELTA_MM = 0.254


class CycleError(Exception):
    def __init__(self, message, column=None):
        super().__init__(message)
        self.message = message
        self.column = column


def expand_cycle(code, *, cur, words_abs, words_inc, incremental, retract_old_z, il,
                 r, bottom, repeats, p, q, ijk, spindle, emit,
                 rapid_delta=G83_RAPID_DELTA_MM):
    """Emit the moves of one cycle block.

    Parameters
    ----------
    code : int
        Cycle G code times ten (730, 810 ... 890).
    cur : (3,) tuple, program units
        Current position (aa, bb, cc) in plane order.
    words_abs : (aa or None, bb or None)
        Plane coordinates from the block in G90 (None: keep current).
    words_inc : (daa, dbb)
        Increments per repeat in G91 (0 when not given).
    incremental : bool
    retract_old_z : bool
        True in G98 (retract to the initial level), False in G99 (to R).
    il : float
        Initial level (the ``cc`` where this run of cycles started).
    r, bottom : float, program units
        R word and bottom (Z word, or the previous bottom) as programmed.
    repeats : int
    p : float, s (dwell of G82/G86/G89)
    q : float, program units (peck of G73/G83)
    ijk : (3,) tuple, program units
        G87: offsets along (aa, bb) and the top of the back bore (cc).
    spindle : int
        Spindle state: 3 (M3, clockwise), 4 (M4) or 5 (stopped).
    rapid_delta : float
        G73/G83 back-off in program units (0.010 in, 0.254 mm).
    emit : callable(kind, (aa, bb, cc) or dwell seconds)
        ``kind`` is ``"rapid"``, ``"feed"``, ``"dwell"``, ``"spindle_stop"``,
        ``"spindle_restart"`` (the direction it had) or ``"spindle_start"`` (arg: 3 or 4).

    Returns
    -------
    (aa, bb, cc) : final position; il : the initial level to keep.
    """
    aa, bb, cur_cc = cur
    if incremental:
        daa, dbb = words_inc
        r = r + il
        bottom = r + bottom
        if code == 870:  # K (top of the back bore) is relative to the bottom in G91
            ijk = (ijk[0], ijk[1], bottom + ijk[2])
    else:
        daa = dbb = 0.0
        aa = words_abs[0] if words_abs[0] is not None else aa
        bb = words_abs[1] if words_abs[1] is not None else bb
    if r < bottom:
        raise CycleError(f"R ({r:.4f}) is below the cycle bottom ({bottom:.4f})")
    if code in (830, 730) and q <= 0.0:
        raise CycleError("Q must be positive in a peck cycle")
    if code in (860, 870) and spindle not in (3, 4):
        raise CycleError(f"the spindle must be turning in G{code // 10}")
    if code == 840 and spindle != 3:
        raise CycleError("the spindle must turn clockwise (M3) in G84")
    if code == 740 and spindle != 4:
        raise CycleError("the spindle must turn counterclockwise (M4) in G74")
    old_cc = il
    if old_cc < r:
        emit("rapid", (cur[0], cur[1], r))
        old_cc = r
        cur_cc = r
    clear = old_cc if retract_old_z else r
    for rep in range(repeats):
        aa += daa
        bb += dbb
        if rep == 0 and cur_cc > r:
            emit("rapid", (aa, bb, cur_cc))
            emit("rapid", (aa, bb, r))
        else:
            emit("rapid", (aa, bb, clear))
            if clear > r:
                emit("rapid", (aa, bb, r))
        _body(code, aa, bb, r, clear, bottom, p, q, ijk, emit, rapid_delta)
    return (aa, bb, clear), il


def _body(code, x, y, r, clear, bottom, p, q, ijk, emit, rapid_delta):
    if code == 810:
        emit("feed", (x, y, bottom))
        emit("rapid", (x, y, clear))
    elif code == 820:
        emit("feed", (x, y, bottom))
        emit("dwell", p)
        emit("rapid", (x, y, clear))
    elif code in (730, 830):
        depth = r - q
        while depth > bottom:
            emit("feed", (x, y, depth))
            if code == 830:
                emit("rapid", (x, y, r))
            emit("rapid", (x, y, depth + rapid_delta))
            depth -= q
        emit("feed", (x, y, bottom))
        emit("rapid", (x, y, clear))
    elif code in (740, 840):  # tapping: reverse the spindle at the bottom, feed out
        fwd, rev = (3, 4) if code == 840 else (4, 3)
        emit("feed", (x, y, bottom))
        emit("spindle_stop", None)
        emit("spindle_start", rev)
        emit("dwell", p)
        emit("feed", (x, y, clear))
        emit("spindle_stop", None)
        emit("spindle_start", fwd)
    elif code == 850:
        emit("feed", (x, y, bottom))
        emit("feed", (x, y, r))
        emit("rapid", (x, y, clear))
    elif code == 860:
        emit("feed", (x, y, bottom))
        emit("dwell", p)
        emit("spindle_stop", None)
        emit("rapid", (x, y, clear))
        emit("spindle_restart", None)
    elif code == 870:
        i, j, k = ijk
        ox, oy = x + i, y + j
        emit("rapid", (ox, oy, r))
        emit("spindle_stop", None)
        emit("rapid", (ox, oy, bottom))
        emit("rapid", (x, y, bottom))
        emit("spindle_restart", None)
        emit("feed", (x, y, k))
        emit("feed", (x, y, bottom))
        emit("spindle_stop", None)
        emit("rapid", (ox, oy, bottom))
        emit("rapid", (ox, oy, clear))
        emit("rapid", (x, y, clear))
        emit("spindle_restart", None)
    elif code == 890:
        emit("feed", (x, y, bottom))
        emit("dwell", p)
        emit("feed", (x, y, clear))
    else:  # pragma: no cover - the interpreter only passes cycle codes
        raise ValueError(code)
