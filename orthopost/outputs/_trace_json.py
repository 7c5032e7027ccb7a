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

Rows are rendered by a compiled kernel (``_trace_kernels.render_rows``, numba)
straight into the output buffer: the template's literal bytes, then each hole's
value formatted in place, a row at a time, so a float costs a few tens of
nanoseconds and no intermediate arrays are made.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Hole", "Template", "FLOAT_WIDTH"]

FLOAT_WIDTH = 17
_SPACE = ord(" ")
#: hole kind -> the kernel's kind code (see ``_trace_kernels``)
_KIND = {"f": 0, "i": 1, "b": 2, "t": 3}


@dataclass(frozen=True)
class Hole:
    """A typed hole in a template: ``kind`` is ``"f"`` (float), ``"i"`` (int, ``width``
    1..16 bytes), ``"b"`` (bool) or ``"t"`` (8-byte little-endian time).

    ``omit_nonfinite`` (floats): where the value is NaN or infinite, the whole
    member -- its comma, name and value -- is blanked with spaces, so the field
    is absent instead of ``null``.  That keeps ``"type": "number"`` in the
    schema (Foxglove's schema reader takes one type per field, no ``null``).
    The hole must not be the object's first member.
    """

    kind: str
    width: int = 0
    omit_nonfinite: bool = False

    def __post_init__(self):
        if self.kind not in _KIND:
            raise ValueError(f"unknown hole kind {self.kind!r}")
        if self.kind == "i" and not 1 <= self.width <= 16:
            raise ValueError("integer holes are 1 to 16 bytes wide")

    @property
    def size(self) -> int:
        return {"f": FLOAT_WIDTH, "b": 5, "t": 8}.get(self.kind, self.width)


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
        background = bytearray()
        kind, pos, width, omit_lo, omit_hi = [], [], [], [], []
        last_literal = b""
        for p in self.parts:
            if not isinstance(p, Hole):
                last_literal = _bytes(p)
                background += last_literal
                continue
            lo = hi = -1
            if p.omit_nonfinite:
                comma = last_literal.rfind(b",")
                if p.kind != "f" or comma < 0:
                    raise ValueError("an omittable hole must be a float after a ',\"name\":' literal")
                lo, hi = len(background) - len(last_literal) + comma, len(background) + p.size
            kind.append(_KIND[p.kind])
            pos.append(len(background))
            width.append(p.size)
            omit_lo.append(lo)
            omit_hi.append(hi)
            background += b" " * p.size
            last_literal = b""
        self._background = np.frombuffer(bytes(background), dtype=np.uint8)
        self._kind, self._pos, self._width, self._omit_lo, self._omit_hi = (
            np.array(a, dtype=np.int64) for a in (kind, pos, width, omit_lo, omit_hi))
        self._float = self._kind == 0

    def render(self, columns, out: np.ndarray | None = None) -> np.ndarray:
        """``columns``: one (n,) array per hole, in order -> (n, width) uint8, each row one
        rendering of the template.

        ``out``, if given, is a C-contiguous (n, width) uint8 array to render into.
        """
        columns = list(columns)
        n = self._check(columns)
        if out is None:
            out = np.empty((n, self.width), dtype=np.uint8)
        elif out.shape != (n, self.width) or out.dtype != np.uint8 or not out.flags.c_contiguous:
            raise ValueError(f"out must be C-contiguous ({n}, {self.width}) uint8, got {out.shape} {out.dtype}")
        self._render(out.reshape(-1), np.arange(n, dtype=np.int64) * self.width, columns, n)
        return out

    def render_at(self, buf: np.ndarray, offsets: np.ndarray, columns) -> None:
        """Render row ``r`` into ``buf[offsets[r]:offsets[r] + width]`` (``buf``: (bytes,)
        uint8; ``offsets``: (n,) int, rows that do not overlap and fit in ``buf``)."""
        columns = list(columns)
        n = self._check(columns)
        offsets = np.ascontiguousarray(offsets, dtype=np.int64)
        if len(offsets) != n:
            raise ValueError(f"{len(offsets)} offsets for {n} rows")
        if n and (int(offsets.min()) < 0 or int(offsets.max()) + self.width > len(buf)):
            raise ValueError("a row does not fit in the buffer")
        self._render(buf, offsets, columns, n)

    def _check(self, columns) -> int:
        if len(columns) != len(self.holes):
            raise ValueError(f"template has {len(self.holes)} holes, got {len(columns)} columns")
        n = len(columns[0]) if columns else 0
        for c in columns:
            if len(c) != n:
                raise ValueError(f"column of length {len(c)}, expected {n}")
        return n

    def render_matrix_at(self, buf: np.ndarray, offsets: np.ndarray, fcols: np.ndarray,
                         icols: np.ndarray, col) -> None:
        """Like :meth:`render_at`, the values given as matrices: ``fcols`` (n, nf) float64
        and ``icols`` (n, ni) int64 (bools as 0/1), hole ``k`` taking column ``col[k]``
        of the matrix of its kind (floats from ``fcols``, every other kind from ``icols``)."""
        col = np.asarray(col, dtype=np.int64)
        n = len(offsets)
        if len(col) != len(self.holes):
            raise ValueError(f"template has {len(self.holes)} holes, got {len(col)} columns")
        fcols = np.ascontiguousarray(fcols, dtype=np.float64)
        icols = np.ascontiguousarray(icols, dtype=np.int64)
        if (fcols.ndim != 2 or icols.ndim != 2 or len(fcols) != n or len(icols) != n
                or (col >= np.where(self._float, fcols.shape[1], icols.shape[1])).any() or (col < 0).any()):
            raise ValueError("matrices do not match the rows and holes")
        offsets = np.ascontiguousarray(offsets, dtype=np.int64)
        if n and (int(offsets.min()) < 0 or int(offsets.max()) + self.width > len(buf)):
            raise ValueError("a row does not fit in the buffer")
        self._render_matrix(buf, offsets, fcols, icols, col)

    def _render(self, buf, offsets, columns, n) -> None:
        if n == 0:
            return
        # each distinct column (the same array object) once, floats and integers apart
        col = np.empty(len(columns), dtype=np.int64)
        slots: tuple[dict, dict] = ({}, {})
        for k, c in enumerate(columns):
            table = slots[0 if self._float[k] else 1]
            col[k] = table.setdefault(id(c), len(table))
        # row-major: a row's values are together, read in one sweep
        fcols = np.empty((n, len(slots[0])), dtype=np.float64)
        icols = np.empty((n, len(slots[1])), dtype=np.int64)
        done = set()
        for k, c in enumerate(columns):
            if (self._float[k], col[k]) not in done:
                done.add((self._float[k], col[k]))
                (fcols if self._float[k] else icols)[:, col[k]] = c
        self._render_matrix(buf, offsets, fcols, icols, col)

    def _render_matrix(self, buf, offsets, fcols, icols, col) -> None:
        from ._trace_kernels import INT_TOO_LARGE, render_rows

        if len(offsets) == 0:
            return
        # a hole with the value and format of an earlier one copies its bytes
        same = np.full(len(col), -1, dtype=np.int64)
        first: dict = {}
        for k in range(len(col)):
            if self._omit_lo[k] < 0:
                key = (int(self._kind[k]), int(self._width[k]), bool(self._float[k]), int(col[k]))
                if key in first:
                    same[k] = first[key]
                else:
                    first[key] = int(self._pos[k])
        # holes in the order: floats, then the other kinds, then the copies (after the
        # holes they copy): the kernel's branches on the kind then hardly ever change
        order = np.lexsort((self._kind, same >= 0))
        status = render_rows(buf, offsets, self._background, self._kind[order], self._pos[order], col[order],
                             self._width[order], self._omit_lo[order], self._omit_hi[order], same[order],
                             fcols, fcols.view(np.int64), icols)
        if status == INT_TOO_LARGE:
            raise ValueError("integer too large for the trace's JSON formatter")
        if status:
            raise ValueError("integer does not fit its hole")


def _bytes(p) -> bytes:
    return p.encode() if isinstance(p, str) else bytes(p)
