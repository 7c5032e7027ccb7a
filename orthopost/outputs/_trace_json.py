"""Vectorized JSON: one fixed-width JSON object per row of a set of arrays.

The trace writes hundreds of thousands of small JSON messages.  Calling
``json.dumps`` once per message costs ~10 µs each; here a message *template*
(literal text with typed holes) is rendered for all rows at once into an
``(n, width)`` uint8 array, each row one complete JSON document:

    {"t": 1.234500000e+000,"line":42        ,"ok":true }

JSON allows whitespace around every value, so holes are padded with spaces to
a fixed width; that is what makes the layout a plain 2-D array.

Number formats (every one valid JSON, RFC 8259):

* float: 10 significant digits in scientific form ``±d.ddddddddde±XXX``
  (17 bytes; a space stands for the ``+`` sign of the mantissa, which JSON does
  not allow).  Relative rounding error <= 5e-10.  NaN and ±inf become ``null``
  (JSON has neither) -- or, in an ``omit_nonfinite`` hole, the member is left
  out; magnitudes below 1e-300 are written as 0 (there are no
  such quantities in a trace; it keeps the power-of-ten table exact).
* int: decimal, right-aligned, padded with leading spaces to the hole width.
* bool: ``true`` / ``false``.
* time (``"t"``): not JSON -- an 8-byte little-endian unsigned integer, for the
  binary log/publish times of the MCAP Message record headers a template may
  carry (literal parts may be ``bytes`` for the rest of those headers).

Digits come from lookup tables (five digits per gather), not from Python string
formatting, so a float costs a few tens of nanoseconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Hole", "Template", "FLOAT_WIDTH"]

FLOAT_WIDTH = 17
#: rows rendered into at once (bytes): small enough to stay in a core's cache
_SLAB_BYTES = 512 << 10
#: floats formatted at once
_FLOAT_SLAB = 16384
_SIG = 10  # significant digits of a float

#: row k: the five ASCII digits of k (00000 .. 99999)
_DIGITS5 = np.frombuffer(b"".join(b"%05d" % k for k in range(100_000)), dtype=np.uint8).reshape(-1, 5)
#: exponents: 10**e for e in [-300, 308], exact to the nearest double
_POW10 = np.array([float(f"1e{e}") for e in range(-300, 309)])
_LOG10_2 = np.log10(2.0)
#: the float's 17 bytes: sign, "d.dddd", "ddddd", "e±XXX"
_FLOAT_REC = np.dtype([("sign", "u1"), ("hi", "V6"), ("lo", "V5"), ("exp", "V5")])
_MANT_HI = np.frombuffer(b"".join(b"%d.%04d" % divmod(k, 10_000) for k in range(100_000)), dtype="V6")
_DIGITS5_V = np.frombuffer(b"".join(b"%05d" % k for k in range(100_000)), dtype="V5")
_EXP = np.frombuffer(b"".join(b"e%+04d" % k for k in range(-300, 309)), dtype="V5")
_SPACE, _MINUS, _PLUS = ord(" "), ord("-"), ord("+")
#: integer digit rows: 0..99999 zero-padded, then 0..99999 with leading blanks, then a blank row
_SPACED = 100_000
_BLANK_ROW = 200_000
_INT_TABLE = np.concatenate([
    _DIGITS5,
    np.frombuffer(b"".join(b"%5d" % k for k in range(100_000)), dtype=np.uint8).reshape(-1, 5),
    np.full((1, 5), ord(" "), dtype=np.uint8)])
_INT_POW10 = np.array([10 ** k for k in range(1, 16)], dtype=np.int64)  # ndig = count of these <= a, + 1
_NULL_F = np.frombuffer(b" " * (FLOAT_WIDTH - 4) + b"null", dtype=np.uint8)


def _format_floats(v: np.ndarray) -> np.ndarray:
    """(n,) float64 -> (n, 17) uint8 ASCII, see the module docstring."""
    v = np.asarray(v, dtype=np.float64)
    if len(v) <= _FLOAT_SLAB:
        return _format_float_slab(v)
    # a slab at a time: the ~20 temporaries of a slab stay in the cache
    out = np.empty((len(v), FLOAT_WIDTH), dtype=np.uint8)
    for a in range(0, len(v), _FLOAT_SLAB):
        out[a:a + _FLOAT_SLAB] = _format_float_slab(v[a:a + _FLOAT_SLAB])
    return out


def _format_float_slab(v: np.ndarray) -> np.ndarray:
    n = v.shape[0]
    finite = np.isfinite(v)
    a = np.abs(v)
    a[~finite | (a < 1e-300)] = 0.0
    # decimal exponent: floor(log10 a) from the exact binary exponent; the
    # estimate is low by at most one, fixed by one comparison
    _, e2 = np.frexp(a)
    e = np.floor((e2 - 1) * _LOG10_2).astype(np.int64)
    np.clip(e, -300, 308, out=e)
    m = a / np.take(_POW10, e + 300)
    big = m >= 10.0
    m *= np.where(big, 0.1, 1.0)  # x * 1.0 == x: the same values as scaling only where big
    e += big
    q = np.rint(m * 1e9).astype(np.int64)
    carry = q >= 10 ** _SIG  # 9.9999999996 rounds up to 10.000000000
    if carry.any():
        q[carry] //= 10
        e[carry] += 1
    e[a == 0.0] = 0
    g_hi = q // 100_000
    out = np.empty(n, dtype=_FLOAT_REC)
    neg = np.signbit(v) & (a != 0.0)
    out["sign"] = neg.view(np.uint8) * np.uint8(_MINUS - _SPACE) + np.uint8(_SPACE)
    out["hi"] = np.take(_MANT_HI, g_hi)
    out["lo"] = np.take(_DIGITS5_V, q - g_hi * 100_000)
    out["exp"] = np.take(_EXP, np.clip(e, -300, 308) + 300)
    out = out.view(np.uint8).reshape(n, FLOAT_WIDTH)
    if not finite.all():
        out[~finite] = _NULL_F
    return out


def _format_ints(v: np.ndarray, width: int) -> np.ndarray:
    """(n,) integers -> (n, width) uint8 ASCII, right-aligned, space-padded (width <= 16)."""
    if not 1 <= width <= 16:
        raise ValueError("integer holes are 1 to 16 bytes wide")
    v = np.asarray(v, dtype=np.int64)
    n = v.shape[0]
    neg = v < 0
    a = np.abs(v)
    if n and int(a.max()) >= 10 ** 15:
        raise ValueError("integer too large for the trace's JSON formatter")
    # three groups of five digits; a group above the leading digit is blank,
    # the leading group has its leading zeros blanked, lower groups keep them
    g2 = a // 10 ** 10
    rest = a - g2 * 10 ** 10
    g1 = rest // 10 ** 5
    g0 = rest - g1 * 10 ** 5
    z2 = g2 == 0
    z21 = z2 & (g1 == 0)
    idx2 = np.where(z2, _BLANK_ROW, g2 + _SPACED)
    idx1 = np.where(z21, _BLANK_ROW, np.where(z2, g1 + _SPACED, g1))
    idx0 = np.where(z21, g0 + _SPACED, g0)
    buf = np.empty((n, 16), dtype=np.uint8)
    buf[:, 0] = _SPACE
    buf[:, 1:6] = np.take(_INT_TABLE, idx2, axis=0)
    buf[:, 6:11] = np.take(_INT_TABLE, idx1, axis=0)
    buf[:, 11:16] = np.take(_INT_TABLE, idx0, axis=0)
    ndig = np.searchsorted(_INT_POW10, a, side="right") + 1
    if n and int((ndig + neg).max()) > width:
        raise ValueError(f"integer does not fit a {width}-byte hole")
    if neg.any():
        rows = np.nonzero(neg)[0]
        buf[rows, 15 - ndig[rows]] = _MINUS
    return buf[:, 16 - width:]


def _format_bools(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=bool)
    table = np.frombuffer(b"falsetrue ", dtype=np.uint8).reshape(2, 5)
    return table[v.astype(np.intp)]


@dataclass(frozen=True)
class Hole:
    """A typed hole in a template: ``kind`` is ``"f"`` (float), ``"i"`` (int) or ``"b"`` (bool).

    ``omit_nonfinite`` (floats): where the value is NaN or infinite, the whole
    member -- its comma, name and value -- is blanked with spaces, so the field
    is absent instead of ``null``.  That keeps ``"type": "number"`` in the
    schema (Foxglove's schema reader takes one type per field, no ``null``).
    The hole must not be the object's first member.
    """

    kind: str
    width: int = 0
    omit_nonfinite: bool = False

    def render(self, values: np.ndarray) -> np.ndarray:
        if self.kind == "f":
            return _format_floats(values)
        if self.kind == "i":
            return _format_ints(values, self.width)
        if self.kind == "b":
            return _format_bools(values)
        if self.kind == "t":
            return _format_times(values)
        raise ValueError(f"unknown hole kind {self.kind!r}")

    @property
    def size(self) -> int:
        return {"f": FLOAT_WIDTH, "b": 5, "t": 8}.get(self.kind, self.width)


def _format_times(v: np.ndarray) -> np.ndarray:
    """(n,) int64 ns -> (n, 8) uint8, little-endian unsigned."""
    v = np.ascontiguousarray(v, dtype="<u8")
    return v.view(np.uint8).reshape(len(v), 8)


_FORMAT = {"f": (np.float64, _format_floats), "b": (bool, _format_bools), "t": (np.int64, _format_times)}


class Template:
    """Literal text with holes; :meth:`render` fills every row at once.

    Parameters
    ----------
    parts : sequence of ``str`` (literal JSON text), ``bytes`` (literal bytes)
        and :class:`Hole`
    """

    def __init__(self, parts):
        self.parts = tuple(parts)
        self.holes = tuple(p for p in self.parts if isinstance(p, Hole))
        self.width = sum(p.size if isinstance(p, Hole) else len(_bytes(p)) for p in self.parts)
        # literal runs and hole positions, holes grouped by (kind, width)
        self._literals, groups, pos, k = [], {}, 0, 0
        self._omit = []  # (hole index, first byte to blank, end of the hole)
        last_literal = b""
        for p in self.parts:
            if not isinstance(p, Hole):
                b = np.frombuffer(_bytes(p), dtype=np.uint8)
                if len(b):
                    self._literals.append((pos, b))
                last_literal = _bytes(p)
                pos += len(b)
            else:
                if p.omit_nonfinite:
                    comma = last_literal.rfind(b",")
                    if p.kind != "f" or comma < 0:
                        raise ValueError("an omittable hole must be a float after a ',\"name\":' literal")
                    self._omit.append((k, pos - len(last_literal) + comma, pos + p.size))
                groups.setdefault((p.kind, p.size), []).append((k, pos))
                pos += p.size
                k += 1
                last_literal = b""
        self._groups = [(kind, width, holes) for (kind, width), holes in groups.items()]
        self._background = np.zeros(self.width, dtype=np.uint8)
        for pos, lit in self._literals:
            self._background[pos:pos + len(lit)] = lit

    def render(self, columns, out: np.ndarray | None = None) -> np.ndarray:
        """``columns``: one (n,) array per hole, in order -> (n, width) uint8.

        Holes of one kind are formatted together (one call over all their
        values), so the per-call cost of numpy is paid once per kind, not per
        hole; a column passed for several holes (the same array object) is
        formatted once.  ``out``, if given, is an (n, width) uint8 array (a view
        into a larger buffer is fine) to render into.
        """
        columns = list(columns)
        if len(columns) != len(self.holes):
            raise ValueError(f"template has {len(self.holes)} holes, got {len(columns)} columns")
        n = len(columns[0]) if columns else 0
        for c in columns:
            if len(c) != n:
                raise ValueError(f"column of length {len(c)}, expected {n}")
        if out is None:
            out = np.empty((n, self.width), dtype=np.uint8)
        elif out.shape != (n, self.width) or out.dtype != np.uint8:
            raise ValueError(f"out must be ({n}, {self.width}) uint8, got {out.shape} {out.dtype}")
        if n == 0:
            return out
        blocks = []
        for kind, width, holes in self._groups:
            # each distinct column once
            slot: dict[int, int] = {}
            unique = []
            for k, _ in holes:
                if id(columns[k]) not in slot:
                    slot[id(columns[k])] = len(unique)
                    unique.append(columns[k])
            if kind == "i":
                dtype, fmt = np.int64, lambda v, width=width: _format_ints(v, width)
            else:
                dtype, fmt = _FORMAT[kind]
            if len(unique) == 1:
                values = np.asarray(unique[0], dtype=dtype)
            else:
                values = np.empty((n, len(unique)), dtype=dtype)
                for j, c in enumerate(unique):
                    values[:, j] = c
            block = fmt(values.reshape(-1)).reshape(n, len(unique), -1)
            blocks.append((block, [(pos, slot[id(columns[k])]) for k, pos in holes]))
        # scatter the formatted values into the rows a slab of rows at a time, so
        # the rows being written stay in the cache
        slab = max(1, _SLAB_BYTES // max(self.width, 1))
        for a in range(0, n, slab):
            rows = out[a:a + slab]
            rows[:] = self._background  # every literal at once; holes are overwritten below
            for block, places in blocks:
                part = block[a:a + slab]
                w = part.shape[2]
                for pos, j in places:
                    rows[:, pos:pos + w] = part[:, j]
        for k, start, end in self._omit:
            bad = ~np.isfinite(np.asarray(columns[k], dtype=np.float64))
            if bad.any():
                out[bad, start:end] = _SPACE
        return out


def _bytes(p) -> bytes:
    return p.encode() if isinstance(p, str) else bytes(p)
