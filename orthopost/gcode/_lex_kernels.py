"""Compiled kernel of the fast path's tokenizer (:mod:`._fast_lex`): bytes to words in one pass.

Imported lazily by :func:`._fast_lex.tokenize` only (orthopost/_jit.py's rules), so that
``import orthopost`` never imports numba.

One kernel, :func:`lex`, reads a piece of whole lines of the program's bytes as
the general lexer does (comments ``( ... )`` not nested and ``; ...`` to the
line end, ``%`` markers alone on their line, words as a letter right followed by
its number) and is run twice over every piece: first to count (words per letter,
lines, lines with words, comments, ``%`` markers), then, once the output arrays
are allocated at their final sizes, to write every word straight into its place
(letter-major: the words of letter ``c`` of piece ``k`` follow those of the
pieces before ``k``).  Pieces run on two threads (the kernel releases the GIL).

A number is its run of characters ``[+-]? digits [. digits]`` (at most 16
digits and point): the digits accumulate into an exact integer mantissa
``m < 2**53`` and the value is ``m / 10**k`` (k digits after the point), one
correctly rounded division of two exact doubles: bit-identical to Python's
``float(text)``.
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel

# class bytes (see _fast_lex.CLASS): 0..9 digits, 10 '.', 11 '+', 12 '-', 13 blank,
# 14 '(', 15 ')', 16 ';', 17 '%', 40 other, 41 carriage return, 42 NUL or not ASCII,
# 65..90 letters, 91 line feed
_BLANK, _OPEN, _CLOSE, _SEMI, _PCT, _CR, _BYTE, _NL = 13, 14, 15, 16, 17, 41, 42, 91

#: Error codes returned by :func:`lex` (0: none); :data:`._fast_lex.REASONS` words them.
ERR_LONG, ERR_PAREN, ERR_OUTSIDE, ERR_WORD, ERR_DIGITS, ERR_SIGN, ERR_POINTS, ERR_EXACT, \
    ERR_PCT_WORDS, ERR_PCT_TWO, ERR_CR, ERR_BYTE = range(1, 13)

#: 10.0 ** k, k = 0..16, exact doubles.
POW10 = np.array([10.0 ** k for k in range(17)])

#: Fields of the stats array :func:`lex` returns.
ST_LINES, ST_WORD_LINES, ST_COMMENTS, ST_PCT, ST_ERR, ST_ERR_POS, ST_FIRST_WL, ST_LAST_WL = \
    range(8)


@kernel
def _outside(c):
    """The error code of a byte of class ``c`` (40..42) where the subset has no room for it."""
    if c == _CR:
        return ERR_CR
    if c == _BYTE:
        return ERR_BYTE
    return ERR_OUTSIDE


@kernel
def lex(buf, cls, pow10, a, b, last, max_len, write, line0, wl0, c0, p0,
        cursor, twice, point_first, first_count, signed_any, store, detail,
        w_line, w_value, w_pos, w_signed,
        line_start, word_lines, first_pos, comments, pct):
    """Tokenize the whole lines ``buf[a:b]``; count, or write into the output arrays.

    Parameters
    ----------
    buf : (n,) uint8, the program's bytes (ASCII); ``cls`` : (256,) uint8 class
        of each byte; ``pow10`` : (17,) float64, :data:`POW10`.
    a, b : int, the piece (``b`` just after a line feed, or the end of ``buf``);
        ``last`` : bool, the piece ends the program (a final line without a line
        feed counts as a line, and so does the empty program's one line).
    max_len : int, the longest line allowed (line feed excluded).
    write : bool, False: count only (``cursor`` counts words per letter, the flag
        arrays are filled; numbers are only delimited); True: read the numbers and
        write, ``cursor[c]`` being the index in the
        ``w_*`` arrays of the piece's first word of letter ``c`` (advanced).
    line0, wl0, c0, p0 : int, index of the piece's first line, line with words,
        comment and ``%`` marker in the program (write pass).
    cursor : (26,) int64; ``twice``, ``point_first``, ``signed_any`` : (26,) bool, some
        line of the piece holds the letter twice / a number of the letter starts with
        its point (no sign) / has a sign; ``first_count`` : (26,) int64, words of the
        letter that are the first word of their line (count pass; the write pass leaves
        the four alone).
    store : (26,) bool, the letters whose words the write pass stores (the others are
        read and checked, counted by the count pass, and not written; their ``cursor``
        entries are left alone).
    detail : bool, the write pass also writes ``w_signed``, ``word_lines`` and
        ``first_pos`` (False: they are not used, and may be empty).
    w_line, w_pos : (w,) int32, 0-based line and byte offset of each word's letter;
        ``w_value`` : (w,) float64, its number; ``w_signed`` : (w,) bool.
    line_start : (n_lines + 1,) int32, entry ``line0 + j + 1`` set to the offset after
        the piece's ``j``-th line (its line feed, real or implied, plus one).
    word_lines : (l,) int32, lines with words; ``first_pos`` : (l,) int32, offset of
        their first word.
    comments : (k, 4) int64, per comment: line, 1-based column of its ``(`` or ``;``,
        offsets of its text (start, end: between the parentheses, or to the line end).
    pct : (p,) int64, lines holding a ``%`` marker.

    Returns
    -------
    (8,) int64 stats: lines, lines with words, comments, ``%`` markers, error code
    (``ERR_*``, 0 for none) and the byte offset where it was found, the first and the
    last line with words (0-based in the piece; -1: none).  The piece is
    read up to its first error only (a malformed number is found by the write pass).
    """
    st = np.zeros(8, np.int64)
    first_wl = -1
    last_wl = -1
    n_lines = 0
    n_wl = 0
    n_com = 0
    n_pct = 0
    ls = a  # start of the current line
    seen = 0  # letters of the current line (bit mask)
    has_words = False
    has_pct = False
    err = 0
    i = a
    while True:
        if i >= b:
            if not last or (i > a and cls[buf[i - 1]] == _NL) or (i == a and a > 0):
                break
            c = _NL  # the line feed the last line lacks (or the empty program's line)
        else:
            c = cls[buf[i]]
        if c == _NL:
            if i - ls > max_len:
                err = ERR_LONG
                break
            if write:
                line_start[line0 + n_lines + 1] = i + 1
            if has_words:
                n_wl += 1
                if first_wl < 0:
                    first_wl = n_lines
                last_wl = n_lines
            n_lines += 1
            ls = i + 1
            seen = 0
            has_words = False
            has_pct = False
            i += 1
            if i > b:
                break
            continue
        if c == _BLANK:
            i += 1
            continue
        if c >= 65:  # a letter: its number must follow at once
            let = c - 65
            if has_pct:
                err = ERR_PCT_WORDS
                break
            j = i + 1
            sign = 0  # 1: '+', 2: '-'
            if j < b and (cls[buf[j]] == 11 or cls[buf[j]] == 12):
                sign = cls[buf[j]] - 10
                j += 1
            s = j
            m = 0
            digits = 0
            after = -1  # digits after the point (-1: no point)
            if not write:  # counting: the run's extent only (the write pass checks it)
                while j < b and cls[buf[j]] <= 12:
                    j += 1
                digits = 1
            while write and j < b:
                d = cls[buf[j]]
                if d > 12:
                    break
                if d <= 9:
                    m = m * 10 + d
                    digits += 1
                    if after >= 0:
                        after += 1
                elif d == 10:
                    if after >= 0:
                        err = ERR_POINTS
                        break
                    after = 0
                else:
                    err = ERR_SIGN
                    break
                j += 1
                if j - s > 16:
                    err = ERR_DIGITS
                    break
            if err:
                break
            if j == s:
                if sign:
                    err = ERR_DIGITS
                elif j < b and cls[buf[j]] > _PCT and cls[buf[j]] < 65:
                    err = _outside(cls[buf[j]])  # (as '#' or '[' right after a letter)
                elif j < b and cls[buf[j]] == _PCT:
                    err = ERR_PCT_WORDS
                else:
                    err = ERR_WORD
                break
            if digits == 0:
                err = ERR_POINTS
                break
            if m >= 9007199254740992:  # 2**53
                err = ERR_EXACT
                break
            if not write:  # (the flags are the count pass's)
                bit = 1 << let
                if seen & bit:
                    twice[let] = True
                seen |= bit
                if cls[buf[i + 1]] == 10:
                    point_first[let] = True
                if sign:
                    signed_any[let] = True
            if not has_words:
                if write and detail:
                    word_lines[wl0 + n_wl] = line0 + n_lines
                    first_pos[wl0 + n_wl] = i
                elif not write:
                    first_count[let] += 1
                has_words = True
            if not write:
                cursor[let] += 1
            elif store[let]:
                k = cursor[let]
                w_line[k] = line0 + n_lines
                w_pos[k] = i
                if detail:
                    w_signed[k] = sign != 0
                div = pow10[after] if after > 0 else 1.0
                if sign == 2:
                    div = -div
                w_value[k] = np.float64(m) / div
                cursor[let] += 1
            i = j
            continue
        if c == _OPEN or c == _SEMI:
            j = i + 1
            # (comments may hold any byte but a carriage return, a NUL or a non-ASCII one)
            if c == _OPEN:
                while j < b and buf[j] != 41 and buf[j] != 40 and buf[j] != 10:  # ) ( \n
                    if cls[buf[j]] == _CR or cls[buf[j]] == _BYTE:
                        break
                    j += 1
                if j < b and (cls[buf[j]] == _CR or cls[buf[j]] == _BYTE):
                    err = _outside(cls[buf[j]])
                    i = j
                    break
                if j >= b or buf[j] != 41:
                    err = ERR_PAREN
                    break
                e = j
                j += 1
            else:
                while j < b and buf[j] != 10:
                    if cls[buf[j]] == _CR or cls[buf[j]] == _BYTE:
                        break
                    j += 1
                if j < b and buf[j] != 10:
                    err = _outside(cls[buf[j]])
                    i = j
                    break
                e = j
            if write:
                r = c0 + n_com
                comments[r, 0] = line0 + n_lines
                comments[r, 1] = i - ls + 1
                comments[r, 2] = i + 1
                comments[r, 3] = e
            n_com += 1
            i = j
            continue
        if c == _PCT:
            if has_words:
                err = ERR_PCT_WORDS
                break
            if has_pct:
                err = ERR_PCT_TWO
                break
            has_pct = True
            if write:
                pct[p0 + n_pct] = line0 + n_lines
            n_pct += 1
            i += 1
            continue
        if c == _CLOSE:
            err = ERR_PAREN
        elif c <= 12:
            err = ERR_WORD  # a number without a letter
        else:
            err = _outside(c)
        break
    st[ST_LINES] = n_lines
    st[ST_WORD_LINES] = n_wl
    st[ST_COMMENTS] = n_com
    st[ST_PCT] = n_pct
    st[ST_ERR] = err
    st[ST_ERR_POS] = i
    st[ST_FIRST_WL] = first_wl
    st[ST_LAST_WL] = last_wl
    return st
