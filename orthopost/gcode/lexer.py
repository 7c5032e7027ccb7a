"""Lexer: one source line to a :class:`Line` of words, comments and assignments.

Steps, as RS-274/NGC reads a line:

1. ``/`` as the first non-blank character marks the block for block delete;
   a line holding only ``%`` (and blanks or comments) is a tape marker.
2. Comments ``( ... )`` (no nesting) and ``; ...`` are taken out, with their
   columns; ``(MSG, ...)`` is recognised by the interpreter.
3. Outside comments, blanks are dropped and letters are lower-cased, so
   ``G 1 X 1 0`` reads as ``g1x10``; every remaining character keeps its
   1-based source column, so diagnostics point at the offending word.
4. The condensed text is split into words ``letter value`` (the value may be
   an expression, see :mod:`.expressions`), parameter assignments
   ``#n=value`` / ``#<name>=value``, or one O-word statement.

Values are parsed (compiled) here and evaluated by the interpreter, because
parameters change while the program runs.  The lexer never raises on user
input: problems become ``Line.error``.
"""

from __future__ import annotations

import re

from dataclasses import dataclass, field

from .expressions import ExprError, parse_bracketed, parse_target, parse_value

#: an N word's number: digits, then at most one decimal point and digits
_LINE_NUMBER = re.compile(r"\d+\.?\d*")  # rs274 refuses N.5

__all__ = ["Word", "OWord", "Line", "LexError", "lex_line", "WORD_LETTERS", "O_KEYWORDS"]

#: Letters that start a word (``o`` starts an O-word statement, ``n`` a line number).
WORD_LETTERS = frozenset("abcdefghijklmnpqrstuvwxyz@^")

#: O-word statement keywords.
O_KEYWORDS = ("endrepeat", "endwhile", "continue", "elseif", "endsub", "repeat", "return",
              "endif", "break", "while", "call", "else", "sub", "do", "if")


@dataclass(slots=True)
class Word:
    """A word: lower-case ``letter``, its ``value`` (float or compiled expression)."""

    letter: str
    value: object
    column: int
    text: str


@dataclass(slots=True)
class OWord:
    """An O-word statement: ``o<name> keyword [args]``.

    ``name`` is a lower-case string (``"100"`` for ``O100``, ``"mysub"`` for
    ``O<mysub>``); ``args`` are compiled values (call arguments, or the one
    condition/count/return value).
    """

    name: str
    keyword: str
    args: list
    column: int


@dataclass(slots=True)
class LexError:
    code: str
    message: str
    column: int
    text: str | None = None


@dataclass(slots=True)
class Line:
    """One lexed source line (``number`` is 1-based)."""

    number: int
    text: str = ""  # the source line as written
    block_delete: bool = False
    percent: bool = False
    words: list = field(default_factory=list)
    assignments: list = field(default_factory=list)  # ((kind, key, col), value, col)
    comments: list = field(default_factory=list)  # (text, column)
    oword: OWord | None = None
    error: LexError | None = None

    @property
    def empty(self) -> bool:
        return not (self.words or self.assignments or self.oword or self.error)


def _split(text: str, line: Line):
    """Remove comments and blanks; returns (condensed lower-case text, columns)."""
    if "(" not in text and ";" not in text and ")" not in text:
        cols = [i + 1 for i, c in enumerate(text) if c != " " and c != "\t"]
        return "".join([text[i - 1] for i in cols]).lower(), cols
    chars = []
    cols = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c == "(":
            k = text.find(")", i + 1)
            if k < 0:
                line.error = LexError("GC009", "comment '(' is not closed on this line", i + 1,
                                      text[i:i + 20])
                return None, None
            inner = text[i + 1:k]
            if "(" in inner:
                col = i + 2 + inner.index("(")
                line.error = LexError("GC009", "nested comment: '(' inside a comment", col,
                                      text[i:k + 1])
                return None, None
            line.comments.append((inner, i + 1))
            i = k + 1
            continue
        if c == ";":
            line.comments.append((text[i + 1:], i + 1))
            break
        if c == ")":
            line.error = LexError("GC009", "')' without an opening '('", i + 1, ")")
            return None, None
        if c not in " \t":
            chars.append(c.lower())
            cols.append(i + 1)
        i += 1
    return "".join(chars), cols


def lex_line(text: str, number: int) -> Line:
    """Lex one line of source text (without its line end)."""
    line = Line(number, text)
    stripped = text.lstrip(" \t")
    if stripped.startswith("/"):
        line.block_delete = True
        off = len(text) - len(stripped)
        text = " " * (off + 1) + stripped[1:]
    s, cols = _split(text, line)
    if s is None:
        return line
    if s == "%":
        line.percent = True
        return line
    if not s:
        return line
    try:
        if s[0] == "n":  # a line number may precede an O-word: N10 O100 SUB
            j = 1
            while j < len(s) and (s[j].isdigit() or s[j] == "."):
                j += 1
            if j < len(s) and s[j] == "o":
                s, cols = s[j:], cols[j:]
        if s[0] == "o":
            line.oword = _oword(s, cols)
        else:
            _words(s, cols, line)
    except ExprError as exc:
        code = "GC014" if not exc.message.startswith("bad number") else "GC002"
        line.error = LexError(code, exc.message, exc.column)
    except _WordError as exc:
        line.error = LexError(exc.code, exc.message, exc.column, exc.text)
    except RecursionError:
        line.error = LexError("GC014", "expression nested too deeply", cols[0] if cols else 1)
    return line


class _WordError(Exception):
    def __init__(self, code, message, column, text=None):
        super().__init__(message)
        self.code, self.message, self.column, self.text = code, message, column, text


def _words(s: str, cols, line: Line):
    i, n = 0, len(s)
    while i < n:
        c = s[i]
        col = cols[i]
        if c == "#":
            target, j = parse_target(s, i, cols)
            if j >= n or s[j] != "=":
                raise _WordError("GC014", "parameter reference without '=' outside a word", col,
                                 s[i:j + 1])
            value, k = parse_value(s, j + 1, cols)
            line.assignments.append((target, value, col))
            i = k
            continue
        if c not in WORD_LETTERS:
            if c == "o":
                raise _WordError("GC015", "an O-word must start the line", col, "o")
            raise _WordError("GC001", f"unknown word letter {c.upper()!r}", col, c)
        if c == "n" and not line.words and not line.assignments:
            # line number: digits only (no expressions), kept as a word
            j = i + 1
            while j < n and s[j] in "0123456789.":  # ASCII only: str.isdigit() takes '²'
                j += 1
            digits = s[i + 1:j]
            if j == i + 1:
                raise _WordError("GC002", "N word without a number", col, "n")
            if not _LINE_NUMBER.fullmatch(digits):
                raise _WordError("GC002", f"bad line number N{digits}", col, "n")
            line.words.append(Word("n", float(digits), col, s[i:j]))
            i = j
            continue
        value, j = parse_value(s, i + 1, cols)
        line.words.append(Word(c, value, col, s[i:j]))
        i = j


def _oword(s: str, cols) -> OWord:
    col = cols[0]
    i = 1
    if i < len(s) and s[i] == "<":
        k = s.find(">", i)
        if k < 0:
            raise _WordError("GC015", "O-word name without a closing '>'", col, s)
        name = s[i + 1:k]
        i = k + 1
    else:
        j = i
        while j < len(s) and s[j].isdigit():
            j += 1
        if j == i:
            raise _WordError("GC015", "O-word without a number or <name>", col, s[:8])
        name = str(int(s[i:j]))
        i = j
    for kw in O_KEYWORDS:
        if s.startswith(kw, i):
            break
    else:
        raise _WordError("GC015", f"unknown O-word statement {s[i:i + 10]!r}", _c(cols, i), s)
    i += len(kw)
    args = []
    while i < len(s):
        if s[i] != "[":
            raise _WordError("GC015", f"unexpected {s[i:i + 10]!r} after O-word {kw}",
                             _c(cols, i), s[i:])
        v, i = parse_bracketed(s, i, cols)
        args.append(v)
    if kw in ("while", "if", "elseif", "repeat") and len(args) != 1:
        raise _WordError("GC015", f"O-word {kw} needs one [condition]", col, s)
    if kw in ("return", "endsub") and len(args) > 1:
        raise _WordError("GC015", f"O-word {kw} takes at most one [value]", col, s)
    if kw not in ("while", "if", "elseif", "repeat", "return", "endsub", "call") and args:
        raise _WordError("GC015", f"O-word {kw} takes no arguments", col, s)
    return OWord(name, kw, args, col)


def _c(cols, i):
    return cols[i] if i < len(cols) else cols[-1] + 1
