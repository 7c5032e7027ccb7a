"""Compiled kernels of the protobuf trace: template rows of Message records, in one pass.

Imported lazily (``orthopost._jit`` rules): only writing a protobuf trace compiles or
loads them.  A row template (``_trace_proto.Row`` builds them) is a *background* --
the literal bytes of one or more whole Message records: record headers with their
full lengths, field tags, the fixed lengths of nested messages, frame names -- and
*holes* at fixed offsets, written in place:

=========  ===========================================================================
hole kind  bytes at its offset
=========  ===========================================================================
F64        the double ``F[r, col]``, 8 bytes little-endian (``Fb`` is F viewed as int64)
F64_OPT    the same; where the value is not finite the field -- its tag (``taglen``
           bytes before the offset) and its 8 bytes -- is removed from the record
U32        ``I[r, col]`` as a little-endian fixed32 (0 <= value < 2**32, else an error)
BOOL       one byte: 1 where ``I[r, col] != 0``, else 0
TIME       ``I[r, col]`` as 8 little-endian bytes (a record's log and publish time)
VARINT5    ``I[r, col]`` as a varint padded to 5 bytes: 7 bits a byte, low first, the
           continuation bit on the first four (0 <= value < 2**35, else an error)
=========  ===========================================================================

A row is one copy of the background and its holes filled: fixed-width, like the
JSON rows.  An 8-byte hole is one unaligned 64-bit store (``_store_u64``, a numba
intrinsic: the eight single-byte stores it replaces cost ~2x the row).  Only where a value is missing is the row compacted: the bytes after
each removed field move left and the record's length (the 8 bytes after its
opcode) is rewritten.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

from .._jit import OPTIONS, kernel

F64, F64_OPT, U32, BOOL, TIME, VARINT5 = range(6)
#: number of hole kinds
KINDS = 6
#: kernel status codes (>= 0 is the number of bytes written)
U32_RANGE, VARINT_RANGE = -1, -2


@intrinsic
def _store_u64(typingctx, arr, idx, val):
    """``arr[idx:idx + 8] = val`` as 8 little-endian bytes, one unaligned store (``arr``:
    a C-contiguous uint8 array, ``val`` an int64)."""
    def codegen(context, builder, sig, args):
        a, i, v = args
        ptr = builder.gep(context.make_array(sig.args[0])(context, builder, a).data, [i])
        builder.store(v, builder.bitcast(ptr, ir.IntType(64).as_pointer())).align = 1
        return context.get_dummy_value()
    return types.none(arr, idx, types.int64), codegen


@intrinsic
def _store_u32(typingctx, arr, idx, val):
    """``arr[idx:idx + 4]`` = the low 4 bytes of ``val``, little-endian, one unaligned store."""
    def codegen(context, builder, sig, args):
        a, i, v = args
        ptr = builder.gep(context.make_array(sig.args[0])(context, builder, a).data, [i])
        builder.store(builder.trunc(v, ir.IntType(32)),
                      builder.bitcast(ptr, ir.IntType(32).as_pointer())).align = 1
        return context.get_dummy_value()
    return types.none(arr, idx, types.int64), codegen


@intrinsic
def _copy(typingctx, dst, at, src):
    """``dst[at:at + len(src)] = src`` as one ``memcpy`` (uint8 arrays that do not overlap):
    a byte loop here is not turned into one, the arrays might alias."""
    def codegen(context, builder, sig, args):
        d, i, s = args
        da = context.make_array(sig.args[0])(context, builder, d)
        sa = context.make_array(sig.args[2])(context, builder, s)
        n = builder.extract_value(sa.shape, 0)
        cgutils.raw_memcpy(builder, builder.gep(da.data, [i]), sa.data, n, 1)
        return context.get_dummy_value()
    return types.none(dst, at, src), codegen


@numba.njit(inline="always", **OPTIONS)
def _compact(out, pos, lengths, k, Fb, r, O, M):
    """The records of a row just written at ``out[pos:]`` without their optional fields that
    have no value (the bytes after each removed field moved left, each record's length
    rewritten); returns (the row's bytes, the records written so far)."""
    dst = pos
    q = 0
    for m in range(M.shape[0]):
        first = dst
        src = pos + M[m, 0]
        end = src + M[m, 1]
        while q < O.shape[0] and O[q, 3] == m:
            if ((Fb[r, O[q, 2]] >> 52) & 0x7FF) == 0x7FF:
                cut = pos + O[q, 0] - O[q, 1]
                for j in range(src, cut):
                    out[dst] = out[j]
                    dst += 1
                src = pos + O[q, 0] + 8
            q += 1
        for j in range(src, end):
            out[dst] = out[j]
            dst += 1
        size = dst - first
        _store_u64(out, first + 1, size - 9)
        lengths[k] = size
        k += 1
    return dst - pos, k


@numba.njit(inline="always", **OPTIONS)  # orthopost._jit's options; inlined in render_steps
def _row(out, pos, lengths, channels, times, k, Fb, I, r, bg, H, B, O, M):
    """Row ``r`` of one template (:func:`render_steps`) at ``out[pos:]``; returns (the
    bytes written or a status < 0, the records written so far)."""
    w = bg.shape[0]
    _copy(out, pos, bg)
    # the holes kind by kind (H is sorted by kind, B says where each kind starts): one
    # short loop per kind, without a branch on the kind per hole
    for h in range(B[F64], B[F64 + 1]):
        _store_u64(out, pos + H[h, 1], Fb[r, H[h, 2]])
    missing = False
    for h in range(B[F64_OPT], B[F64_OPT + 1]):
        bits = Fb[r, H[h, 2]]
        _store_u64(out, pos + H[h, 1], bits)
        missing |= ((bits >> 52) & 0x7FF) == 0x7FF  # NaN or inf (every exponent bit set): no value
    for h in range(B[U32], B[U32 + 1]):
        v = I[r, H[h, 2]]
        if v < 0 or v >= 4294967296:
            return U32_RANGE, k
        _store_u32(out, pos + H[h, 1], v)
    for h in range(B[BOOL], B[BOOL + 1]):
        out[pos + H[h, 1]] = 1 if I[r, H[h, 2]] != 0 else 0
    for h in range(B[TIME], B[TIME + 1]):
        _store_u64(out, pos + H[h, 1], I[r, H[h, 2]])
    for h in range(B[VARINT5], B[VARINT5 + 1]):
        v = I[r, H[h, 2]]
        if v < 0 or v >= 34359738368:
            return VARINT_RANGE, k
        # 7 bits a byte, low first, the continuation bit on the first four: 4 + 1 bytes
        low = ((v & 0x7F) | ((v & 0x3F80) << 1) | ((v & 0x1FC000) << 2) | ((v & 0xFE00000) << 3)
               | 0x80808080)
        p = pos + H[h, 1]
        _store_u32(out, p, low)
        out[p + 4] = (v >> 28) & 0x7F
    nm = M.shape[0]
    ns = I[r, 0]
    for m in range(nm):
        channels[k + m] = M[m, 2]
        times[k + m] = ns
    if not missing:
        for m in range(nm):
            lengths[k + m] = M[m, 1]
        return w, k + nm
    return _compact(out, pos, lengths, k, Fb, r, O, M)


# --- generated by _trace_proto.generated_rows(): do not edit by hand ---
STEP_KEY = "5a6d840f1e936c33"
TF_KEY = "c8499d910b636373"


@numba.njit(inline="always", **OPTIONS)
def _row_step(out, pos, lengths, channels, times, k, Fb, I, r, bg, O, M):
    """``_row`` of the template 5a6d840f1e936c33 (generated)."""
    _copy(out, pos, bg)
    fr = Fb[r]
    ir = I[r]
    _store_u64(out, pos + 32, fr[0])
    _store_u64(out, pos + 56, fr[5])
    _store_u64(out, pos + 65, fr[6])
    _store_u64(out, pos + 74, fr[7])
    _store_u64(out, pos + 134, fr[0])
    _store_u64(out, pos + 322, fr[0])
    _store_u64(out, pos + 444, fr[0])
    e = 0
    b = fr[1]
    _store_u64(out, pos + 83, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[2]
    _store_u64(out, pos + 92, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[8]
    _store_u64(out, pos + 153, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[9]
    _store_u64(out, pos + 162, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[10]
    _store_u64(out, pos + 171, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[11]
    _store_u64(out, pos + 180, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[12]
    _store_u64(out, pos + 189, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[13]
    _store_u64(out, pos + 198, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[14]
    _store_u64(out, pos + 207, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[15]
    _store_u64(out, pos + 216, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[16]
    _store_u64(out, pos + 225, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[32]
    _store_u64(out, pos + 234, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[33]
    _store_u64(out, pos + 243, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[34]
    _store_u64(out, pos + 252, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[35]
    _store_u64(out, pos + 262, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[36]
    _store_u64(out, pos + 272, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[37]
    _store_u64(out, pos + 282, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[17]
    _store_u64(out, pos + 341, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[18]
    _store_u64(out, pos + 350, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[19]
    _store_u64(out, pos + 359, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[3]
    _store_u64(out, pos + 368, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[20]
    _store_u64(out, pos + 377, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[21]
    _store_u64(out, pos + 386, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[22]
    _store_u64(out, pos + 395, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[4]
    _store_u64(out, pos + 404, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[23]
    _store_u64(out, pos + 463, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[24]
    _store_u64(out, pos + 472, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[25]
    _store_u64(out, pos + 481, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[26]
    _store_u64(out, pos + 490, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[27]
    _store_u64(out, pos + 499, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[28]
    _store_u64(out, pos + 508, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[29]
    _store_u64(out, pos + 517, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[30]
    _store_u64(out, pos + 526, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    b = fr[31]
    _store_u64(out, pos + 535, b)
    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf
    missing = (e & 0x800) != 0
    v = ir[1]
    if v < 0 or v >= 4294967296:
        return U32_RANGE, k
    _store_u32(out, pos + 41, v)
    v = ir[3]
    if v < 0 or v >= 4294967296:
        return U32_RANGE, k
    _store_u32(out, pos + 46, v)
    v = ir[2]
    if v < 0 or v >= 4294967296:
        return U32_RANGE, k
    _store_u32(out, pos + 51, v)
    v = ir[1]
    if v < 0 or v >= 4294967296:
        return U32_RANGE, k
    _store_u32(out, pos + 143, v)
    v = ir[3]
    if v < 0 or v >= 4294967296:
        return U32_RANGE, k
    _store_u32(out, pos + 148, v)
    v = ir[1]
    if v < 0 or v >= 4294967296:
        return U32_RANGE, k
    _store_u32(out, pos + 331, v)
    v = ir[3]
    if v < 0 or v >= 4294967296:
        return U32_RANGE, k
    _store_u32(out, pos + 336, v)
    v = ir[1]
    if v < 0 or v >= 4294967296:
        return U32_RANGE, k
    _store_u32(out, pos + 453, v)
    v = ir[3]
    if v < 0 or v >= 4294967296:
        return U32_RANGE, k
    _store_u32(out, pos + 458, v)
    out[pos + 101] = 1 if ir[4] != 0 else 0
    _store_u64(out, pos + 15, ir[0])
    _store_u64(out, pos + 23, ir[0])
    _store_u64(out, pos + 117, ir[0])
    _store_u64(out, pos + 125, ir[0])
    _store_u64(out, pos + 305, ir[0])
    _store_u64(out, pos + 313, ir[0])
    _store_u64(out, pos + 427, ir[0])
    _store_u64(out, pos + 435, ir[0])
    ns = ir[0]
    channels[k + 0] = M[0, 2]
    times[k + 0] = ns
    channels[k + 1] = M[1, 2]
    times[k + 1] = ns
    channels[k + 2] = M[2, 2]
    times[k + 2] = ns
    channels[k + 3] = M[3, 2]
    times[k + 3] = ns
    if not missing:
        lengths[k + 0] = 102
        lengths[k + 1] = 188
        lengths[k + 2] = 122
        lengths[k + 3] = 131
        return 543, k + 4
    return _compact(out, pos, lengths, k, Fb, r, O, M)


@numba.njit(inline="always", **OPTIONS)
def _row_tf(out, pos, lengths, channels, times, k, Fb, I, r, bg, O, M):
    """``_row`` of the template c8499d910b636373 (generated)."""
    _copy(out, pos, bg)
    fr = Fb[r]
    ir = I[r]
    _store_u64(out, pos + 63, fr[0])
    _store_u64(out, pos + 72, fr[1])
    _store_u64(out, pos + 81, fr[2])
    _store_u64(out, pos + 134, fr[3])
    _store_u64(out, pos + 187, fr[4])
    _store_u64(out, pos + 240, fr[5])
    _store_u64(out, pos + 299, fr[6])
    _store_u64(out, pos + 308, fr[7])
    _store_u64(out, pos + 317, fr[8])
    _store_u64(out, pos + 326, fr[9])
    _store_u64(out, pos + 374, fr[10])
    _store_u64(out, pos + 383, fr[11])
    _store_u64(out, pos + 392, fr[12])
    _store_u64(out, pos + 401, fr[13])
    _store_u64(out, pos + 449, fr[14])
    _store_u64(out, pos + 458, fr[15])
    _store_u64(out, pos + 467, fr[16])
    _store_u64(out, pos + 476, fr[17])
    missing = False
    _store_u64(out, pos + 15, ir[0])
    _store_u64(out, pos + 23, ir[0])
    v = ir[1]
    if v < 0 or v >= 34359738368:
        return VARINT_RANGE, k
    lo1 = ((v & 0x7F) | ((v & 0x3F80) << 1) | ((v & 0x1FC000) << 2) | ((v & 0xFE00000) << 3)
           | 0x80808080)
    hi1 = (v >> 28) & 0x7F
    v = ir[2]
    if v < 0 or v >= 34359738368:
        return VARINT_RANGE, k
    lo2 = ((v & 0x7F) | ((v & 0x3F80) << 1) | ((v & 0x1FC000) << 2) | ((v & 0xFE00000) << 3)
           | 0x80808080)
    hi2 = (v >> 28) & 0x7F
    _store_u32(out, pos + 36, lo1)
    out[pos + 40] = hi1
    _store_u32(out, pos + 42, lo2)
    out[pos + 46] = hi2
    _store_u32(out, pos + 105, lo1)
    out[pos + 109] = hi1
    _store_u32(out, pos + 111, lo2)
    out[pos + 115] = hi2
    _store_u32(out, pos + 158, lo1)
    out[pos + 162] = hi1
    _store_u32(out, pos + 164, lo2)
    out[pos + 168] = hi2
    _store_u32(out, pos + 211, lo1)
    out[pos + 215] = hi1
    _store_u32(out, pos + 217, lo2)
    out[pos + 221] = hi2
    _store_u32(out, pos + 264, lo1)
    out[pos + 268] = hi1
    _store_u32(out, pos + 270, lo2)
    out[pos + 274] = hi2
    _store_u32(out, pos + 339, lo1)
    out[pos + 343] = hi1
    _store_u32(out, pos + 345, lo2)
    out[pos + 349] = hi2
    _store_u32(out, pos + 414, lo1)
    out[pos + 418] = hi1
    _store_u32(out, pos + 420, lo2)
    out[pos + 424] = hi2
    ns = ir[0]
    channels[k + 0] = M[0, 2]
    times[k + 0] = ns
    if not missing:
        lengths[k + 0] = 484
        return 484, k + 1
    return _compact(out, pos, lengths, k, Fb, r, O, M)
# --- end of the generated section ---


@kernel
def render_steps(out, lengths, channels, times, Fb, I, bg, H, B, O, M, tf_row, TFb, TI, tbg, tH, tB, tO, tM):
    """Write ``n`` steps' Message records into ``out``, in file order.

    Parameters
    ----------
    out : (bytes,) uint8, room for every row at its full width
    lengths, channels, times : (messages,) int64, out: each record's size in bytes, channel
        id and log time (column 0 of its row of ``I`` or ``TI``), in file order
    Fb : (n, nf) int64, the steps' float fields viewed as their bits; I : (n, ni) int64
    bg, H, B, O, M : the step template (module docstring): background (w,) uint8; H (h, 3)
        each hole's kind, offset in the row and column, sorted by kind; B (KINDS + 1,) where
        each kind's holes start in H (B[KINDS] = h); O (o, 4) each F64_OPT hole's offset, tag
        length, column and record (0-based), in offset order; M (s, 3) each record's
        offset, full width and channel id
    tf_row : (n,) int64, the row of ``TFb``/``TI`` of the step's ``/tf`` record, or -1
    TFb : (m, nt) int64, the transforms' floats as bits; TI : (m, ti) int64
    tbg, tH, tB, tO, tM : the ``/tf`` template, the same way

    Returns
    -------
    int: the bytes written (>= 0), or a status < 0 (U32_RANGE, VARINT_RANGE) where a
    value did not fit its field, after which the output is incomplete
    """
    pos = 0
    k = 0
    for r in range(I.shape[0]):
        used, k = _row(out, pos, lengths, channels, times, k, Fb, I, r, bg, H, B, O, M)
        if used < 0:
            return used
        pos += used
        t = tf_row[r]
        if t >= 0:
            used, k = _row(out, pos, lengths, channels, times, k, TFb, TI, t, tbg, tH, tB, tO, tM)
            if used < 0:
                return used
            pos += used
    return pos


@kernel
def tf_values(ns, p_k, rho, quats, TF, TI):
    """The per-sample ``/tf`` values of ``m`` transform samples, as two matrices.

    Parameters
    ----------
    ns : (m,) int64, log times, ns
    p_k, rho : (m, 3) float64, mm; quats : (m, 3, 4) float64, the legs' (x, y, z, w)
    TF : (m, 18) float64, out: platform x, y, z (m), rho_1..3 (m), then the legs'
        quaternions; TI : (m, 3) int64, out: ``ns``, its seconds and nanoseconds

    The same values as ``_trace_scene.transforms_columns`` (mm times 1e-3, ``M_PER_MM``).
    """
    for r in range(ns.shape[0]):
        v = ns[r]
        TI[r, 0] = v
        TI[r, 1] = v // 1_000_000_000
        TI[r, 2] = v % 1_000_000_000
        for k in range(3):
            TF[r, k] = p_k[r, k] * 1e-3
            TF[r, 3 + k] = rho[r, k] * 1e-3
        for i in range(3):
            for k in range(4):
                TF[r, 6 + 4 * i + k] = quats[r, i, k]


# -- the body in chunks: gathering, /tf, rendering and the chunk cuts in one pass -------------

#: :func:`render_body` status: every step rendered (the chunk still open), or the chunk is full
DONE, FULL = 0, 1


@kernel
def tf_candidates(t, rate_hz, prev_bin, has_prev, force_last, idx, p_k, rho, sel, V):
    """The steps that start a ``/tf`` interval, and their legs' unit directions.

    Parameters
    ----------
    t : (n,) float64, s, the steps' times; rate_hz : float, the ``/tf`` rate
    prev_bin : float, ``floor(t * rate_hz)`` of the step before ``t[0]``; ``has_prev`` False
        before the first step of the program (then ``t[0]`` starts an interval)
    force_last : bool, the last step gets a ``/tf`` whatever its interval (the program's end)
    idx : (n,) int64, each step's sample in ``p_k`` and ``rho`` (n_s, 3) float64, mm
    sel : (n,) int64, out: the candidate steps (positions 0..n-1), in order
    V : (3, n, 3) float64, out: ``V[i, j]`` = (p_k - rho_i e_i) / |p_k - rho_i e_i| of candidate j

    Returns
    -------
    (m, the interval of the last step): ``sel[:m]`` and ``V[:, :m]`` are written

    The intervals are ``trace._bin_firsts``' (numpy's ``floor`` and ``!=``) and the directions
    ``_trace_kernels.leg_directions``' operations (the same bits); ``V[i, :m] @ u_i`` is left to
    numpy's matmul, as in ``_trace_scene.leg_frames``.
    """
    n = t.shape[0]
    m = 0
    prev = prev_bin
    for r in range(n):
        b = np.floor(t[r] * rate_hz)
        first = (r == 0 and not has_prev) or b != prev
        if force_last and r == n - 1:
            first = True
        prev = b
        if not first:
            continue
        sel[m] = r
        i_s = idx[r]
        for i in range(3):
            x0 = p_k[i_s, 0] - rho[i_s, i] * (1.0 if i == 0 else 0.0)
            x1 = p_k[i_s, 1] - rho[i_s, i] * (1.0 if i == 1 else 0.0)
            x2 = p_k[i_s, 2] - rho[i_s, i] * (1.0 if i == 2 else 0.0)
            nrm = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
            V[i, m, 0] = x0 / nrm
            V[i, m, 1] = x1 / nrm
            V[i, m, 2] = x2 / nrm
        m += 1
    return m, prev


@numba.njit(inline="always", **OPTIONS)
def _leg_quaternion(v0, v1, v2, d, u0, u1, u2, q):
    """``_trace_kernels.leg_quaternions`` for one leg (the same operations, so the same bits):
    the frame x = v, y = u made orthogonal to v, z = x × y as a quaternion (x, y, z, w) in
    ``q[0:4]``; NaN where the frame is undefined.  ``d`` is v . u (numpy's matmul)."""
    y0 = u0 - d * v0
    y1 = u1 - d * v1
    y2 = u2 - d * v2
    ny = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    y0 /= ny
    y1 /= ny
    y2 /= ny
    z0 = v1 * y2 - v2 * y1
    z1 = v2 * y0 - v0 * y2
    z2 = v0 * y1 - v1 * y0
    ok = (math.isfinite(v0) and math.isfinite(v1) and math.isfinite(v2) and math.isfinite(y0)
          and math.isfinite(y1) and math.isfinite(y2) and math.isfinite(z0) and math.isfinite(z1)
          and math.isfinite(z2))
    if not ok:
        for c in range(4):
            q[c] = np.nan
        return
    m00, m11, m22 = v0, y1, z2
    tr = m00 + m11 + m22
    case, best = 0, tr
    if m00 > best:
        case, best = 1, m00
    if m11 > best:
        case, best = 2, m11
    if m22 > best:
        case = 3
    if case == 0:
        s = math.sqrt(max(1.0 + tr, 1e-300)) * 2
        q0, q1, q2, q3 = (y2 - z1) / s, (z0 - v2) / s, (v1 - y0) / s, 0.25 * s
    elif case == 1:
        s = math.sqrt(max(1.0 + m00 - m11 - m22, 1e-300)) * 2
        q0, q1, q2, q3 = 0.25 * s, (y0 + v1) / s, (z0 + v2) / s, (y2 - z1) / s
    elif case == 2:
        s = math.sqrt(max(1.0 - m00 + m11 - m22, 1e-300)) * 2
        q0, q1, q2, q3 = (y0 + v1) / s, 0.25 * s, (z1 + y2) / s, (z0 - v2) / s
    else:
        s = math.sqrt(max(1.0 - m00 - m11 + m22, 1e-300)) * 2
        q0, q1, q2, q3 = (z0 + v2) / s, (z1 + y2) / s, 0.25 * s, (v1 - y0) / s
    nq = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    q[0] = q0 / nq
    q[1] = q1 / nq
    q[2] = q2 / nq
    q[3] = q3 / nq


_DEG_PER_RAD = 180.0 / math.pi  # numpy's degrees: x * (180 / pi)


@kernel
def render_body(out, limit, pos, k, lengths, channels, times, r, idx, t, ns, first_sample, seg,
                first_segment, line, feed, speed, reachable, kappa, det, p, rho, rho_dot, rho_ddot, psi,
                alpha, bar_force, stress, buckling, velocity_max, acceleration_max, p_k, sel, m_tf, j, V,
                VU, axes, F1, Fb1, I1, TF1, TFb1, TI1, q, bg, H, B, O, M, tbg, tH, tB, tO, tM, special, special_tf):
    """Body steps ``r..`` gathered, with their ``/tf``, rendered into one chunk until it is full.

    The chunk is ``out[:pos]`` with the records' ``lengths``, ``channels`` and log ``times``
    ``[:k]`` so far; each step's records (and its ``/tf``'s) are written after them.  Chunks
    are cut greedily at record boundaries (``_trace_layout.Chunker``'s rule): a record that
    would take a non-empty chunk past ``limit`` bytes starts the next chunk.  Then the kernel
    returns; the caller hands the full chunk on and copies the records after the cut (the
    rest of the last step: fewer bytes than a step and its ``/tf``) into the next one.

    Parameters
    ----------
    out : (cap,) uint8, cap >= limit + one step's and one ``/tf``'s full width
    limit : int, the chunk size (bytes); pos, k : int, bytes and records in the chunk so far
    lengths, channels, times : (records,) int64, in/out, per record of the chunk
    r : int, the first step to render
    idx : (n,) int64 each step's sample (local to the arrays below); t, ns : (n,) its time,
        s and log time, ns; first_sample, first_segment : int, whole-program offsets
    seg .. acceleration_max : the per-sample arrays of ``_trace_kernels.gather_samples``
        (the same fields, the same operations)
    p_k : (n_s, 3) float64, mm; sel, m_tf, j : the ``/tf`` candidates (:func:`tf_candidates`),
        their count and the next one; V (3, ., 3), VU (3, .) their legs' directions and
        v . u_i; axes : (3, 3) the revolute axes u_i
    F1, I1, TF1, TI1 : (1, .) scratch rows of the step and ``/tf`` fields (``Fb1``, ``TFb1`` the
        float rows viewed as int64); q : (4,) float64 scratch
    bg, H, B, O, M and tbg, tH, tB, tO, tM : the step and ``/tf`` templates (:func:`render_steps`)
    special, special_tf : bool, the templates are the default layout's (their keys are
        STEP_KEY and TF_KEY): their rows are written by the generated ``_row_step`` and
        ``_row_tf`` (the same bytes as ``_row``, without its loops over the hole tables)

    Returns
    -------
    (status, r, j, pos, k, cut_pos, cut_k): DONE (every step rendered; the chunk is
    ``out[:pos]``, ``k`` records) or FULL (the chunk is ``out[:cut_pos]``, ``cut_k``
    records; ``out[cut_pos:pos]`` and records ``cut_k..k`` go on in the next chunk; ``r``
    the next step), or a status < 0 (U32_RANGE, VARINT_RANGE) where a value did not fit
    """
    n = idx.shape[0]
    nseg = line.shape[0]
    while r < n:
        i = idx[r]
        s = seg[i]
        F1[0, 0] = t[r]
        F1[0, 1] = feed[s] if nseg > 0 else np.nan
        F1[0, 2] = speed[i]
        F1[0, 3] = kappa[i]
        F1[0, 4] = det[i]
        for c in range(3):
            F1[0, 5 + c] = p[i, c]
            F1[0, 8 + c] = rho[i, c]
            F1[0, 11 + c] = rho_dot[i, c]
            F1[0, 14 + c] = rho_ddot[i, c]
            F1[0, 17 + c] = psi[i, c]
            F1[0, 20 + c] = alpha[i, c] * _DEG_PER_RAD
            F1[0, 23 + c] = bar_force[i, c]
            F1[0, 26 + c] = stress[i, c]
            F1[0, 29 + c] = buckling[i, c]
            F1[0, 32 + c] = abs(rho_dot[i, c]) / velocity_max[c]
            F1[0, 35 + c] = abs(rho_ddot[i, c]) / acceleration_max[c]
        v = ns[r]
        I1[0, 0] = v
        I1[0, 1] = i + first_sample
        I1[0, 2] = s + first_segment
        I1[0, 3] = line[s] if nseg > 0 else 0
        I1[0, 4] = 1 if reachable[i] else 0
        start = pos
        k0 = k
        if bg.shape[0] > 0:
            if special:
                used, k = _row_step(out, pos, lengths, channels, times, k, Fb1, I1, 0, bg, O, M)
            else:
                used, k = _row(out, pos, lengths, channels, times, k, Fb1, I1, 0, bg, H, B, O, M)
            if used < 0:
                return used, r, j, pos, k, pos, k
            pos += used
        if j < m_tf and sel[j] == r:
            ok = True
            for c in range(3):
                ok = ok and math.isfinite(rho[i, c]) and math.isfinite(p_k[i, c])
            for leg in range(3):
                _leg_quaternion(V[leg, j, 0], V[leg, j, 1], V[leg, j, 2], VU[leg, j],
                                axes[leg, 0], axes[leg, 1], axes[leg, 2], q)
                for c in range(4):
                    ok = ok and math.isfinite(q[c])
                    TF1[0, 6 + 4 * leg + c] = q[c]
            j += 1
            if ok:
                for c in range(3):
                    TF1[0, c] = p_k[i, c] * 1e-3
                    TF1[0, 3 + c] = rho[i, c] * 1e-3
                TI1[0, 0] = v
                TI1[0, 1] = v // 1_000_000_000
                TI1[0, 2] = v % 1_000_000_000
                if special_tf:
                    used, k = _row_tf(out, pos, lengths, channels, times, k, TFb1, TI1, 0, tbg, tO, tM)
                else:
                    used, k = _row(out, pos, lengths, channels, times, k, TFb1, TI1, 0, tbg, tH, tB, tO, tM)
                if used < 0:
                    return used, r, j, pos, k, pos, k
                pos += used
        r += 1
        size = start
        for rec in range(k0, k):
            w = lengths[rec]
            if size > 0 and size + w > limit:
                return FULL, r, j, pos, k, size, rec
            size += w
    return DONE, r, j, pos, k, pos, k


@kernel
def message_indexes(channels, times, lengths, out, ids, starts, counts):
    """The MessageIndex records of one chunk, in channel id order (MCAP specification).

    Parameters
    ----------
    channels, times, lengths : (k,) int64, each record's channel id, log time (ns) and
        length (bytes), in the chunk's order (the first record at offset 0)
    out : (bytes,) uint8, room for ``15 * channels + 16 * k`` bytes
    ids, starts, counts : (c,) int64, out: the channels present (increasing), where each
        one's record starts in ``out`` and its messages

    Returns
    -------
    (bytes written, channels present).  A record is opcode 0x07, its length (u64), the
    channel id (u16), the byte length of its entries (u32), then per message of the
    channel in chunk order its log time and its record's offset in the chunk (u64 each).
    """
    k = channels.shape[0]
    top = 0
    for m in range(k):
        top = max(top, channels[m])
    count = np.zeros(top + 1, dtype=np.int64)
    for m in range(k):
        count[channels[m]] += 1
    at = np.zeros(top + 1, dtype=np.int64)  # where each channel's next entry goes
    pos = 0
    c = 0
    for ch in range(top + 1):
        e = count[ch]
        if e == 0:
            continue
        ids[c] = ch
        starts[c] = pos
        counts[c] = e
        c += 1
        out[pos] = 0x07
        _store_u64(out, pos + 1, 2 + 4 + 16 * e)
        out[pos + 9] = ch & 0xFF
        out[pos + 10] = (ch >> 8) & 0xFF
        _store_u32(out, pos + 11, 16 * e)
        at[ch] = pos + 15
        pos += 15 + 16 * e
    off = 0
    for m in range(k):
        ch = channels[m]
        a = at[ch]
        _store_u64(out, a, times[m])
        _store_u64(out, a + 8, off)
        at[ch] = a + 16
        off += lengths[m]
    return pos, c
