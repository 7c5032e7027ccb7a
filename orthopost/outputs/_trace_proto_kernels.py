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

import numba
import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

from .._jit import OPTIONS, kernel

F64, F64_OPT, U32, BOOL, TIME, VARINT5 = range(6)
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


@numba.njit(inline="always", **OPTIONS)  # orthopost._jit's options; inlined in render_steps
def _row(out, pos, lengths, channels, times, k, Fb, I, r, bg, H, O, M):
    """Row ``r`` of one template (:func:`render_steps`) at ``out[pos:]``; returns (the
    bytes written or a status < 0, the records written so far)."""
    w = bg.shape[0]
    _copy(out, pos, bg)
    missing = False
    for h in range(H.shape[0]):  # holes sorted by kind: the branches hardly change
        kd = H[h, 0]
        p = pos + H[h, 1]
        c = H[h, 2]
        if kd <= F64_OPT:
            bits = Fb[r, c]
            _store_u64(out, p, bits)
            if kd == F64_OPT:  # NaN or inf (every exponent bit set): no value
                missing |= ((bits >> 52) & 0x7FF) == 0x7FF
        elif kd == TIME:
            _store_u64(out, p, I[r, c])
        elif kd == U32:
            v = I[r, c]
            if v < 0 or v >= 4294967296:
                return U32_RANGE, k
            _store_u32(out, p, v)
        elif kd == BOOL:
            out[p] = 1 if I[r, c] != 0 else 0
        else:
            v = I[r, c]
            if v < 0 or v >= 34359738368:
                return VARINT_RANGE, k
            for j in range(4):
                out[p + j] = ((v >> (7 * j)) & 0x7F) | 0x80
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
    # compaction: every record in order, its optional fields without a value cut out
    dst = pos
    q = 0
    for m in range(nm):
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


@kernel
def render_steps(out, lengths, channels, times, Fb, I, bg, H, O, M, tf_row, TFb, TI, tbg, tH, tO, tM):
    """Write ``n`` steps' Message records into ``out``, in file order.

    Parameters
    ----------
    out : (bytes,) uint8, room for every row at its full width
    lengths, channels, times : (messages,) int64, out: each record's size in bytes, channel
        id and log time (column 0 of its row of ``I`` or ``TI``), in file order
    Fb : (n, nf) int64, the steps' float fields viewed as their bits; I : (n, ni) int64
    bg, H, O, M : the step template (module docstring): background (w,) uint8; H (h, 3)
        each hole's kind, offset in the row and column, sorted by kind; O (o, 4) each
        F64_OPT hole's offset, tag length, column and record (0-based), in offset
        order; M (s, 3) each record's offset, full width and channel id
    tf_row : (n,) int64, the row of ``TFb``/``TI`` of the step's ``/tf`` record, or -1
    TFb : (m, nt) int64, the transforms' floats as bits; TI : (m, ti) int64
    tbg, tH, tO, tM : the ``/tf`` template, the same way

    Returns
    -------
    int: the bytes written (>= 0), or a status < 0 (U32_RANGE, VARINT_RANGE) where a
    value did not fit its field, after which the output is incomplete
    """
    pos = 0
    k = 0
    for r in range(I.shape[0]):
        used, k = _row(out, pos, lengths, channels, times, k, Fb, I, r, bg, H, O, M)
        if used < 0:
            return used
        pos += used
        t = tf_row[r]
        if t >= 0:
            used, k = _row(out, pos, lengths, channels, times, k, TFb, TI, t, tbg, tH, tO, tM)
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
