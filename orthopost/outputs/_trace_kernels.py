"""Compiled kernels of the trace: JSON rows rendered straight into a byte buffer.

Imported lazily (``orthopost._jit`` rules): only writing a trace compiles or loads
them.  The number formats are those of :mod:`orthopost.outputs._trace_json`
(whose docstring is the specification); the float formatter performs exactly
the floating-point operations of the numpy formatter it replaced (the same
division by a power of ten, the same scaling and round-half-even), so every
digit is the same as before.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel

#: hole kinds of a compiled template
FLOAT, INT, BOOL, TIME = 0, 1, 2, 3
#: kernel status codes (0: every row rendered)
OK, INT_TOO_LARGE, INT_TOO_WIDE = 0, 1, 2

_LOG10_2 = math.log10(2.0)
#: 10**e for e in [-300, 308], each the double nearest to it (as Python's float("1e<e>"))
POW10 = np.array([float(f"1e{e}") for e in range(-300, 309)])
#: biased binary exponent E of a double (a = 1.f * 2**(E - 1023)) -> the first estimate of
#: floor(log10 a), the numpy formatter's ``floor((e2 - 1) * log10(2))`` with e2 = E - 1022
#: (math.frexp's exponent), clipped to the range of POW10; it is low by at most one
_E10 = np.clip(np.floor((np.arange(2048) - 1022 - 1) * _LOG10_2), -300, 308).astype(np.int64)
#: "00" .. "99"
_PAIRS = np.frombuffer(b"".join(b"%02d" % k for k in range(100)), dtype=np.uint8).copy()


@kernel
def _put_int(out, p, v, width):
    """Write integer ``v`` right-aligned in ``width`` bytes at ``out[p]``; returns a status code."""
    if v <= -1_000_000_000_000_000 or v >= 1_000_000_000_000_000:
        return 1
    neg = 1 if v < 0 else 0
    a = np.uint64(-v if v < 0 else v)
    ndig = 1
    t = a // np.uint64(10)
    while t > np.uint64(0):
        ndig += 1
        t //= np.uint64(10)
    if ndig + neg > width:
        return 2
    end = p + width
    for k in range(ndig):
        out[end - 1 - k] = 48 + a % np.uint64(10)
        a //= np.uint64(10)
    lead = width - ndig - neg
    for k in range(lead):
        out[p + k] = 32
    if neg:
        out[p + lead] = 45
    return 0


@kernel
def render_rows(out, offsets, background, kind, pos, col, width, omit_lo, omit_hi,
                fcols, fbits, icols):
    """Render one template for ``n`` rows into ``out`` at ``offsets``.

    Parameters
    ----------
    out : (bytes,) uint8, written at ``offsets[r] .. offsets[r] + len(background)``
    offsets : (n,) int64, where each row starts
    background : (w,) uint8, the template's literal bytes (holes' bytes anything)
    kind, pos, col, width : (h,) int64 per hole: kind (FLOAT, INT, BOOL, TIME),
        byte position in the row, column (a row of ``fcols`` for floats, of
        ``icols`` otherwise), width in bytes
    omit_lo, omit_hi : (h,) int64, the bytes blanked when a float is not finite
        (its comma, name and value), or -1 where the member always stays
    fcols : (n, nf) float64, and ``fbits`` the same viewed as int64; icols : (n, ni) int64 (bools as 0/1, times as ns)

    Returns
    -------
    int: 0, or the status (INT_TOO_LARGE, INT_TOO_WIDE) of the first integer that
    does not fit, after which the rows are incomplete
    """
    n = offsets.shape[0]
    w = background.shape[0]
    nh = kind.shape[0]
    for r in range(n):
        base = offsets[r]
        o = out[base:base + w]  # a view: the copy below compiles to a vector loop
        for k in range(w):
            o[k] = background[k]
        for h in range(nh):
            p = pos[h]
            kd = kind[h]
            if kd == 0:
                # a float: 17 bytes, "±d.ddddddddde±XXX" (a space for +); written here
                # rather than in a helper, which numba would not inline
                v = fcols[r, col[h]]
                if not math.isfinite(v):
                    if omit_lo[h] >= 0:  # the member is left out
                        for k in range(omit_lo[h], omit_hi[h]):
                            o[k] = 32
                    else:
                        for k in range(13):
                            o[p + k] = 32
                        o[p + 13] = 110  # null
                        o[p + 14] = 117
                        o[p + 15] = 108
                        o[p + 16] = 108
                    continue
                a = abs(v)
                bits = fbits[r, col[h]]
                if a < 1e-300:  # written as 0 (no such quantities in a trace)
                    a = 0.0
                    bits = 0
                # the decimal exponent: the estimate from the binary exponent (for 0 any
                # value in range does), fixed by one comparison; the operations and so
                # the digits are the numpy formatter's, branch-free where the digits
                # decide (such branches are mispredicted half the time)
                e = _E10[(bits >> 52) & 0x7FF]
                m = a / POW10[e + 300]
                big = m >= 10.0
                m = m * (0.1 if big else 1.0)  # m * 1.0 == m
                e += big
                x = m * 1e9
                fx = math.floor(x)  # round half to even, as np.rint (x - fx is exact)
                d = x - fx
                q = np.uint64(fx)
                q += np.uint64(d > 0.5) | (np.uint64(d == 0.5) & q & np.uint64(1))
                if q >= np.uint64(10_000_000_000):  # 9.9999999996 rounds up to 10.000000000
                    q //= np.uint64(10)
                    e += 1
                if a == 0.0:
                    e = 0
                o[p] = 32 + 13 * ((v < 0.0) & (a != 0.0))
                for k in range(4):  # the last eight digits in pairs, then two
                    dd = q % np.uint64(100)
                    q //= np.uint64(100)
                    o[p + 10 - 2 * k] = _PAIRS[2 * dd]
                    o[p + 11 - 2 * k] = _PAIRS[2 * dd + 1]
                o[p + 3] = 48 + q % np.uint64(10)
                o[p + 1] = 48 + q // np.uint64(10)
                o[p + 2] = 46  # .
                e = min(max(e, -300), 308)
                o[p + 12] = 101  # e
                o[p + 13] = 43 + 2 * (e < 0)
                e = abs(e)
                o[p + 14] = 48 + e // 100
                o[p + 15] = _PAIRS[2 * (e % 100)]
                o[p + 16] = _PAIRS[2 * (e % 100) + 1]
            elif kd == 1:
                status = _put_int(o, p, icols[r, col[h]], width[h])
                if status != 0:
                    return status
            elif kd == 2:
                if icols[r, col[h]] != 0:
                    o[p] = 116  # true
                    o[p + 1] = 114
                    o[p + 2] = 117
                    o[p + 3] = 101
                    o[p + 4] = 32
                else:
                    o[p] = 102  # false
                    o[p + 1] = 97
                    o[p + 2] = 108
                    o[p + 3] = 115
                    o[p + 4] = 101
            else:
                t = icols[r, col[h]]
                for k in range(8):
                    o[p + k] = (t >> (8 * k)) & 0xFF
    return 0
