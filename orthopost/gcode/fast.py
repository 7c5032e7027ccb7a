"""The vectorized fast path: typical CAM output to a :class:`Toolpath`, no per-line loop.

:func:`try_fast` reads a program without a per-line Python loop (tokenizing
in :mod:`._fast_lex` by a compiled kernel, then compiled passes of
:mod:`._seg_kernels`: segment numbering, modal state read at the segments by
forward fills, absolute positions, arc centres and sweeps; incremental
positions as cumulative sums; large arrays in plain pages, :mod:`._pages`)
and returns the
same :class:`Toolpath` the general interpreter (:mod:`.interpreter`) builds -
same arrays, dtypes and events, values equal to the last bit or within 1e-12 mm -
or ``None`` when the program is outside its subset, so that the general
interpreter reads it with full diagnostics.

The subset (everything else returns ``None``):

* words G, M, X, Y, Z, I, J, K, R, F, S, N, H, P, Q, T; ``( )`` and ``;``
  comments (not ``(MSG,``), ``%`` tape markers, blanks between (not inside)
  words, any case;
* G0 G1 G2 G3 G80, G4 P (dwell segments), G17 G18 G19, G20 G21, G90 G91,
  G90.1 G91.1, G94, G40, G43 H / G43 (H: the tool in the spindle) / G49
  (tool length offsets from the tool table, along ``tool_direction``),
  G54..G59.3 (all zero: nothing in the subset sets them), G61 G61.1 G64 [P
  [Q]], G97, G98 G99, G28 (intermediate point, then machine 0 on the axes it
  names, or all: nothing in the subset stores a position), G53 with G0/G1;
* T and M6 (tool per segment, tool events), M0 M1 M2 M30 M60 (stop events;
  M2/M30 end the program), M3 M4 M5 with S (spindle events), M7 M8 M9
  (coolant events), M48 M49;
* IJK arcs (incremental or G90.1 absolute) and R arcs, full circles, helices,
  P turns; I, J, K, R only on arc blocks, P on an arc, a G4 or a G64 (one of
  them), Q only with G64, H only with G43;
* positions go through program coordinates exactly as the general
  interpreter's do (``(m - o) + o`` under a tool length offset ``o``);
  incremental moves under a non-zero offset are done one by one, up to
  :data:`_SEQUENTIAL_LIMIT` of them;
* a tool table option, if it reads without a diagnostic;
* no diagnostic but the warning for a program without M2/M30 or closing
  ``%`` (GC022, reproduced): any other error or warning the general
  interpreter would report (a feed move without F, an arc whose radii differ,
  two words of one modal group, a repeated letter, words after the program
  end, no motion...) makes :func:`try_fast` return ``None``.  Decisions that sit within rounding
  of a tolerance (arc radius checks, R arcs near a half circle) also return
  ``None``, because numpy's and ``math``'s ``hypot`` may differ by one ulp.

:func:`read_piece` reads a program in pieces of whole lines with the same code,
from a :class:`PieceState` (modal state and position) to the next; the pieces'
arrays concatenate to the whole read's (a building block for streaming; not
used by the pipeline yet).

The general interpreter is the reference: every rule here mirrors a line of
:mod:`.motion` (``execute``, ``_motion``, ``_arc``, ``_arc_r``), and
``tests/gcode/test_fast*.py`` check both give identical toolpaths.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..diagnostics import make
from . import _pages
from ._fast_lex import LETTER_ORDER, Bail, tokenize
from .motion import (ARC_RADIUS_TOLERANCE, ARC_SPIRAL_ABS_TOLERANCE, ARC_SPIRAL_REL_TOLERANCE,
                     PLANE_AXES)
from .toolpath import Event, PathMode, SegmentKind, Source, Toolpath

__all__ = ["try_fast", "explain", "read_piece", "PieceState", "FAST_G", "FAST_M"]

# (the kinds _seg_kernels.finish writes)
assert (SegmentKind.RAPID, SegmentKind.LINE, SegmentKind.ARC, SegmentKind.DWELL) == (0, 1, 2, 3)

# letter codes (index into per-letter tables)
_G, _M, _X, _Y, _Z, _I, _J, _K, _R, _F, _S, _N = range(12)
assert LETTER_ORDER.startswith("GMXYZIJKRFSN")
_H, _P, _Q, _T = (LETTER_ORDER.index(c) for c in "HPQT")
#: letter codes of the fast path (every other letter is the general interpreter's)
_FAST_LETTERS = np.zeros(len(LETTER_ORDER), bool)
_FAST_LETTERS[[*range(12), _H, _P, _Q, _T]] = True
#: letters whose words the tokenizer stores: N needs only its flags and counts
_STORED = _FAST_LETTERS.copy()
_STORED[_N] = False

#: G codes of the fast path (code x 10) -> modal group, as in :mod:`.modal`.
FAST_G = {40: 0, 280: 0, 530: 0, 0: 1, 10: 1, 20: 1, 30: 1, 800: 1, 170: 2, 180: 2, 190: 2, 900: 3, 910: 3,
          901: 4, 911: 4, 940: 5, 200: 6, 210: 6, 400: 7, 430: 8, 490: 8, 980: 10, 990: 10,
          540: 12, 550: 12, 560: 12, 570: 12, 580: 12, 590: 12, 591: 12, 592: 12, 593: 12,
          610: 13, 611: 13, 640: 13, 970: 14}
#: M codes of the fast path -> modal group.
FAST_M = {0: 4, 1: 4, 2: 4, 30: 4, 60: 4, 6: 6, 3: 7, 4: 7, 5: 7, 7: 8, 8: 8, 9: 8, 48: 9, 49: 9}

_G_GROUP = np.full(1000, -1, np.int16)
for _k, _v in FAST_G.items():
    _G_GROUP[_k] = _v
_M_GROUP = np.full(100, -1, np.int16)
for _k, _v in FAST_M.items():
    _M_GROUP[_k] = _v

#: letters that may appear once per block (GC003 otherwise)
_ONCE = (_X, _Y, _Z, _I, _J, _K, _R, _F, _S, _H, _P, _Q, _T)

_ACTIVE_COMMENTS = ("msg,", "debug,", "print,", "log,", "logopen,", "logappend,", "logclose",
                    "probeopen", "probeclose")
#: Margin (relative) around a tolerance within which the fast path leaves the
#: decision to the general interpreter (numpy and math may differ by an ulp).
_MARGIN = 1e-9


def _need(cond, why: str):
    if not cond:
        raise Bail(why)


def try_fast(text: str, file: str = "<input>", options=None, *, sha256: str | None = None):
    """Interpret ``text`` with the vectorized fast path, or return ``None``.

    Parameters
    ----------
    text : str or bytes
        Program text, LF line ends (as :func:`~orthopost.gcode.interpret` takes it),
        or the file's bytes when they are ASCII (:func:`~orthopost.gcode.read_program`
        passes them, so that a program the fast path reads is never decoded).
    file : str
        Name for the Toolpath's :class:`Source`.
    options : GcodeOptions or None
    sha256 : str or None
        Hash of the raw file bytes when known (else of ``text`` encoded UTF-8).

    Returns
    -------
    Toolpath or None
        ``None`` when the program (or an option) is outside the subset; the
        caller then runs the general interpreter.
    """
    try:
        return _run(text, file, options, sha256)
    except Bail:
        return None
    except Exception:  # a bug here must not cost the user the general interpreter's answer
        if STRICT:
            raise
        return None


#: Re-raise unexpected errors of the fast path instead of falling back (the tests set it).
STRICT = False


def explain(text: str, options=None) -> str | None:
    """Why :func:`try_fast` leaves ``text`` to the general interpreter (None: it does not)."""
    try:
        _run(text, "<input>", options, None)
    except Bail as exc:
        return exc.args[0]
    return None


@dataclass(frozen=True)
class PieceState:
    """What the fast path carries from one piece of a program to the next.

    The defaults are a program's start.  Units: mm, mm/min, machine coordinates.

    Attributes
    ----------
    line : int, lines before the piece (its first line's 0-based index)
    segments : int, segments before the piece
    position : (3,) machine position where the last segment ended, mm
    motion : int, motion mode, G code x 10 (800: none, as after G80)
    units : float, mm per program unit (25.4 after G20)
    incremental, ijk_absolute : bool, G91 and G90.1 in force
    plane : int, G17/G18/G19 x 10
    feed : float, feed rate, mm/min (0: none given yet)
    path_mode : int, :class:`PathMode`; ``blend`` : float, its G64 P tolerance,
        mm (NaN: none)
    selected_tool, tool : int, the tool selected by T and the one in the spindle
    tool_offset : (3,) tool length offset in force, mm
    speed : float, the last S word (spindle events name it)
    started, opened, ended : bool, a line with words was read; an opening
        ``%`` was read; the program ended (M2, M30, closing ``%``): words after
        it send the program to the general interpreter
    last_line, last_text : the last line with words (0-based) and its text,
        for the warning of a program that never ends (GC022)
    """

    line: int = 0
    segments: int = 0
    position: tuple = (0.0, 0.0, 0.0)
    motion: int = 800
    units: float = 1.0
    incremental: bool = False
    ijk_absolute: bool = False
    plane: int = 170
    feed: float = 0.0
    path_mode: int = int(PathMode.EXACT_PATH)
    blend: float = math.nan
    selected_tool: int = 0
    tool: int = 0
    tool_offset: tuple = (0.0, 0.0, 0.0)
    speed: float = 0.0
    started: bool = False
    opened: bool = False
    ended: bool = False
    last_line: int = -1
    last_text: str | None = None


def read_piece(text, state: PieceState | None = None, options=None, *, file: str = "<input>",
               last: bool = False, sha256: str | None = None):
    """Read one piece of a program (whole lines) with the fast path, or return ``None``.

    A program cut at line feeds into pieces, each read with the state the
    previous one returned (the first with ``state=None``: the program's start)
    and the final one with ``last=True``, gives the pieces of the Toolpath
    :func:`try_fast` builds for the whole program: their arrays concatenate to
    the whole one's, bit for bit (the lines numbered in the program; each
    piece's event ``segment`` indices and columns are its own), and the last
    piece carries the whole program's diagnostics (GC022).  ``None`` when the
    piece is outside the fast path's subset (then so is the whole program).

    Parameters
    ----------
    text : str or bytes, whole lines of the program: non-empty and ending with a
        line feed unless ``last``
    state : PieceState or None, what the previous piece returned
    options : GcodeOptions or None
    last : bool, the piece ends the program
    sha256 : hash for the piece's Source (None: of the piece's text)

    Returns
    -------
    (Toolpath, PieceState) or None
        The piece's segments (``source.n_lines`` its own lines) and the state
        after it.
    """
    st = state if state is not None else PieceState()
    try:
        nl = "\n" if isinstance(text, str) else b"\n"
        _need(len(text) > 0 and (last or text.endswith(nl)), 'a piece of partial lines')
        return _run(text, file, options, sha256, st, last)
    except Bail:
        return None
    except Exception:
        if STRICT:
            raise
        return None


def _run(text, file, options, sha256, st=None, last=True):
    from .options import GcodeOptions
    opts = options if options is not None else GcodeOptions()
    # (non-ASCII text, carriage returns and NUL bytes: the tokenizer refuses them)
    # a line over the limit is the general interpreter's GC010: the tokenizer refuses it
    # (Bail) while cutting the text into chunks and in each chunk, before any large array
    tools = {}
    if opts.tool_table:  # a table with a problem is the general interpreter's (it reports it)
        from .tooltable import read_tool_table
        tools, tdiags = read_tool_table(opts.tool_table, opts.tool_table_units)
        _need(not tdiags, "a tool table error")
    return _build(text, file, opts, sha256,
                  tokenize(text, opts.max_line_length, _STORED, detail=False), tools, st, last)


# -- helpers ------------------------------------------------------------------

def _ffill(n: int, at: np.ndarray, values: np.ndarray, initial, dtype=None):
    """(n,) array: ``values[j]`` from index ``at[j]`` on (``at`` increasing), else ``initial``."""
    table = np.empty(len(at) + 1, dtype=dtype if dtype is not None else values.dtype)
    table[0] = initial
    table[1:] = values
    if len(at) > n // 8:  # many short runs: an index forward fill beats np.repeat
        idx = np.zeros(n, np.int32)
        idx[at] = np.arange(1, len(at) + 1, dtype=np.int32)
        np.maximum.accumulate(idx, out=idx)
        return table[idx]
    bounds = np.empty(len(at) + 2, np.int64)
    bounds[0] = 0
    bounds[1:-1] = at
    bounds[-1] = n
    return np.repeat(table, np.diff(bounds))


def _ffill_at(at, values, initial, query, dtype=None):
    """(q,) array: for each of the sorted ``query`` lines, the last ``values[j]`` with
    ``at[j] <= query`` (``at`` strictly increasing), else ``initial``.

    ``_ffill(n, at, values, initial)[query]`` without the (n,) temporary: one
    compiled merge of the two sorted arrays.
    """
    from . import _seg_kernels as K
    table = np.empty(len(at) + 1, dtype=dtype if dtype is not None else values.dtype)
    table[0] = initial
    table[1:] = values
    out = _pages.empty(len(query), table.dtype)
    K.ffill_at(at, table, query, out)
    return out


def _at_lines(sel_lines: np.ndarray, query: np.ndarray):
    """For sorted unique ``sel_lines`` and sorted ``query``: (index, present) per query."""
    k = np.searchsorted(sel_lines, query)
    k = np.minimum(k, max(len(sel_lines) - 1, 0))
    present = sel_lines[k] == query if len(sel_lines) else np.zeros(len(query), bool)
    return k, present


class _Letter:
    """The words of one letter: ``line`` (sorted, unique), ``value``, ``pos``, ``signed``.

    Each array is gathered from the word arrays when first used.
    """

    def __init__(self, w, sel):
        self._w = w
        self._sel = sel

    @cached_property
    def line(self):
        return self._w.line[self._sel]

    @cached_property
    def value(self):
        return self._w.value[self._sel]

    @cached_property
    def pos(self):
        return self._w.pos[self._sel]

    @cached_property
    def signed(self):
        return self._w.signed[self._sel]


def _words(w, n_lines):
    """Word checks; returns (L, (lines with words, first, last), code arrays).

    ``L[c]`` is the :class:`_Letter` of letter code ``c``; the code arrays are
    (G code x 10, its modal group, M code, its modal group), one per G / M word.
    """
    _need(not w.counts[~_FAST_LETTERS].any(),
          'a word letter outside G M X Y Z I J K R F S N H P Q T')
    wl = w.word_line_range
    L = []
    for g in w.groups:  # the tokenizer grouped the words by letter: its arrays, as cached
        let = _Letter(None, None)
        let.__dict__.update(line=g.line, value=g.value, pos=g.pos, signed=g.signed)
        L.append(let)
    w.groups = None  # the L[c] hold them now (freed letter by letter later: peak memory)
    for c in _ONCE:  # a letter that may appear once per block
        _need(not w.twice[c], 'a letter twice in a block')
    _need(not w.signed_any[_N], 'a signed N word')
    # N must be the first word of its line (the lexer reads it so): counted by the tokenizer
    _need(w.first_count[_N] == w.counts[_N], 'an N word that is not the first word')

    # -- G words: codes, groups, one per group and block
    gv = L[_G].value * 10.0
    g10 = np.round(gv)
    _need((np.abs(gv - g10) <= 1e-6).all() and (g10 >= 0).all() and (g10 < 1000).all(),
          'a G word that is not a G code')
    g10 = g10.astype(np.int64)
    ggrp = _G_GROUP[g10]
    _need((ggrp >= 0).all(), 'a G code outside the subset')
    gkey = L[_G].line.astype(np.int64) * 16 + ggrp
    _need(len(gkey) < 2 or (np.diff(np.sort(gkey)) != 0).all(),
          'two G codes of one modal group in a block')
    mv = L[_M].value
    m_int = np.round(mv)
    _need((np.abs(mv - m_int) <= 1e-4).all() and (m_int >= 0).all() and (m_int < 100).all(),
          'an M word that is not an M code')
    m_int = m_int.astype(np.int64)
    mgrp = _M_GROUP[m_int]
    _need((mgrp >= 0).all(), 'an M code outside the subset')
    mkey = L[_M].line.astype(np.int64) * 16 + mgrp
    _need(len(mkey) < 2 or (np.diff(np.sort(mkey)) != 0).all(),
          'two M codes of one modal group in a block')
    _need(not (L[_F].value < 0).any() and not (L[_S].value < 0).any(), 'a negative F or S')
    for c in (_T, _H):  # integer letters (the general rounds within 1e-4: left to it)
        v = L[c].value
        _need(((v >= 0) & (v == np.round(v)) & (v < 2**31)).all(),
              'a T or H word that is not a whole number >= 0')
    _need(not (L[_P].value < 0).any(), 'a negative P word')
    for c in w.comments:  # active comments are the general interpreter's
        if c[2].strip()[:9].lower().startswith(_ACTIVE_COMMENTS):
            raise Bail("an active comment (MSG, DEBUG, PRINT, LOG...)")
    return L, wl, (g10, ggrp, m_int, mgrp)


def _program_end(text, file, w, L, m_int, word_lines, n_lines, st, last):
    """The program's end: (diagnostics, the end-of-program fields of the next state).

    The program ends at the first M2/M30 or at a '%' after the first line with
    words (the opening '%' excepted); words after it are the general's GC012.
    ``st`` : the :class:`PieceState` before the text (the program's start for a
    whole program); ``last`` : the text ends the program, so that a program
    that never ended gets the general's GC022 (no M2, M30 or closing %) and one
    without words is refused.  ``word_lines`` : (count, first, last) of the
    lines with words (:attr:`Words.word_line_range`).
    """
    n_wl, first_wl, last_wl = word_lines
    first_content = first_wl if n_wl else n_lines
    pct = np.sort(w.percent_lines)
    opened = st.opened
    end_line = -1 if st.ended else n_lines
    if len(pct) and not st.ended:
        if not st.started and not st.opened and pct[0] < first_content:
            opened = True  # the opening '%'
            if len(pct) > 1:
                end_line = int(pct[1])
        else:
            end_line = int(pct[0])
    stops = L[_M].line[(m_int == 2) | (m_int == 30)]
    if len(stops):
        end_line = min(end_line, int(stops[0]))
    _need(not n_wl or last_wl <= end_line, 'words after the program end')
    fields = dict(started=st.started or n_wl > 0, opened=opened,
                  ended=end_line < n_lines, last_line=st.last_line, last_text=st.last_text)
    if n_wl:
        k = last_wl
        fields.update(last_line=st.line + k, last_text=_line_text(text, w, k))
    if not last:
        return (), fields
    _need(fields["started"], 'no motion')
    if fields["ended"]:
        return (), fields
    # ran off the end: the general interpreter's warning, as worded
    return (make("GC022", "program ends without M2, M30 or a closing %", file=file,
                 line=fields["last_line"] + 1, text=fields["last_text"]),), fields


def _build(text, file, opts, sha256, w, tools, st=None, last=True):
    """The Toolpath of ``text`` (tokenized as ``w``), or (Toolpath, next state) for a piece.

    ``st`` : None for a whole program, else the :class:`PieceState` in force
    before the piece (its lines then number from ``st.line``; segments and
    events count from the piece's first segment); ``last`` : the piece ends the
    program.
    """
    from . import _seg_kernels as K

    piece = st is not None
    st = st if piece else PieceState()
    n_lines = len(w.line_start) - 1  # lines of the text with its final line feed
    L, wl, (g10, ggrp, m_int, mgrp) = _words(w, n_lines)
    # the general lexer wants a digit right after N ("N.5" is an error; signs are refused)
    _need(not w.point_first[_N], "an N word not followed by a digit")
    diagnostics, end_state = _program_end(text, file, w, L, m_int, wl, n_lines, st, last)

    def group_words(g):
        sel = ggrp == g
        return L[_G].line[sel], g10[sel], L[_G].pos[sel]

    # -- modal state per line (values after the line's own words)
    u_at, gc, _ = group_words(6)
    u_k = np.where(gc == 200, 25.4, 1.0)  # mm per program unit from each G20/G21 line on

    def units(query):  # (a read-only broadcast of one value where the units never change)
        if (u_k == st.units).all():
            return np.broadcast_to(np.float64(st.units), (len(query),))
        return _ffill_at(u_at, u_k, st.units, query, np.float64)

    # -- segments: lines with a motion G word, or with axis words (modal motion), G4
    # dwells (step 8, before the motion: a line with both is left to the general) and
    # G28 (two rapids: to the point its axis words give, then home; the axis words are
    # G28's, not the motion mode's).  ``seg_line`` is the line of each segment.
    ml, mc, mpos = group_words(1)
    gl0, gc0, gp0 = group_words(0)  # G4, G28, G53: one per block (group 0)
    dl, dpos = gl0[gc0 == 40], gp0[gc0 == 40]
    hl, hpos = gl0[gc0 == 280], gp0[gc0 == 280]
    l53 = gl0[gc0 == 530]
    home_line = np.zeros(n_lines, bool)
    home_line[hl] = True
    if len(hl):
        _need(not home_line[ml].any(), 'a G28 with a motion code in its block')
    has_axis_line = np.zeros(n_lines, bool)
    for c in (_X, _Y, _Z):
        has_axis_line[L[c].line] = True
    g80 = mc == 800
    if g80.any():
        _need(not has_axis_line[ml[g80]].any(), 'axis words with G80')
    is_seg = has_axis_line & ~home_line
    is_seg[ml[~g80]] = True
    if len(dl):
        _need(not is_seg[dl].any(), 'a G4 dwell and a move in one block')
        is_seg[dl] = True
    if len(l53):
        _need(is_seg[l53].all(), 'a G53 without a move')
    is_seg[hl] = True
    n = int(np.count_nonzero(is_seg)) + len(hl)  # a G28 line has two segments
    _need(n > 0 or (piece and (not last or st.segments > 0)), 'no motion')
    seg_of = _pages.empty(n_lines, np.int32)  # line -> its (first) segment, -1: none
    seg_line = _pages.empty(n, np.int32)  # segment -> its line
    K.index_segments(is_seg, home_line, seg_of, seg_line)
    del is_seg
    mode = _ffill_at(ml, mc, st.motion, seg_line, np.int16)
    dwell_seg = np.zeros(n, bool)
    dwell_seg[seg_of[dl]] = True
    mode[dwell_seg] = -1
    home_seg = np.zeros(n, bool)  # the second (home) rapid of each G28
    home_seg[seg_of[hl] + 1] = True
    mode[seg_of[hl]] = 0
    mode[home_seg] = 0
    _need((mode != 800).all(), 'axis words without a motion mode')
    k_seg = units(seg_line)
    # -- words that need a code using them (the general's GC001), P and Q values
    arc = np.flatnonzero((mode == 20) | (mode == 30))
    arc_line = np.zeros(n_lines, bool)
    arc_line[seg_line[arc]] = True
    for c in (_I, _J, _K, _R):  # centre words need an arc (the general's GC001, as rs274)
        _need(arc_line[L[c].line].all(), 'an I, J, K or R word on a block that is no arc')
    pl_, pc_, _ = group_words(13)
    if len(L[_P].line) or len(L[_Q].line):
        g64_line = np.zeros(n_lines, bool)
        g64_line[pl_[pc_ == 640]] = True
        dwell_line = np.zeros(n_lines, bool)
        dwell_line[dl] = True
        p_users = arc_line.astype(np.int8) + dwell_line + g64_line
        _need((p_users[L[_P].line] == 1).all(), 'a P word with no code, or two codes, using it')
        _need(g64_line[L[_Q].line].all(), 'a Q word without G64')
    del arc_line
    if len(dl):
        k, present = _at_lines(L[_P].line, dl)
        _need(present.all(), 'a G4 without a P word')
        dwell_p = L[_P].value[k]
    tool_seg, tool_words, g43_h, tool_end = _tools(L, m_int, group_words(8), tools, seg_line, st)

    # -- tool length offsets (G43 H / G43 / G49), per segment, mm
    tlo, offset_end = _tool_offsets(group_words(8), g43_h, tools, opts.tool_direction, seg_line,
                                    st.tool_offset)

    # -- targets and columns
    gl, gc, _ = group_words(3)
    incr = _ffill_at(gl, gc == 910, st.incremental, seg_line, bool)
    incr_end = bool(gc[-1] == 910) if len(gc) else st.incremental
    g53_seg = np.zeros(n, bool)
    if len(l53):  # G53: machine coordinates, G0 or G1, not in G91 (the general's GC013/19)
        g53_seg[seg_of[l53]] = True
        _need(np.isin(mode[g53_seg], (0, 10)).all() and not incr[g53_seg].any(),
              'a G53 without G0/G1 or in G91')
    home_axes = None
    if len(hl):  # the axes each G28 homes: those its block names, else all three
        home_axes = np.stack([np.isin(hl, L[c].line) for c in (_X, _Y, _Z)], axis=1)
        home_axes[~home_axes.any(axis=1)] = True
    points, column, p_end = _targets(w, L, seg_line, seg_of, k_seg, incr, ml, mc, mpos, tlo,
                                  dwell_seg, arc, g53_seg, home_seg, home_axes, st.position)
    start, end = points[:-1], points[1:]  # (one buffer: each segment starts where the last ended)
    if len(dl):
        column[seg_of[dl]] = (dpos - w.line_start[dl] + 1).astype(np.int32)
    if len(hl):
        hcol = (hpos - w.line_start[hl] + 1).astype(np.int32)
        column[seg_of[hl]] = hcol
        column[seg_of[hl] + 1] = hcol

    # -- feed (G94 mm/min: F x the units in force before the block's G20/G21)
    fl = L[_F].line
    k_before = units(fl - 1)  # (line -1: before the program, 1.0)
    f_mm = L[_F].value * k_before
    feed = _ffill_at(fl, f_mm, st.feed, seg_line, np.float64)
    feed_end = float(f_mm[-1]) if len(f_mm) else st.feed
    kind = np.empty(n, np.int8)
    line = np.empty(n, np.int32)
    _need(K.finish(mode, dwell_seg, seg_line, st.line, feed, kind, line),
          'a feed move with no feed rate')
    center = _pages.zeros((n, 3))
    normal = _pages.zeros((n, 3))
    sweep = _pages.zeros(n)
    pl_at, pl_c, _ = group_words(2)
    ijk_at, ijk_c, _ = group_words(4)
    if len(arc):
        plane = _ffill_at(pl_at, pl_c, st.plane, seg_line[arc], np.int64)
        ijk_abs = _ffill_at(ijk_at, ijk_c == 901, st.ijk_absolute, seg_line[arc], bool)
        k, present = _at_lines(L[_P].line, seg_line[arc])
        turns = np.where(present, L[_P].value[k] if len(L[_P].line) else 1.0, 1.0)
        _need(((turns >= 1) & (turns == np.floor(turns))).all(),
              'an arc P word that is not a whole number of turns')
        if tlo is None:
            p_start, o_arc = start[arc], None
        else:
            o_arc = tlo[arc]
            p_start = start[arc] - o_arc  # program_position: machine - offset
        _arcs(arc, seg_line[arc], plane, ijk_abs, mode[arc], k_seg[arc], p_start, p_end, o_arc,
              turns, L, center, normal, sweep)

    # -- path control (a dwell, step 8, sees the mode before its line's G61/G64, step 14)
    gl, gc, _ = pl_, pc_, None
    pm_table = {610: PathMode.EXACT_PATH, 611: PathMode.EXACT_STOP, 640: PathMode.BLEND}
    pm = np.array([pm_table[int(c)] for c in gc], np.int8) if len(gc) else np.empty(0, np.int8)
    blend = np.full(len(gl), np.nan)
    if len(gl):
        k, present = _at_lines(L[_P].line, gl)
        has_p = present & (gc == 640)
        blend[has_p] = L[_P].value[k[has_p]] * units(gl[has_p])
    path_mode = _ffill_at(gl, pm, st.path_mode, seg_line, np.int8)
    blend_tol = _ffill_at(gl, blend, st.blend, seg_line, np.float64)
    if len(dl):
        ds = seg_of[dl]
        path_mode[ds] = _ffill_at(gl, pm, st.path_mode, dl - 1, np.int8)
        blend_tol[ds] = _ffill_at(gl, blend, st.blend, dl - 1, np.float64)
    dwell = _pages.zeros(n)
    if len(dl):
        dwell[seg_of[dl]] = dwell_p

    events, speed_end = _events(L, m_int, mgrp, seg_line, tool_words, st.line, st.speed)

    if sha256 is None:
        raw = text.encode("utf-8") if isinstance(text, str) else text
        sha256 = hashlib.sha256(raw).hexdigest()
    # the general's count: len(text.split("\n")) less a final empty line = n_lines
    keep = None
    if opts.keep_text:
        keep = text if isinstance(text, str) else text.decode("ascii")
    src = Source(file, sha256, n_lines, keep)
    tp = Toolpath(
        kind=kind, start=start, end=end, center=center, normal=normal, sweep=sweep, feed=feed,
        inverse_time=np.zeros(n, bool), dwell=dwell, line=line,
        column=column, path_mode=path_mode, blend_tolerance=blend_tol,
        tool=tool_seg, source=src, events=tuple(events),
        diagnostics=diagnostics)
    if not piece:
        return tp

    def after(at, values, before):  # the value in force after the piece's last line
        return values[-1].item() if len(at) else before

    return tp, PieceState(
        line=st.line + n_lines, segments=st.segments + n,
        position=tuple(end[-1].tolist()) if n else st.position,
        motion=after(ml, mc, st.motion), units=after(u_at, u_k, st.units),
        incremental=incr_end, ijk_absolute=after(ijk_at, ijk_c == 901, st.ijk_absolute),
        plane=after(pl_at, pl_c, st.plane), feed=feed_end,
        path_mode=after(gl, pm, st.path_mode), blend=after(gl, blend, st.blend),
        selected_tool=tool_end[0], tool=tool_end[1], tool_offset=offset_end, speed=speed_end,
        **end_state)


def _tools(L, m_int, g8, tools, seg_line, st):
    """Tool in the spindle per segment, tool event words, H of each G43 line.

    T (step 4) selects, M6 (step 5) changes: a segment on an M6 line already
    has the new tool.  ``st`` : the :class:`PieceState` before the text (its
    selected tool and tool in the spindle).  Returns ((n,) int32 tool, {line:
    [event words]} of the T / M6 events, (g,) int64 the H of each G43 line: its
    H word or the tool in the spindle, (selected tool, tool in the spindle)
    after the text).
    """
    tl, tv = L[_T].line, L[_T].value.astype(np.int64)
    if tools and len(tv):
        known = np.array(sorted(tools) + [0], np.int64)
        _need(np.isin(tv, known).all(), 'a T word for a tool not in the tool table')
    m6 = L[_M].line[m_int == 6]
    selected = _ffill_at(tl, tv, st.selected_tool, m6, np.int64)  # at each M6 line

    def in_spindle(query, dtype=np.int64):
        return _ffill_at(m6, selected, st.tool, query, dtype)
    words: dict[int, list[str]] = {}
    for ln, t in zip(tl.tolist(), tv.tolist()):
        words.setdefault(ln, []).append(f"T{t}")
    for ln, t in zip(m6.tolist(), selected.tolist()):
        words.setdefault(ln, []).append(f"T{t} M6")
    gl, gc, _ = g8
    g43 = gl[gc == 430]
    k, present = _at_lines(L[_H].line, g43)
    h = np.where(present, L[_H].value[k].astype(np.int64) if len(L[_H].line) else 0,
                 in_spindle(g43))
    _need(np.isin(L[_H].line, g43).all(), 'an H word without G43')
    end = (int(tv[-1]) if len(tv) else st.selected_tool,
           int(selected[-1]) if len(selected) else st.tool)
    return in_spindle(seg_line, np.int32), words, h, end


def _tool_offsets(g8, g43_h, tools, direction, seg_line, before):
    """(n, 3) tool length offset per segment, mm (None when it is zero everywhere), and
    the offset after the text ((3,) tuple, mm).

    The offset in force after each segment's line (G43/G49 are step 11-12,
    before the motion), computed as :meth:`OffsetsMixin._tool_length` does:
    ``(x + z d0, y + z d1, z d2)`` of the tool table's entry for H; ``before``
    (3,) mm, the offset in force before the text.
    """
    gl, gc, _ = g8
    if not len(gl):
        if not any(before):
            return None, before
        return np.tile(np.array(before, np.float64), (len(seg_line), 1)), before
    d = direction
    table = np.zeros((len(gl) + 1, 3))
    table[0] = before
    hs = iter(g43_h.tolist())
    for j, c in enumerate(gc.tolist()):
        if c != 430:
            continue  # G49: zero
        h = next(hs)
        if h == 0:
            continue
        tool = tools.get(h)
        _need(tool is not None, 'a G43 for a tool not in the tool table')
        table[j + 1] = (tool.x + tool.z * d[0], tool.y + tool.z * d[1], tool.z * d[2])
    end = tuple(table[-1].tolist())
    if not table.any():
        return None, end
    idx = _ffill_at(gl, np.arange(1, len(gl) + 1, dtype=np.int32), 0, seg_line, np.int32)
    return table[idx], end


def _targets(w, L, seg_line, seg_of, k_seg, incr, ml, mc, mpos, tlo, dwell, arc, g53, home,
             home_axes, origin=(0.0, 0.0, 0.0)):
    """Points (n + 1, 3) mm, columns (n,) int32 and program end points of the arcs.

    ``points[0]`` is the origin, ``points[1:]`` the end points of the segments
    and ``points[:-1]`` their start points.

    Machine = program + tool length offset ``tlo`` ((n, 3) mm or None: zero);
    every other offset is zero in the subset.  ``dwell``, ``g53``, ``home`` :
    (n,) bool, G4 segments, G53 moves (their words are machine coordinates),
    the second (home) rapid of each G28; ``home_axes`` : (h, 3) bool, the axes
    each G28 sends home (machine 0: nothing in the subset stores a position).
    The column is the motion word's, else the first axis word's.  The arcs'
    program end points ((len(arc), 3) mm) are what ``_arc`` works with
    (``end`` itself where the offset is 0).  ``origin`` : (3,) machine mm
    before the first segment (0 at a program's start).  The word arrays of
    ``w`` are released on the way (peak memory).
    """
    from . import _seg_kernels as K

    n = len(seg_line)
    simple = not incr.any() and not g53.any() and not home.any()
    for c in (_G, _M, _N, _I, _J, _K, _R, _F, _S, _H, _P, _Q, _T):  # sparse letters first
        for name in ("line", "value", "pos", "signed"):
            getattr(L[c], name)
        L[c]._w = L[c]._sel = None
    home_rows = np.flatnonzero(home)
    # the end points are rows 1..n of one (n + 1, 3) buffer whose rows 0..n-1 are the
    # start points (read-only views in the Toolpath: half the memory and no copy)
    points = _pages.empty((n + 1, 3))
    points[0] = origin  # the machine position before the first segment
    end = points[1:]
    p_end = np.empty((len(arc), 3))
    if simple and tlo is None:  # G90 only: each segment takes the last value given up to it
        col = _pages.empty(n, np.int32)  # the first word's offset
        xyz = [getattr(L[c], f) for c in (_X, _Y, _Z) for f in ("line", "value", "pos")]
        K.fill_xyz(seg_of, *xyz, k_seg, np.asarray(origin, np.float64), end, col)
        p_end[:] = end[arc]
        axes = ()
    else:
        col = np.full(n, np.iinfo(np.int32).max, np.int32)  # the first word's offset
        axes = (_X, _Y, _Z)
    for c in axes:
        a = c - _X
        letter = L[c]
        o = None if tlo is None or not tlo[:, a].any() else tlo[:, a]
        if simple and o is None:  # G90 only: each segment takes the last value given up to it
            K.fill_axis(seg_of, letter.line, letter.value, letter.pos, k_seg, float(origin[a]),
                        end[:, a], col)
            p_end[:, a] = end[arc, a]
        elif simple:  # G90 under an offset: one compiled pass (what _positions does)
            ok, changes = K.fill_axis_offset(seg_of, letter.line, letter.value, letter.pos,
                                             k_seg, float(origin[a]), o, dwell, arc, end[:, a],
                                             col, p_end[:, a])
            _need(changes + 2 < 400, 'more than 400 changes of G90/G91 or of the tool length '
                  'offset')
            _need(ok, 'a tool length offset rounding case')
        else:
            idx = seg_of[letter.line]  # every axis line is a segment (its first one)
            col[idx] = np.minimum(col[idx], letter.pos)
            v = letter.value * k_seg[idx]
            present = np.zeros(n, bool)
            present[idx] = True
            vs = np.zeros(n)
            vs[idx] = v
            mach = present & g53  # G53: the word is the machine coordinate
            present &= ~g53
            copy = dwell | (g53 & ~mach)
            if len(home_rows):
                homed = home_axes[:, a]
                mach[home_rows[homed]] = True
                vs[home_rows[homed]] = 0.0
                copy[home_rows[~homed]] = True
            out = _positions(present, vs, incr, o, copy, mach, float(origin[a]))
            end[:, a] = out
            if o is not None and len(arc):
                prev = out[np.maximum(arc - 1, 0)]
                prev[arc == 0] = origin[a]
                ps = prev - o[arc]  # the general's program_position: machine - offset
                p_end[:, a] = np.where(present[arc], np.where(incr[arc], ps + vs[arc], vs[arc]),
                                       ps)
            else:
                p_end[:, a] = end[arc, a]
        letter.__dict__.clear()  # the axis words' arrays (peak memory)
    L[_X] = L[_Y] = L[_Z] = None
    w.letter = w.value = w.line = w.pos = w.signed = None
    has_mg = mc != 800
    col[seg_of[ml[has_mg]]] = mpos[has_mg]
    K.columns(col, w.line_start, seg_line, col)  # (in place: offsets to columns)
    return points, col, p_end


def _line_text(text, w, k):
    """Line ``k`` (0-based) of ``text``, stripped, or None if blank (as the general reports it)."""
    a, b = int(w.line_start[k]), int(w.line_start[k + 1]) - 1
    line = text[a:b] if isinstance(text, str) else text[a:b].decode("ascii")
    return line.strip() or None


#: Incremental moves under a non-zero tool length offset done one by one (their rounding
#: is sequential); more than this and the program is left to the general interpreter.
_SEQUENTIAL_LIMIT = 10_000


def _positions(present, v, incr, o, copy, mach, cur=0.0):
    """(n,) end coordinate of each segment along one axis, mm.

    ``present`` : (n,) bool, the block gives this coordinate (program units x
    unit factor in ``v``); ``incr`` : (n,) bool, G91 in force; ``o`` : (n,)
    the tool length offset along the axis, mm (None: zero); ``copy`` : (n,)
    bool, segments that keep the coordinate as it is (dwells, absent axes of
    G53 and of a G28's home rapid); ``mach`` : (n,) bool, segments whose
    coordinate is the machine value ``v`` (G53 words, homed axes); ``cur`` :
    the machine coordinate before the first segment, mm.

    The same floating-point operations as the general interpreter, which
    goes through program coordinates: a given absolute coordinate ends at
    ``v + o``, an incremental one at ``((m - o) + v) + o``, an absent one at
    ``(m - o) + o`` (``m`` the previous machine coordinate), which need not
    be ``m``.  With ``o = 0`` these are a forward fill (G90) and a sequential
    cumulative sum (G91).  Under a non-zero ``o`` the absent map is
    idempotent (checked), so within a run of one offset an absent coordinate
    is the map of the last value given; G91 runs under an offset are done one
    segment at a time (few: ``G28 G91 Z0``), up to :data:`_SEQUENTIAL_LIMIT`.
    """
    n = len(v)
    if o is None:
        o = np.zeros(n)
    change = np.flatnonzero((np.diff(incr.astype(np.int8)) != 0) | (np.diff(o) != 0.0)) + 1
    bounds = [0, *change.tolist(), n]
    _need(len(bounds) < 400, 'more than 400 changes of G90/G91 or of the tool length offset')
    out = np.empty(n)
    sequential = 0
    for a, b in zip(bounds[:-1], bounds[1:]):
        oo = float(o[a])
        pr, mc, cp = present[a:b], mach[a:b], copy[a:b]
        if incr[a] and oo != 0.0:
            sequential += b - a
            _need(sequential <= _SEQUENTIAL_LIMIT, 'more than 10000 incremental (G91) moves '
                  'under a tool length offset')
            e = cur
            for i, (p_, m_, c_, vi) in enumerate(zip(pr.tolist(), mc.tolist(), cp.tolist(),
                                                     v[a:b].tolist())):
                if m_:
                    e = vi
                elif p_:
                    e = ((e - oo) + vi) + oo
                elif not c_:
                    e = (e - oo) + oo
                out[a + i] = e
        elif incr[a]:  # a cumulative sum, restarting at machine values
            vv = np.where(pr, v[a:b], 0.0)
            marks = np.flatnonzero(mc).tolist()
            pieces = [0, *marks, b - a]
            for s_, t_ in zip(pieces[:-1], pieces[1:]):
                if s_ in marks:
                    out[a + s_] = cur = float(v[a + s_])
                    s_ += 1
                if t_ > s_:
                    seg = vv[s_:t_].copy()
                    seg[0] += cur
                    np.cumsum(seg, out=out[a + s_:a + t_])
                    cur = float(out[a + t_ - 1])
        else:
            anchor = pr | mc
            at = np.flatnonzero(anchor)
            vals = v[a:b][at]
            if oo != 0.0:
                vals = np.where(mc[at], vals, vals + oo)
            given = _ffill(b - a, at, vals, cur, np.float64)
            if oo == 0.0:
                out[a:b] = given
            else:
                mapped = given - oo
                mapped += oo
                again = mapped - oo
                again += oo
                _need((again == mapped).all(), 'a tool length offset rounding case')
                res = np.where(anchor, given, mapped)
                cp = cp & ~anchor
                if cp.any():  # kept as it is: mapped only after an absent move
                    i = np.arange(b - a, dtype=np.int64)
                    lp = np.maximum.accumulate(np.where(anchor, i, -1))
                    la = np.maximum.accumulate(np.where(~anchor & ~copy[a:b], i, -1))
                    keep = cp & (la <= lp)
                    res[keep] = given[keep]
                out[a:b] = res
        cur = float(out[b - 1])
    return out


#: The reasons of :func:`._seg_kernels.arcs`'s error codes (1-based).
_ARC_REASONS = (
    'an arc centre word off the plane',
    'an arc with both R and I/J/K',
    'an arc without R or centre words',
    'a (nearly) zero-radius arc',
    'an arc end radius off the start radius (or within rounding of the tolerance)',
    'an R arc ending at its start',
    'an R arc too small for its chord (or within rounding of it)',
    "an R arc within rounding of a half circle's threshold",
    'bad plane',
)
_PLANE_AXES = np.array([PLANE_AXES[p] for p in (170, 180, 190)], np.int64)  # (3, 3)
#: tolerances of :func:`._seg_kernels.arcs`: radius (inch program, mm program), spiral
#: absolute (the same), spiral relative, all in mm, and the margin
_ARC_TOL = np.array([ARC_RADIUS_TOLERANCE["inch"] * 25.4, ARC_RADIUS_TOLERANCE["mm"],
                     ARC_SPIRAL_ABS_TOLERANCE["inch"] * 25.4, ARC_SPIRAL_ABS_TOLERANCE["mm"],
                     ARC_SPIRAL_REL_TOLERANCE, _MARGIN])


def _arcs(arc, lines, plane, ijk_abs, mode, k, p_start, p_end, o_arc, turns, L, center,
          normal, sweep):
    """Centres, normals and sweeps of the arc segments (``arc`` indexes the segments).

    ``p_start``, ``p_end`` : (m, 3) program coordinates, mm; ``o_arc`` : (m, 3)
    tool length offset, mm (None: zero), added to the centres; ``turns`` : (m,)
    the P word (1 without).  One compiled pass (:func:`._seg_kernels.arcs`),
    which mirrors ``MotionMixin._arc`` / ``_arc_r``.
    """
    from . import _seg_kernels as K
    off = np.zeros((0, 3)) if o_arc is None else np.ascontiguousarray(o_arc, np.float64)
    words = []
    for c in (_I, _J, _K, _R):
        words += [L[c].line, L[c].value]
    err = K.arcs(arc.astype(np.int64), lines, plane.astype(np.int64), ijk_abs, mode,
                 np.ascontiguousarray(k, np.float64), np.ascontiguousarray(p_start),
                 np.ascontiguousarray(p_end), off, np.asarray(turns, np.float64), _PLANE_AXES,
                 *words, _ARC_TOL, center, normal, sweep)
    _need(err == 0, _ARC_REASONS[err - 1] if err else "")


def _events(L, m_int, mgrp, seg_line, tool_words, line0=0, speed=0.0):
    """Spindle, tool, coolant and stop events in the general interpreter's order and format.

    ``tool_words`` : {line: [words]} of the T and M6 events (see :func:`_tools`);
    ``line0`` : the program line of the text's first line; ``speed`` : the
    spindle speed before the text.  Returns (events, the spindle speed after).
    """
    s_lines = L[_S].line
    m_lines = L[_M].line
    t_lines = L[_T].line
    if not len(s_lines) and not len(m_lines) and not len(t_lines):
        return [], speed
    ev_lines = np.union1d(np.union1d(s_lines, m_lines), t_lines)
    before = np.searchsorted(seg_line, ev_lines, side="left")  # the line's first segment
    after = np.searchsorted(seg_line, ev_lines, side="right")  # stops: after its segments
    s_at = dict(zip(s_lines.tolist(), L[_S].value.tolist()))
    m_at: dict[int, dict[int, int]] = {}
    for ln, g, c in zip(m_lines.tolist(), mgrp.tolist(), m_int.tolist()):
        m_at.setdefault(ln, {})[g] = c
    out = []
    for ln, b, b_after in zip(ev_lines.tolist(), before.tolist(), after.tolist()):
        line = ln + line0 + 1
        if ln in s_at:
            speed = s_at[ln]
            out.append(Event(b, line, "spindle", f"S{speed:g}"))
        for words in tool_words.get(ln, ()):
            out.append(Event(b, line, "tool", words))
        mm = m_at.get(ln, {})
        if 7 in mm:
            c = mm[7]
            out.append(Event(b, line, "spindle", f"M{c}" + (f" S{speed:g}" if c != 5 else "")))
        if 8 in mm:
            out.append(Event(b, line, "coolant", f"M{mm[8]}"))
        if 4 in mm:
            out.append(Event(b_after, line, "stop", f"M{mm[4]}"))
    return out, speed
