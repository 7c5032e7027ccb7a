"""Vectorized tokenizer of the fast path: program bytes to word arrays.

The program text (ASCII) is mapped, with :meth:`bytes.translate`, to a
*class byte* per character::

    0..9    digit value          10  '.'        11 '+'   12 '-'
    13      blank (space, tab, and every character of a comment)
    14..64  anything else ('(' ')' ';' '%' '#' '[' '/' ...: comments are
            resolved, the rest makes the fast path give up)
    65..90  letter: 65 + its index in LETTER_ORDER   91  line feed

and then processed in chunks of whole lines (about 512 kB, so that every
temporary array stays in the CPU caches and in the allocator's free lists).
In each chunk, with no loop over lines or characters:

* comments ``( ... )`` and ``; ...`` are located among the rare special
  characters and blanked;
* *runs* of number characters (class <= 12) are found from the sign changes
  of ``diff(class <= 12)``; every run must start right after a letter and
  every letter must be followed by a run (so no word has a blank inside it and
  no letter lacks its number);
* each run is read as a number with SWAR arithmetic on 64-bit words: the run's
  last 16 bytes are loaded as two little-endian ``uint64`` (unaligned views),
  bytes before the run are masked off, the sign and the decimal point are
  located and removed, and the digits are combined pairwise (x10, x100,
  x10000) into an exact integer mantissa ``m < 2**53``; the value is
  ``m / 10**k`` (k digits after the point), a single correctly rounded
  division, hence bit-identical to Python's ``float(text)``.

Each chunk's words are then grouped by letter (a stable radix argsort of the
chunk's letters) and the lines that have words and a letter twice are noted,
still inside the worker thread; :func:`_merge` copies the chunks' groups into
one :class:`Group` per letter.  The source-order arrays of :class:`Words`
(``letter``, ``value``...) are merged back from the groups by byte offset only
when asked for (the fast path does not need them).

Chunks are cut at the first line feed after every ``CHUNK_BYTES``; a line
longer than ``max_line_length`` across a cut raises before the chunk is built,
so no chunk exceeds ``CHUNK_BYTES + max_line_length + 1`` bytes.  ``tokenize``
accepts the program as ``str`` or as ASCII ``bytes``; each chunk is encoded
and translated to class bytes in its worker thread.

Anything the tokenizer does not fully understand raises :class:`Bail` (with
the reason) and the general interpreter reads the file instead.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial

import numpy as np

__all__ = ["Bail", "Group", "Words", "tokenize", "CLASS", "BLANK", "NL", "CHUNK_BYTES"]


class Bail(Exception):
    """The program is outside the fast path's subset; ``args[0]`` says why."""

#: Letter codes: class byte 65 + index in this string (the fast path's letters first).
LETTER_ORDER = "GMXYZIJKRFSNABCDEHLOPQTUVW"
BLANK = 13
NL = 91
CHUNK_BYTES = 1 << 19
_PAD = 16  # blank bytes before each chunk, so that 16-byte loads never start before 0


def _class_table() -> bytes:
    table = bytearray([40] * 256)  # "other"
    for d in range(10):
        table[48 + d] = d
    table[ord(".")] = 10
    table[ord("+")] = 11
    table[ord("-")] = 12
    for c in " \t":
        table[ord(c)] = BLANK
    for i, c in enumerate(LETTER_ORDER):
        table[ord(c)] = 65 + i
        table[ord(c.lower())] = 65 + i
    table[10] = NL
    for c, v in (("(", 14), (")", 15), (";", 16), ("%", 17)):
        table[ord(c)] = v
    return bytes(table)


#: Character -> class byte (see the module docstring).
CLASS = _class_table()

_U = np.uint64
_B80 = _U(0x8080808080808080)
_B75 = _U(0x7575757575757575)  # + byte >= 0x80 iff byte >= 11 (a sign)
_B76 = _U(0x7676767676767676)  # + byte >= 0x80 iff byte >= 10 (a point)
_M16 = _U(0x00FF00FF00FF00FF)
_M32 = _U(0x0000FFFF0000FFFF)
#: _KEEP[nd]: the top min(nd, 8) bytes of a little-endian 8-byte load
_KEEP = np.array([0] + [(0xFFFFFFFFFFFFFFFF << (8 * (8 - min(k, 8)))) & 0xFFFFFFFFFFFFFFFF
                        for k in range(1, 17)], dtype=np.uint64)
#: _KEEP_HI[nd]: the top nd - 8 bytes of the load before it (0 when nd <= 8)
_KEEP_HI = np.array([0] * 9 + [(0xFFFFFFFFFFFFFFFF << (8 * (16 - k))) & 0xFFFFFFFFFFFFFFFF
                               for k in range(9, 17)], dtype=np.uint64)


def _divisors():
    """_DIV[popcount(point_flag - 1) + 65 * negative] = +-10**(digits after the point)."""
    d = np.ones(130)
    for jd in range(8):  # point at byte jd of the low word: 7 - jd digits after it
        d[8 * jd + 7] = 10.0 ** (7 - jd)
    d[64] = 1.0  # no point in the low word
    d[65:] = -d[:65]
    return d


_DIV = _divisors()
_LONE_POINT = _U(0x0A << 56)
_EXACT = 2 ** 53
_LETTER_BOUNDS = np.arange(65, 66 + len(LETTER_ORDER), dtype=np.uint8)


@dataclass
class Group:
    """The words of one letter, in source order.

    Attributes
    ----------
    line : (k,) int32, 0-based index of each word's line (increasing)
    value : (k,) float64, the numbers as written (program units)
    pos : (k,) int32, 0-based byte offset of each letter in the text (increasing)
    signed : (k,) bool, the number is written with a sign
    """

    line: np.ndarray
    value: np.ndarray
    pos: np.ndarray
    signed: np.ndarray


class Words:
    """Every word of a program, grouped by letter and (on demand) in source order.

    Attributes
    ----------
    groups : tuple of 26 :class:`Group`, ``groups[c]`` the words of letter
        ``LETTER_ORDER[c]`` (class byte ``65 + c``), built by the tokenizer's threads
    counts : (26,) int64, words per letter
    twice : (26,) bool, some line holds the letter more than once
    point_first : (26,) bool, some word of the letter has a number that starts
        with its point, no sign before it (``N.5``: the general lexer wants a
        digit after N)
    word_lines : (l,) int64, 0-based lines that have words (increasing)
    first_pos : (l,) int32, byte offset of the first word of each of those lines
    first_count : (26,) int64, words of each letter that are the first word of
        their line (``first_count[c] == counts[c]``: letter ``c`` is never
        preceded by another word on its line)
    line_start : (n_lines + 1,) int64, byte offset where each line starts
        (the last entry is the text's length plus one)
    comments : list of (line, column, text), every comment in source order
    percent_lines : (p,) int64, 0-based lines that hold only ``%``

    In source order (merged from the groups by byte offset on first use; they
    may be set, e.g. to None to free them):

    letter : (w,) uint8, the word's letter as a class byte: 65 + index in LETTER_ORDER
    value : (w,) float64, the number as written (program units)
    line : (w,) int32, 0-based index of the word's line
    pos : (w,) int32, 0-based byte offset of the letter in the text
    signed : (w,) bool, the number is written with a sign
    first_word : (l,) int64, index of the first word of each line that has words
    """

    _SOURCE = ("letter", "value", "line", "pos", "signed", "first_word")

    def __init__(self, groups, twice, word_lines, first_pos, line_start, comments,
                 percent_lines, point_first=None, first_count=None):
        self.groups = tuple(groups)
        self.counts = np.array([len(g.line) for g in self.groups], np.int64)
        self.twice = twice
        self.point_first = np.zeros(len(self.groups), bool) if point_first is None \
            else point_first
        self.word_lines = word_lines
        self.first_pos = first_pos
        if first_count is None:  # (the tokenizer counts them in its threads)
            first_count = np.array([np.isin(g.pos, first_pos).sum() for g in self.groups],
                                   np.int64)
        self.first_count = first_count
        self.line_start = line_start
        self.comments = comments
        self.percent_lines = percent_lines
        self._src = {}

    def _source(self, name):
        if name not in self._src:
            if name == "first_word":
                self._src[name] = np.searchsorted(self.pos, self.first_pos).astype(np.int64)
                return self._src[name]
            g = self.groups
            pos = np.concatenate([x.pos for x in g])
            order = np.argsort(pos, kind="stable")
            cat = {"letter": lambda: np.repeat(np.arange(65, 65 + len(g), dtype=np.uint8),
                                               self.counts),
                   "value": lambda: np.concatenate([x.value for x in g]),
                   "line": lambda: np.concatenate([x.line for x in g]),
                   "pos": lambda: pos,
                   "signed": lambda: np.concatenate([x.signed for x in g])}
            for k, f in cat.items():
                if k not in self._src:
                    self._src[k] = f()[order]
        return self._src[name]

    def _set(self, name, value):
        self._src[name] = value


for _name in Words._SOURCE:
    setattr(Words, _name, property(partial(lambda n, self: self._source(n), _name),
                                   partial(lambda n, self, v: self._set(n, v), _name)))


def _swar_digits(v: np.ndarray) -> np.ndarray:
    """Eight digit bytes (byte 0 most significant) to their integer value, in place.

    Every byte of ``v`` must be 0..9 (class bytes of digits are their values).
    """
    v *= _U(2561)  # 10 * 2**8 + 1: pairs
    v >>= _U(8)
    v &= _M16
    v *= _U(6553601)  # 100 * 2**16 + 1: quads
    v >>= _U(16)
    v &= _M32
    v *= _U(42949672960001)  # 10000 * 2**32 + 1: eight digits
    v >>= _U(32)
    return v


def _point_shift(v, flag):
    """Remove the point flagged (0x80) in ``flag`` from ``v``: earlier bytes move up one byte.

    Returns the mask of the bytes before the point (0 when there is none).
    """
    g = flag >> _U(7)  # the point byte's lowest bit, or 0
    below = g - _U(1)
    np.minimum(below, g, out=below)  # g - 1 (the bytes before the point), or 0 when g = 0
    g *= _U(10)
    v -= g  # the point's byte (10) becomes 0 ...
    moved = v & below
    moved *= _U(255)  # ... and x << 8 - x moves the earlier bytes up by one
    v += moved
    return below


def _load(words: np.ndarray, end: np.ndarray, back: int) -> np.ndarray:
    """(k,) uint64: the 8 bytes at byte offsets ``end - back`` as little-endian words.

    ``words`` : an aligned uint64 view of the bytes (two aligned gathers and
    shifts: about 4 times faster than indexing a stride-1 uint64 view, which
    numpy gathers element by element); ``end`` : (k,) int64 >= ``back``, with
    ``end - back + 16`` within the bytes; ``back`` : a multiple of 8.
    """
    q = end >> 3
    q -= back >> 3
    r = (end & 7).view(np.uint64)  # (end - back) & 7; non-negative, so the view is exact
    r <<= _U(3)  # bits to drop from the first word
    v = words[q]
    q += 1
    hi = words[q]
    v >>= r
    np.subtract(_U(64), r, out=r)
    hi <<= r  # numpy defines a shift by 64 as 0 (r = 0: aligned, nothing from the next word)
    v |= hi
    return v


def _numbers(buf: np.ndarray, s: np.ndarray, e: np.ndarray):
    """Values of the number runs ``buf[s:e]`` (class bytes), or None if one is malformed.

    ``buf`` : (n,) uint8 with ``n % 8 == 0`` (viewed as uint64 words); ``s``,
    ``e`` : (w,) int64 indices into ``buf`` with ``e - 16 >= 0`` and ``e + 8 <= n``.
    Returns ((w,) float64 values, each equal to Python's ``float`` of the run's
    text, (w,) bool: the run starts with a sign, (w,) uint8: the class of its
    first byte); raises :class:`Bail`.
    """
    u64 = buf.view(np.uint64)
    first = buf[s]
    signed = first >= np.uint8(11)
    nd = e - s
    nd -= signed  # digits and point
    longest = nd.max()
    if longest > 16 or nd.min() < 1:  # (a sign alone has none)
        raise Bail('a number with no digits or more than 16 characters')
    lo = _load(u64, e, 8)
    lo &= _KEEP.take(nd)  # (then only digits and points: signs inside raise below)
    wide = longest > 8  # a number of 9 to 16 digits and point: two words
    if wide:
        hi = _load(u64, e, 16)
        hi &= _KEEP_HI.take(nd)
        if (((lo + _B75) | (hi + _B75)) & _B80).any():
            raise Bail('a sign inside a number')
        flo = (lo + _B76) & _B80
        fhi = (hi + _B76) & _B80
        if (np.bitwise_count(flo) + np.bitwise_count(fhi) > np.uint8(1)).any():
            raise Bail('a number with two points or no digit')
        fm1 = flo - _U(1)
    else:
        t = lo + _B75
        t &= _B80
        if t.any():
            raise Bail('a sign inside a number')
        flo = lo + _B76
        flo &= _B80
        fm1 = flo - _U(1)
        t = flo & fm1
        if t.any():
            raise Bail('a number with two points or no digit')
    t = lo == _LONE_POINT  # "." or "-.": a point as the only character (or "0.", "00.")
    if t.any():
        t &= nd == 1
        if t.any():
            raise Bail('a number with two points or no digit')
    idx = np.bitwise_count(fm1)  # uint8: 8 * jd + 7 for a point in byte jd, 64 for none
    idx += (first == np.uint8(12)) * np.uint8(65)  # a minus sign (cheaper than a lookup)
    if wide:
        in_lo = flo != 0
        carry = hi >> _U(56)
        bh = _point_shift(hi, fhi)
        # a point in the low word: the whole high word moves, its top byte into the low word
        hi_all = hi << _U(8)
        np.copyto(hi, hi_all, where=in_lo)
        _point_shift(lo, flo)
        carry *= in_lo
        lo |= carry
        m = _swar_digits(lo)
        m += _swar_digits(hi) * _U(100_000_000)
        if m.max() >= _EXACT:
            raise Bail('a number beyond 2**53 units of its last digit')
        div = _DIV.take(idx)
        in_hi = fhi != 0  # k digits after a point in the high word: 8 + (7 - jd)
        div[in_hi] = np.copysign(10.0 ** (15 - np.bitwise_count(bh[in_hi]) // 8), div[in_hi])
    else:
        _point_shift(lo, flo)
        m = _swar_digits(lo)
        div = _DIV.take(idx)  # (take: no conversion of the uint8 index, unlike _DIV[idx])
    val = np.divide(m, div)  # m < 2**53 converts exactly: one correctly rounded division
    return val, signed, first


def _inside(pos, st, en):
    """(k,) bool: is each of the sorted ``pos`` inside one of the sorted intervals [st, en)?"""
    k = np.searchsorted(st, pos, side="right") - 1
    ok = k >= 0
    ok[ok] = pos[ok] < en[k[ok]]
    return ok


def _need_few(n, why, limit=4096):
    if n > limit:
        raise Bail(why)


def _scan_line(raw, off, a, b):
    """Comment intervals [start, end) of one line ``raw[off + a: off + b]``, as the lexer reads it.

    Positions are in the chunk buffer's coordinates (``raw`` offset ``off``).
    """
    text = raw[off + a: off + b]
    st, en = [], []
    i = 0
    while i < len(text):
        c = text[i]
        if c == 0x28:  # (
            k = text.find(b")", i + 1)
            if k < 0 or b"(" in text[i + 1:k]:
                raise Bail('unbalanced or nested parentheses')
            st.append(a + i)
            en.append(a + k + 1)
            i = k + 1
            continue
        if c == 0x3B:  # ;
            st.append(a + i)
            en.append(b)
            break
        if c == 0x29:
            raise Bail('unbalanced or nested parentheses')
        i += 1
    return np.array(st, np.int64), np.array(en, np.int64)


def _is_paren(raw: bytes, at: np.ndarray) -> np.ndarray:
    """(k,) int64: 1 where ``raw[at]`` is '(' (the comment text then ends before ')'), else 0."""
    return (np.frombuffer(raw, np.uint8)[at] == 0x28).astype(np.int64)


def _specials(buf, raw, base, nl, comments, line0, sp):
    """Resolve the special characters of one chunk (comments, ``%``).

    ``buf`` : class bytes of the chunk (writable, with the leading pad), blanked
    here where comments and ``%`` markers are; ``raw`` : the program's bytes;
    ``base`` : offset in ``raw`` of ``buf[_PAD]``; ``nl`` : (l,) positions (in
    ``buf``) of the chunk's line feeds; ``sp`` : (k,) positions of its special
    characters (classes 14..64).  Appends (line, column, text) to ``comments``;
    returns (the 0-based lines holding a ``%`` marker, comment starts, comment
    ends); raises :class:`Bail` when the chunk needs the general reader.
    """
    if not len(sp):
        return np.empty(0, np.int64), sp, sp
    kind = buf[sp]
    li = np.searchsorted(nl, sp)
    par = (kind == 14) | (kind == 15)
    semi = kind == 16
    mixed = np.zeros(len(sp), bool)
    st = [np.empty(0, np.int64)]
    en = [np.empty(0, np.int64)]
    if semi.any():
        # a line with both ';' and parentheses: scanned like the general lexer does
        both = np.intersect1d(li[semi], li[par])
        if len(both):
            _need_few(len(both), "';' mixed with parentheses on many lines")
            mixed = np.isin(li, both)
            for k in both.tolist():
                a = _PAD if k == 0 else int(nl[k - 1]) + 1
                s_, e_ = _scan_line(raw, base - _PAD, a, int(nl[k]))
                st.append(s_)
                en.append(e_)
            par &= ~mixed
            semi &= ~mixed
        # the first ';' of a line ends its words; later ones are comment text
        first = semi.copy()
        sl = li[semi]
        first[np.flatnonzero(semi)[1:][np.diff(sl) == 0]] = False
        ss = sp[first]
        st.append(ss)
        en.append(nl[li[first]])
    if par.any():
        pk = kind[par]
        pl = li[par]
        if len(pk) % 2 or (pk[0::2] != 14).any() or (pk[1::2] != 15).any() \
                or (pl[0::2] != pl[1::2]).any():
            raise Bail('unbalanced or nested parentheses')
        pp = sp[par]
        st.append(pp[0::2])
        en.append(pp[1::2] + 1)
    st = np.concatenate(st)
    en = np.concatenate(en)
    if len(st):
        order = np.argsort(st, kind="stable")
        st, en = st[order], en[order]
    # the rest (not starting a comment) must lie in one, or be a '%' marker
    if len(st):  # (st is sorted; np.isin would allocate a table as long as the chunk)
        rest = st[np.minimum(np.searchsorted(st, sp), len(st) - 1)] != sp
    else:
        rest = np.ones(len(sp), bool)
    pct_lines = np.empty(0, np.int64)
    if rest.any():
        rp = sp[rest]
        out = ~_inside(rp, st, en) if len(st) else np.ones(len(rp), bool)
        if out.any():
            if (buf[rp[out]] != 17).any():
                raise Bail('a character outside the subset')
            pct_lines = li[rest][out]
    if len(st):
        ln = np.searchsorted(nl, st)
        line_starts = np.concatenate(([_PAD], nl + 1))
        col = st - line_starts[ln] + 1
        # the text between '(' and ')', or after ';' up to the line end
        t0 = st + (base + 1 - _PAD)
        t1 = en + (base - _PAD)
        t1 -= _is_paren(raw, t0 - 1)
        chars = raw.decode("ascii")
        comments.extend(zip((ln + line0).tolist(), col.tolist(),
                            [chars[x:y] for x, y in zip(t0.tolist(), t1.tolist())]))
        lens = en - st
        idx = np.arange(int(lens.sum()), dtype=np.int64)
        idx += np.repeat(st - (np.cumsum(lens) - lens), lens)
        buf[idx] = BLANK
    if len(pct_lines):
        if len(pct_lines) > 64 or (np.diff(pct_lines) == 0).any():
            raise Bail("more than 64 '%' markers, or two on a line")
        buf[sp[rest][out]] = BLANK
        for k in pct_lines.tolist():  # only a few markers: the line must now be blank
            a = _PAD if k == 0 else int(nl[k - 1]) + 1
            if (buf[a:int(nl[k])] != BLANK).any():
                raise Bail("a '%' marker on a line with words")
        pct_lines = pct_lines + line0
    return pct_lines, st, en


def _chunk(text, a, b, max_line_length):
    """Tokenize ``text[a:b]`` (whole lines; a line feed is added at the very end if missing).

    Runs in a worker thread: the slice's encoding and translation hold the
    GIL (about 1 ms), every numpy call after them releases it.  Line numbers
    are local to the chunk, byte positions are the text's.

    Returns a dict: ``counts`` (26,) words per letter; ``order`` (w,) the
    stable argsort of the words' letters (source order within a letter);
    ``line`` (w,) int32 the words' local lines, already in that order;
    ``value``, ``pos``, ``signed`` (w,) in source order (:func:`_merge` takes
    them through ``order``); ``twice``, ``point_first``, ``first_count`` (26,)
    per-letter flags and counts (see :class:`Words`); ``word_lines``,
    ``first_pos`` (lines with words, their first word's offset); ``nl`` (line
    feed offsets); ``pct`` ('%' lines); ``comments``.
    """
    raw = text[a:b]
    if isinstance(raw, str):
        raw = raw.encode("ascii")
    if b == len(text) and not raw.endswith(b"\n"):
        raw += b"\n"
    n = len(raw) + _PAD
    back = np.empty((n + 23) // 8 * 8, np.uint8)  # + 16 blank bytes (or more) after the text
    back[:_PAD] = BLANK
    back[n:] = BLANK
    buf = back[:n]
    buf[_PAD:] = np.frombuffer(raw.translate(CLASS), np.uint8)
    tok = np.flatnonzero(buf >= np.uint8(14))  # letters, line feeds and special characters
    tk = buf[tok]
    isnl = tk == NL
    nl = np.compress(isnl, tok)  # (np.compress: 2.5 times faster than boolean indexing here)
    nl_tok = np.flatnonzero(isnl)
    # line lengths, line end excluded
    if (np.diff(nl, prepend=_PAD - 1) - 1).max() > max_line_length:
        raise Bail('a line longer than max_line_length')
    comments: list = []
    special = tk < np.uint8(65)
    if special.any():
        # comments and '%' resolved (or Bail), then every special character and every token
        # inside a comment is dropped: its class set to 0 (no letter), the few indices kept
        spi = np.flatnonzero(special)
        pl, st, en = _specials(buf, raw, 0, nl, comments, 0, tok[spi])
        i0 = np.searchsorted(tok, st)
        lens = np.searchsorted(tok, en) - i0
        inside = np.arange(int(lens.sum())) + np.repeat(i0 - (np.cumsum(lens) - lens), lens)
        # every special character lies in a comment now, but the '%' markers (class 17)
        pct = np.compress(tk[spi] == np.uint8(17), spi)
        drop = np.union1d(inside, pct) if len(pct) else inside  # sorted, unique
        tk[drop] = 0
        isl = (tk - np.uint8(65)) < np.uint8(26)
        # dropped tokens before each line feed: counted per line (few) and summed up
        dropped = np.cumsum(np.bincount(np.searchsorted(nl_tok, drop), minlength=len(nl_tok)))
        letters_before = nl_tok - np.arange(len(nl_tok)) - dropped[:len(nl_tok)]
    else:
        pl = np.empty(0, np.int64)
        isl = ~isnl
        letters_before = nl_tok - np.arange(len(nl_tok))
    num = buf <= np.uint8(12)
    z = np.flatnonzero(num[1:] != num[:-1])
    rs = z[0::2] + 1
    lp = np.compress(isl, tok)
    if len(lp) != len(rs) or (lp + 1 != rs).any():
        raise Bail("a blank inside a word, a letter without a number or a number without "
                   "a letter")
    if len(rs):
        vals, sgn, lead = _numbers(back, rs, z[1::2] + 1)
    else:
        vals, sgn, lead = np.empty(0), np.empty(0, bool), np.empty(0, np.uint8)
    per_line = np.diff(letters_before, prepend=0)  # words of each line
    lines = np.repeat(np.arange(len(nl), dtype=np.int32), per_line)
    lp += a - _PAD
    pos = lp.astype(np.int32)
    has = per_line > 0
    word_lines = np.flatnonzero(has)
    first_idx = (np.cumsum(per_line) - per_line)[has]
    first_pos = pos[first_idx]
    # group by letter (a stable radix sort of a cache-sized array)
    let = np.compress(isl, tk)
    first_count = np.bincount(let[first_idx], minlength=65 + len(LETTER_ORDER))[65:]
    order = np.argsort(let, kind="stable")
    counts = np.diff(np.searchsorted(let[order], _LETTER_BOUNDS))
    g_line = lines[order]
    point_first = np.zeros(len(LETTER_ORDER), bool)
    lead = lead == np.uint8(10)  # the number starts with its point (".5")
    if lead.any():
        point_first[np.compress(lead, let) - np.uint8(65)] = True
    twice = np.zeros(len(LETTER_ORDER), bool)
    dup = np.flatnonzero(g_line[1:] == g_line[:-1]) + 1  # few: mostly letter boundaries
    if len(dup):
        ends = np.cumsum(counts)
        grp = np.searchsorted(ends, dup, side="right")
        same = dup > ends[grp] - counts[grp]
        twice[grp[same]] = True
    return {"counts": counts, "order": order, "line": g_line, "value": vals, "pos": pos,
            "signed": sgn, "twice": twice, "point_first": point_first,
            "word_lines": word_lines, "first_pos": first_pos, "first_count": first_count,
            "nl": nl + (a - _PAD), "pct": pl, "comments": comments}


#: Threads that tokenize chunks at once (numpy releases the GIL inside each call).
THREADS = min(2, os.cpu_count() or 1)


def _cuts(text, chunk_bytes, max_line_length):
    """Chunk boundaries of ``text``, each just after a line feed (or the text's end).

    Raises :class:`Bail` for a line longer than ``max_line_length`` that
    would make a chunk much larger than ``chunk_bytes`` (so that a huge line
    never costs arrays of its size).
    """
    nl = "\n" if isinstance(text, str) else b"\n"
    n = len(text)
    if not n:
        return [0, 0]  # one empty chunk: the empty program has one (empty) line
    cut = [0]
    while cut[-1] < n:
        at = min(cut[-1] + chunk_bytes, n - 1)
        k = text.find(nl, at)
        k = n - 1 if k < 0 else k
        if k - at > max_line_length:
            raise Bail('a line longer than max_line_length')
        cut.append(k + 1)
    return cut


def tokenize(text, max_line_length: int = 252) -> Words:
    """Split an ASCII program (str, or bytes) into words (see the module docstring).

    Raises :class:`Bail` for something outside the fast path's syntax (an expression,
    a parameter, a blank inside a word, a malformed number, a nested comment,
    a line longer than ``max_line_length``...).
    """
    if isinstance(text, str) and not text.isascii():
        raise Bail("non-ASCII text")
    cut = _cuts(text, CHUNK_BYTES, max_line_length)
    jobs = list(zip(cut[:-1], cut[1:]))
    if THREADS > 1 and len(jobs) > 1:
        with ThreadPoolExecutor(THREADS) as ex:
            parts = list(ex.map(lambda ab: _chunk(text, ab[0], ab[1], max_line_length), jobs))
            return _merge(parts, ex.map)
    parts = [_chunk(text, a, b, max_line_length) for a, b in jobs]
    return _merge(parts, map)


def _merge(parts, run=map) -> Words:
    """One :class:`Words` from the chunks' results (in order).

    ``run`` : a ``map``; the gathers into the merged arrays, one job per
    chunk, go through it (an executor's ``map`` runs them in its threads:
    numpy releases the GIL while copying).  Each chunk's words are taken in
    its letter order straight into their places in the merged arrays.
    """
    n_let = len(LETTER_ORDER)
    line0 = np.zeros(len(parts) + 1, np.int64)
    np.cumsum([len(p["nl"]) for p in parts], out=line0[1:])
    counts = np.array([p["counts"] for p in parts], np.int64).reshape(len(parts), n_let)
    starts = np.cumsum(counts, axis=1) - counts  # (chunks, letters) start in each chunk's arrays
    at = np.cumsum(counts, axis=0) - counts  # (chunks, letters) start in the merged arrays
    total = counts.sum(axis=0)
    groups = [Group(np.empty(t, np.int32), np.empty(t), np.empty(t, np.int32), np.empty(t, bool))
              for t in total.tolist()]

    def fill(k):
        p = parts[k]
        for c in np.flatnonzero(counts[k]).tolist():
            m, s, d = int(counts[k, c]), int(starts[k, c]), int(at[k, c])
            g = groups[c]
            idx = p["order"][s:s + m]
            np.add(p["line"][s:s + m], np.int32(line0[k]), out=g.line[d:d + m])
            for f in ("value", "pos", "signed"):  # (mode="clip": no buffering of out)
                np.take(p[f], idx, out=getattr(g, f)[d:d + m], mode="clip")
        for f in ("order", "line", "value", "pos", "signed"):  # (peak memory)
            del p[f]

    for _ in run(fill, range(len(parts))):
        pass
    twice = np.zeros(n_let, bool)
    point_first = np.zeros(n_let, bool)
    pcts, comments = [], []
    for k, p in enumerate(parts):
        twice |= p["twice"]
        point_first |= p["point_first"]
        if len(p["pct"]):
            pcts.append(p["pct"] + line0[k])
        comments.extend((ln + int(line0[k]), col, t) for ln, col, t in p["comments"])
    word_lines = np.concatenate([p["word_lines"] + line0[k] for k, p in enumerate(parts)]) \
        if parts else np.empty(0, np.int64)
    first_pos = np.concatenate([p["first_pos"] for p in parts]) if parts \
        else np.empty(0, np.int32)
    line_start = np.concatenate([np.zeros(1, np.int64)] + [p["nl"] + 1 for p in parts])
    first_count = np.sum([p["first_count"] for p in parts], axis=0).astype(np.int64)
    return Words(groups, twice, word_lines, first_pos, line_start, comments,
                 np.concatenate(pcts) if pcts else np.empty(0, np.int64), point_first,
                 first_count)
