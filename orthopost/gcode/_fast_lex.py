"""Tokenizer of the fast path: program bytes to word arrays, grouped by letter.

The program text (ASCII) is read as the general lexer reads it, by one
compiled kernel (:mod:`._lex_kernels`, numba) with a *class byte* per
character::

    0..9    digit value          10  '.'        11 '+'   12 '-'
    13      blank (space, tab)
    14 '('  15 ')'  16 ';'  17 '%'  40 anything else ('#' '[' '/' ...: the fast
            path gives up on them outside comments)
    41      carriage return   42  NUL or a byte >= 128 (refused anywhere, comments too:
            such a file is decoded, its CRs converted, for the general interpreter)
    65..90  letter: 65 + its index in LETTER_ORDER   91  line feed

Comments ``( ... )`` (not nested) and ``; ...`` are skipped (and listed),
``%`` markers must stand alone on their line (comments aside), and every word
is a letter right followed by its number ``[+-]? digits [. digits]`` (no blank
inside a word, no letter without a number, no number without a letter).  A
number is read as an exact integer mantissa ``m < 2**53`` and ``m / 10**k``
(k digits after the point), one correctly rounded division, hence
bit-identical to Python's ``float(text)``.

The text is cut into pieces of whole lines (about ``CHUNK_BYTES`` each: the
first line feed after every ``CHUNK_BYTES``; a line longer than
``max_line_length`` across a cut stops the cutting) and the kernel runs twice
over every piece, on ``THREADS`` threads: first counting (words per letter,
lines, comments...), then writing each word straight into its final place,
the words of one letter contiguous and in source order (:attr:`Words.groups`
are views of four flat arrays).  Nothing else is allocated per word.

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
    table[13] = 41
    table[0] = 42
    for b in range(128, 256):
        table[b] = 42
    return bytes(table)


#: Character -> class byte (see the module docstring).
CLASS = _class_table()
_CLASS = np.frombuffer(CLASS, np.uint8)

#: The kernel's error codes (``_lex_kernels.ERR_*``, 1-based) as Bail reasons.
REASONS = (
    "a line longer than max_line_length",
    "unbalanced or nested parentheses",
    "a character outside the subset",
    "a blank inside a word, a letter without a number or a number without a letter",
    "a number with no digits or more than 16 characters",
    "a sign inside a number",
    "a number with two points or no digit",
    "a number beyond 2**53 units of its last digit",
    "a '%' marker on a line with words",
    "more than 64 '%' markers, or two on a line",
    "a carriage return (interpret() takes LF text)",
    "non-ASCII text or a NUL byte",
)
#: At most this many '%' markers (the program end logic looks at a few).
MAX_PERCENT = 64


@dataclass
class Group:
    """The words of one letter, in source order.

    Attributes
    ----------
    line : (k,) int32, 0-based index of each word's line (increasing)
    value : (k,) float64, the numbers as written (program units)
    pos : (k,) int32, 0-based byte offset of each letter in the text (increasing)
    signed : (k,) bool, the number is written with a sign (None: not kept)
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
    counts : (26,) int64, words per letter (stored or not: see ``store`` of
        :func:`tokenize`; a letter not stored has an empty group)
    twice : (26,) bool, some line holds the letter more than once
    point_first : (26,) bool, some word of the letter has a number that starts
        with its point, no sign before it (``N.5``: the general lexer wants a
        digit after N)
    signed_any : (26,) bool, some word of the letter has a signed number
    word_lines : (l,) int32, 0-based lines that have words (increasing)
    first_pos : (l,) int32, byte offset of the first word of each of those lines
    word_line_range : (l, first, last), how many lines have words, the first and
        the last of them (-1: none)
    first_count : (26,) int64, words of each letter that are the first word of
        their line (``first_count[c] == counts[c]``: letter ``c`` is never
        preceded by another word on its line)
    line_start : (n_lines + 1,) int32, byte offset where each line starts
        (the last entry is the text's length plus one)
    comments : list of (line, column, text), every comment in source order
    percent_lines : (p,) int64, 0-based lines that hold only ``%``

    In source order (merged from the groups by byte offset on first use, the
    stored letters only; they may be set, e.g. to None to free them):

    letter : (w,) uint8, the word's letter as a class byte: 65 + index in LETTER_ORDER
    value : (w,) float64, the number as written (program units)
    line : (w,) int32, 0-based index of the word's line
    pos : (w,) int32, 0-based byte offset of the letter in the text
    signed : (w,) bool, the number is written with a sign
    first_word : (l,) int64, index of the first word of each line that has words
    """

    _SOURCE = ("letter", "value", "line", "pos", "signed", "first_word")

    def __init__(self, groups, twice, word_lines, first_pos, line_start, comments,
                 percent_lines, point_first=None, first_count=None, counts=None,
                 signed_any=None, word_line_range=None):
        self.groups = tuple(groups)
        self.counts = np.array([len(g.line) for g in self.groups], np.int64) \
            if counts is None else counts
        self.twice = twice
        self.point_first = np.zeros(len(self.groups), bool) if point_first is None \
            else point_first
        self.signed_any = np.array([g.signed.any() for g in self.groups], bool) \
            if signed_any is None else signed_any
        self.word_lines = word_lines
        self.first_pos = first_pos
        if word_line_range is None:
            word_line_range = (len(word_lines), int(word_lines[0]) if len(word_lines) else -1,
                               int(word_lines[-1]) if len(word_lines) else -1)
        self.word_line_range = word_line_range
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


#: Threads that tokenize pieces at once (the kernel releases the GIL).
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




def tokenize(text, max_line_length: int = 252, store=None, detail: bool = True) -> Words:
    """Split an ASCII program (str, or bytes) into words (see the module docstring).

    ``store`` : (26,) bool or None, the letters whose words are kept in
    :attr:`Words.groups` (None: all); the others are read, checked and counted
    (``counts``, ``twice``, ``point_first``, ``signed_any``, ``first_count``) but
    their groups are empty (the fast path needs nothing else of N words: a
    quarter of the words of typical CAM output).  ``detail=False`` leaves out
    what the fast path does not use: ``Group.signed`` (None; ``signed_any``
    stays), ``word_lines`` and ``first_pos`` (None; ``word_line_range`` stays),
    and so the source-order fields.

    Raises :class:`Bail` for something outside the fast path's syntax (an expression,
    a parameter, a blank inside a word, a malformed number, a nested comment,
    a line longer than ``max_line_length``...).
    """
    from . import _lex_kernels as K
    from ._pages import empty

    if isinstance(text, str) and not text.isascii():  # (O(1) for a str; bytes: the kernel)
        raise Bail("non-ASCII text")
    data = text.encode("ascii") if isinstance(text, str) else bytes(text)
    if len(data) >= 2**31 - 1:
        raise Bail("a text of 2 GiB or more (byte offsets are int32)")
    buf = np.frombuffer(data, np.uint8)
    cut = _cuts(data, CHUNK_BYTES, max_line_length)
    jobs = list(zip(cut[:-1], cut[1:]))
    n_let = len(LETTER_ORDER)
    n_jobs = len(jobs)
    keep = np.ones(n_let, bool) if store is None else np.asarray(store, bool)
    counts = np.zeros((n_jobs, n_let), np.int64)
    twice = np.zeros((n_jobs, n_let), bool)
    point_first = np.zeros((n_jobs, n_let), bool)
    signed_any = np.zeros((n_jobs, n_let), bool)
    first_count = np.zeros((n_jobs, n_let), np.int64)
    e32, ef, eb = np.empty(0, np.int32), np.empty(0), np.empty(0, bool)
    e2 = np.empty((0, 4), np.int64)
    e64 = np.empty(0, np.int64)
    pass_args = {}

    def count(k):
        a, b = jobs[k]
        return K.lex(buf, _CLASS, K.POW10, a, b, b == len(data), max_line_length, False,
                     0, 0, 0, 0, counts[k], twice[k], point_first[k], first_count[k],
                     signed_any[k], keep, detail, e32, ef, e32, eb, e32, e32, e32, e2, e64)

    def write(k):
        a, b = jobs[k]
        line0, wl0, c0, p0 = starts[k].tolist()
        o = pass_args
        return K.lex(buf, _CLASS, K.POW10, a, b, b == len(data), max_line_length, True,
                     line0, wl0, c0, p0, cursor[k], twice[k], point_first[k], first_count[k],
                     signed_any[k], keep, detail, o["line"], o["value"], o["pos"], o["signed"],
                     o["line_start"], o["word_lines"], o["first_pos"], o["comments"], o["pct"])

    def run(fn):
        if THREADS > 1 and n_jobs > 1:
            with ThreadPoolExecutor(THREADS) as ex:
                out = list(ex.map(fn, range(n_jobs)))
        else:
            out = [fn(k) for k in range(n_jobs)]
        stats = np.array(out, np.int64).reshape(n_jobs, 8)
        bad = np.flatnonzero(stats[:, K.ST_ERR])
        if len(bad):
            raise Bail(REASONS[int(stats[bad[0], K.ST_ERR]) - 1])
        return stats

    stats = run(count)
    sizes = stats[:, :4]  # lines, lines with words, comments, '%' markers per piece
    starts = np.cumsum(sizes, axis=0) - sizes
    total = sizes.sum(axis=0)
    if total[3] > MAX_PERCENT:
        raise Bail(REASONS[K.ERR_PCT_TWO - 1])
    all_counts = counts.sum(axis=0)
    counts *= keep  # the layout of the stored letters only
    per_letter = counts.sum(axis=0)
    letter_at = np.cumsum(per_letter) - per_letter  # start of each letter in the flat arrays
    cursor = letter_at + (np.cumsum(counts, axis=0) - counts)  # (pieces, letters)
    n_words = int(per_letter.sum())
    o = pass_args
    o["line"] = empty(n_words, np.int32)
    o["value"] = empty(n_words)
    o["pos"] = empty(n_words, np.int32)
    o["signed"] = empty(n_words if detail else 0, bool)
    o["line_start"] = empty(int(total[0]) + 1, np.int32)
    o["line_start"][0] = 0
    o["word_lines"] = empty(int(total[1]) if detail else 0, np.int32)
    o["first_pos"] = empty(int(total[1]) if detail else 0, np.int32)
    o["comments"] = np.empty((int(total[2]), 4), np.int64)
    o["pct"] = np.empty(int(total[3]), np.int64)
    run(write)
    groups = [Group(o["line"][s:s + m], o["value"][s:s + m], o["pos"][s:s + m],
                    o["signed"][s:s + m] if detail else None)
              for s, m in zip(letter_at.tolist(), per_letter.tolist())]
    with_words = np.flatnonzero(stats[:, K.ST_FIRST_WL] >= 0)
    word_line_range = (int(total[1]), -1, -1) if not len(with_words) else (
        int(total[1]), int(starts[with_words[0], 0] + stats[with_words[0], K.ST_FIRST_WL]),
        int(starts[with_words[-1], 0] + stats[with_words[-1], K.ST_LAST_WL]))
    if isinstance(text, str):
        comments = [(ln, col, text[t0:t1]) for ln, col, t0, t1 in o["comments"].tolist()]
    else:
        comments = [(ln, col, data[t0:t1].decode("ascii"))
                    for ln, col, t0, t1 in o["comments"].tolist()]
    return Words(groups, twice.any(axis=0), o["word_lines"] if detail else None,
                 o["first_pos"] if detail else None, o["line_start"], comments, o["pct"],
                 point_first.any(axis=0), first_count.sum(axis=0), all_counts,
                 signed_any.any(axis=0), word_line_range)
