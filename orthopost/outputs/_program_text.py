"""Compiled kernels of the joint-space program's text: the motion lines written into a
byte buffer, and the plain motion lines read back (numba, :mod:`orthopost._jit`).

Imported lazily by :mod:`orthopost.outputs.program` and :mod:`orthopost.outputs.replay`.

Writing (:func:`format_motion`) follows ``program._motion_text``'s integer arithmetic,
which reproduces ``'%.{p}f'`` and ``'%.10g'`` (positional) byte for byte away from a
rounding tie; a line with a number it cannot be sure of is left out (``ok`` False) for
the ``%`` formatting.  Reading (:func:`read_plain`) is independent of the writer: it
scans the text's bytes, and reads a number only when ``float`` would give the same
double by one correctly rounded division (at most 15 digits and 22 decimals: the
digits and ``10**decimals`` are exact doubles); anything else leaves its line to the
general word loop.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel
from ._program_kernels import entry, inline

#: 10**k, k = 0..22: exact doubles; and as int64, k = 0..18
P10F = 10.0 ** np.arange(23)
P10I = 10 ** np.arange(19, dtype=np.int64)
#: 10**k, k = -4..10, the doubles nearest (the F word's first guess of its exponent)
P10S = 10.0 ** np.arange(-4, 11)


@inline
def _ndigits(v):
    """Decimal digits of ``v`` >= 0 (1 for 0), by comparisons (no division)."""
    n = 1
    t = np.int64(10)
    while n < 19 and v >= t:
        t *= 10
        n += 1
    return n


@inline
def _put_digits(buf, at, v, nd, point):
    """Write the ``nd`` decimal digits of ``v`` >= 0 (zero-padded) at ``buf[at:]``, with a
    decimal point after the first ``point`` of them when ``0 < point < nd``; returns the
    offset after them.  Right to left, by unsigned divisions by the constant 10 (a
    division by a variable power of ten costs ten times as much)."""
    end = at + nd + (1 if 0 < point < nd else 0)
    u = np.uint64(v)
    j = end
    for k in range(nd):
        if 0 < point < nd and k == nd - point:
            j -= 1
            buf[j] = 46
        j -= 1
        buf[j] = np.uint8(48 + u % np.uint64(10))
        u //= np.uint64(10)
    return end


@entry(0, 1, 2, 3)
@kernel
def format_motion(cmd, g0, feed, letters, p, p10f, buf, ends, ok):
    """Write ``G0|G1 <a>.. <b>.. <c>.. [F..]`` lines into ``buf`` (uint8).

    cmd : (3, k) float64, mm, the words, component-first; g0 : (k,) bool, rapid lines (no F);
    feed : (k,) float64, 1/min (F > 0); letters : (3,) uint8; p : int, decimals;
    p10f : float, ``10.0**p``; buf : uint8, at least :func:`line_bound` bytes per line.

    Fills ``ends`` (k,) int64 with the offset after each line's newline and ``ok``
    (k,) bool; a line whose ``ok`` is False is not written (zero length).  Returns
    the number of bytes written.
    """
    pos = 0
    for i in range(cmd.shape[1]):
        good = True
        for j in range(3):
            s = cmd[j, i] * p10f
            if not (abs(s) < 1e10 and abs(abs(s - math.trunc(s)) - 0.5) > 1e-6):
                good = False
        e = 0
        q = np.int64(0)
        if not g0[i]:
            f = feed[i]
            if not (f >= 1e-4 and f < 1e10):
                good = False
            else:
                e = -4  # floor(log10(f)), or one off next to a power of ten
                while e < 9 and f >= P10S[e + 5]:
                    e += 1
                for _ in range(2):  # (the exact powers decide: one off at most)
                    s = f * P10F[min(max(9 - e, 0), 22)]
                    e = e - (1 if s < 1e9 - 0.5 else 0) + (1 if s >= 1e10 - 0.5 else 0)
                s = f * P10F[min(max(9 - e, 0), 22)]
                if not (e >= -4 and e <= 9 and s >= 1e9 - 0.5 + 1e-3 and s < 1e10 - 0.5 - 1e-3
                        and abs(abs(s - math.trunc(s)) - 0.5) > 1e-4):
                    good = False
                else:
                    q = np.int64(np.rint(s))
        ok[i] = good
        if not good:
            ends[i] = pos
            continue
        buf[pos] = 71  # G
        buf[pos + 1] = 48 if g0[i] else 49
        pos += 2
        for j in range(3):
            v = cmd[j, i]
            n = np.int64(abs(np.rint(v * p10f)))
            buf[pos] = 32
            buf[pos + 1] = letters[j]
            pos += 2
            if v < 0.0 or (v == 0.0 and math.copysign(1.0, v) < 0.0):
                buf[pos] = 45  # '-', as '%f' writes a negative value rounding to zero too
                pos += 1
            nd = _ndigits(n)
            nd = max(nd, p + 1)  # '0.0012'
            pos = _put_digits(buf, pos, n, nd, nd - p if p > 0 else 0)
        if not g0[i]:
            buf[pos] = 32
            buf[pos + 1] = 70  # F
            pos += 2
            # q: the ten significant digits; %g drops the trailing zeros (and a bare point)
            sig = 10
            r = q
            while sig > 1 and r % 10 == 0:
                r //= 10
                sig -= 1
            if e < 0:  # 0.000ddd
                buf[pos] = 48
                buf[pos + 1] = 46
                pos += 2
                for _ in range(-e - 1):
                    buf[pos] = 48
                    pos += 1
                pos = _put_digits(buf, pos, r, sig, 0)
            elif sig > e + 1:  # ddd.ddd
                pos = _put_digits(buf, pos, r, sig, e + 1)
            else:  # ddd000
                pos = _put_digits(buf, pos, r, sig, 0)
                for _ in range(e + 1 - sig):
                    buf[pos] = 48
                    pos += 1
        buf[pos] = 10
        pos += 1
        ends[i] = pos
    return pos


def line_bound(p: int) -> int:
    """Most bytes :func:`format_motion` writes for one line with ``p`` decimals."""
    return 3 + 3 * (3 + 11 + 1 + p) + 2 + 16 + 1


@entry(0)
@kernel
def count_newlines(buf):
    """Number of ``\\n`` bytes in ``buf`` (uint8): ``bytes.count(b"\\n")``, in one
    vectorizable loop."""
    n = 0
    for i in range(buf.shape[0]):
        n += 1 if buf[i] == 10 else 0
    return n


@inline
def _scan_number(buf, i):
    """Read ``-?(\\d+\\.?\\d*|\\.\\d+)`` from ``buf[i:]`` up to the next space or newline.

    Returns (value, ok, stop): ``stop`` where the scan ended; ok False when the token is
    not such a number or has more than 15 digits or 22 decimals (then ``float`` may
    round otherwise than ``digits / 10**decimals``)."""
    neg = buf[i] == 45
    if neg:
        i += 1
    m = np.int64(0)
    nd = 0
    nfrac = 0
    point = False
    while True:
        c = buf[i]
        if c == 32 or c == 10:
            break
        if 48 <= c <= 57:
            if nd < 16:
                m = m * 10 + (c - 48)
            nd += 1
            if point:
                nfrac += 1
        elif c == 46 and not point:
            point = True
        else:
            return 0.0, False, i
        i += 1
    if nd == 0 or nd > 15 or nfrac > 22:
        return 0.0, False, i
    v = m / P10F[nfrac] if nfrac else float(m)
    return (-v if neg else v), True, i


@entry(0, 1)
@kernel
def read_plain(buf, letters, line_start, rows, vals):
    """Find and read the plain motion lines of ``buf`` (ASCII, lines ended by ``\\n``).

    Plain lines are exactly ``[N<digits> ]G1 <a><num> <b><num> <c><num> F<num>`` with
    F > 0, and ``[N<digits> ]G0 <a><num> <b><num> <c><num>`` (single spaces, nothing
    else; ``num`` as :func:`_scan_number` reads it).

    buf : (n,) uint8, the text, its last byte ``\\n``; letters : (3,) uint8.
    Fills ``line_start`` (lines + 1,) int64 with each line's first byte (the last
    entry: ``n``), ``rows`` with the plain lines' indices and ``vals`` (rows, 4) with
    their three words and F (NaN for G0); returns (lines, plain lines, breaks): the
    number of other line-break bytes (``\\r``, ``\\x0b``, ``\\x0c``, ``\\x1c``-``\\x1e``,
    where ``str.splitlines`` cuts too: the caller then reads the text otherwise).
    Every byte is read once: by the tests of a plain line (none of them accepts a
    break byte) or by the scan for the newline of a line that is not plain.
    """
    n = buf.shape[0]
    line = 0
    k = 0
    i = 0
    breaks = 0
    while i < n:
        line_start[line] = i
        good = True
        j = i  # every test reads one byte and never past a newline: the scan stays in buf
        if buf[j] == 78:  # N<digits><space>
            j += 1
            d0 = j
            while 48 <= buf[j] <= 57:
                j += 1
            good = j > d0 and buf[j] == 32
            j += 1 if good else 0
        good = good and buf[j] == 71 and (buf[j + 1] == 48 or buf[j + 1] == 49) and (
            buf[j + 2] == 32)
        e = j if good else i  # (where a failed line's scan for its newline starts)
        if good:
            feed = buf[j + 1] == 49
            nw = 4 if feed else 3
            t = j + 3
            for w in range(nw):
                letter = letters[w] if w < 3 else 70
                if buf[t] != letter:
                    good = False
                    e = t
                    break
                v, okv, stop = _scan_number(buf, t + 1)
                e = stop
                if not okv or buf[stop] != (10 if w == nw - 1 else 32):
                    good = False
                    break
                vals[k, w] = v
                t = stop + 1
            if good and not feed:
                vals[k, 3] = math.nan
            if good and feed and not vals[k, 3] > 0.0:
                good = False
        if good:
            rows[k] = line
            k += 1
        else:
            while buf[e] != 10:
                c = buf[e]
                if c == 13 or c == 11 or c == 12 or 28 <= c <= 30:
                    breaks += 1
                e += 1
        line += 1
        i = e + 1
    line_start[line] = n
    return line, k, breaks
