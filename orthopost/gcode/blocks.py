"""Reading a block: evaluated words -> :class:`Block`, with the word checks.

Checks (each a :class:`BlockError` carrying a diagnostic code and the column
of the offending word): unknown letters and codes (GC001), bad numbers
(GC002), a letter twice (GC003), two codes of one modal group (GC004),
unsupported codes and letters (GC005).
"""

from __future__ import annotations

import math

from .modal import G_GROUPS, G_UNSUPPORTED, LETTERS_UNSUPPORTED, M_GROUPS, M_UNSUPPORTED, g_name

__all__ = ["Block", "BlockError", "read_block", "AXES"]

AXES = ("x", "y", "z")
_INTEGER_LETTERS = frozenset("hlt")


class BlockError(Exception):
    """A block is rejected: ``code`` (diagnostics table), message, column."""

    def __init__(self, code, message, column=None, text=None):
        super().__init__(message)
        self.code, self.message, self.column, self.text = code, message, column, text


class Block:
    """One block's words, grouped.

    ``g``: modal group -> (code x 10, column); ``m``: group -> (code, column);
    ``w``: letter -> (value, column) for every other letter; ``line``.
    """

    __slots__ = ("g", "m", "w", "line", "motion_col", "first_col")

    def __init__(self, line):
        self.g: dict[int, tuple[int, int]] = {}
        self.m: dict[int, tuple[int, int]] = {}
        self.w: dict[str, tuple[float, int]] = {}
        self.line = line
        self.motion_col = None
        self.first_col = None

    def has_axes(self) -> bool:
        w = self.w
        return "x" in w or "y" in w or "z" in w

    def axis_col(self):
        cols = [self.w[a][1] for a in AXES if a in self.w]
        return min(cols) if cols else None


def _integer(v, letter, col):
    n = round(v)
    if abs(v - n) > 1e-4:
        raise BlockError("GC002", f"{letter.upper()} needs an integer, got {v:g}", col)
    return int(n)


def read_block(values, line) -> Block:
    """Group ``values`` ((letter, value, column) in source order) into a Block."""
    b = Block(line)
    for letter, v, col in values:
        if b.first_col is None:
            b.first_col = col
        if not math.isfinite(v):
            raise BlockError("GC002", f"{letter.upper()} value is not a finite number", col,
                             letter.upper())
        if letter == "n":
            continue
        if letter == "g":
            code = round(v * 10)
            if abs(v * 10 - code) > 1e-6 or code < 0:
                raise BlockError("GC001", f"G{v:g} is not a G code", col, f"G{v:g}")
            if code in G_UNSUPPORTED:
                raise BlockError("GC005", f"{G_UNSUPPORTED[code]} ({g_name(code)}) is not supported",
                                 col, g_name(code))
            group = G_GROUPS.get(code)
            if group is None:
                raise BlockError("GC001", f"unknown G code {g_name(code)}", col, g_name(code))
            if group in b.g:
                other = g_name(b.g[group][0])
                if group == 0:
                    raise BlockError("GC004", f"{g_name(code)} and {other} are both non-modal "
                                     "codes (group 0); one per block", col, g_name(code))
                raise BlockError("GC004", f"{g_name(code)} and {other} are in the same modal "
                                 f"group ({group})", col, g_name(code))
            b.g[group] = (code, col)
            if group == 1:
                b.motion_col = col
            continue
        if letter == "m":
            code = _integer(v, "m", col)
            if code in M_UNSUPPORTED or 100 <= code <= 199:
                why = M_UNSUPPORTED.get(code, f"M{code} user-defined M code")
                raise BlockError("GC005", f"{why} is not supported", col, f"M{code}")
            group = M_GROUPS.get(code)
            if group is None:
                raise BlockError("GC001", f"unknown M code M{code}", col, f"M{code}")
            if group in b.m:
                raise BlockError("GC004", f"M{code} and M{b.m[group][0]} are in the same modal "
                                 f"group ({group})", col, f"M{code}")
            b.m[group] = (code, col)
            continue
        if letter in LETTERS_UNSUPPORTED:
            raise BlockError("GC005", f"{LETTERS_UNSUPPORTED[letter]} is not supported "
                             "(3-axis machine)", col, letter.upper())
        if letter in b.w:
            raise BlockError("GC003", f"{letter.upper()} word appears twice in the block", col,
                             letter.upper())
        if letter in _INTEGER_LETTERS:
            v = float(_integer(v, letter, col))
        b.w[letter] = (v, col)
    return b
