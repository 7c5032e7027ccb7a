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
#: "000" .. "308", the exponents' digits
_TRIPLES = np.frombuffer(b"".join(b"%03d" % k for k in range(309)), dtype=np.uint8).copy()


@kernel
def render_rows(out, offsets, background, kind, pos, col, width, omit_lo, omit_hi, same,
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
    same : (h,) int64, the position of an earlier hole of the row with the same value
        and format (its bytes are copied), or -1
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
            if same[h] >= 0:  # the same value as an earlier hole: copy its bytes
                src = same[h]
                for k in range(width[h]):
                    o[p + k] = o[src + k]
                continue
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
                # round half to even (the numpy formatter's np.rint): one rounding instruction,
                # then an exact conversion (x < 1e10); ~20 % of a float's time against
                # floor and a tie test, and a float-to-unsigned conversion, before
                q = np.uint64(np.int64(np.rint(m * 1e9)))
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
                o[p + 3] = _PAIRS[2 * q + 1]  # q < 100: the first two digits
                o[p + 1] = _PAIRS[2 * q]
                o[p + 2] = 46  # .
                e = min(max(e, -300), 308)
                o[p + 12] = 101  # e
                o[p + 13] = 43 + 2 * (e < 0)
                e = 3 * abs(e)
                o[p + 14] = _TRIPLES[e]
                o[p + 15] = _TRIPLES[e + 1]
                o[p + 16] = _TRIPLES[e + 2]
            elif kd == 1:
                # an integer, right-aligned in its width, blanks before
                v = icols[r, col[h]]
                if v <= -1_000_000_000_000_000 or v >= 1_000_000_000_000_000:
                    return 1
                neg = v < 0
                a = np.uint64(-v if neg else v)
                end = p + width[h]
                k = end
                while True:  # digits from the last one
                    k -= 1
                    if k < p:
                        return 2
                    o[k] = 48 + a % np.uint64(10)
                    a //= np.uint64(10)
                    if a == np.uint64(0):
                        break
                if neg:
                    k -= 1
                    if k < p:
                        return 2
                    o[k] = 45
                for j in range(p, k):
                    o[j] = 32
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


@kernel
def leg_directions(p_k, rho, i, v):
    """Unit vectors from carriage ``i`` to the tool point (one leg of :func:`leg_frames`).

    Parameters
    ----------
    p_k : (n, 3) float64, mm, tool point in K
    rho : (n, 3) float64, mm, actuator positions (carriage i at rho_i e_i)
    i : int, the leg (0, 1, 2)
    v : (n, 3) float64, out: (p_k - rho_i e_i) / |p_k - rho_i e_i|

    The operations are numpy's in ``_trace_scene.leg_frames`` before this kernel
    (``rho * e_i`` with its zeros, the norm as the sum of squares in order), so the
    values are the same bits.
    """
    for r in range(p_k.shape[0]):
        x0 = p_k[r, 0] - rho[r, i] * (1.0 if i == 0 else 0.0)
        x1 = p_k[r, 1] - rho[r, i] * (1.0 if i == 1 else 0.0)
        x2 = p_k[r, 2] - rho[r, i] * (1.0 if i == 2 else 0.0)
        nrm = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        v[r, 0] = x0 / nrm
        v[r, 1] = x1 / nrm
        v[r, 2] = x2 / nrm


@kernel
def leg_quaternions(v, vu, u, i, out):
    """The rotation of leg frame ``i`` as a unit quaternion (x, y, z, w), NaN where undefined.

    Parameters
    ----------
    v : (n, 3) float64, the leg's unit direction (:func:`leg_directions`): the frame's x axis
    vu : (n,) float64, v . u (numpy's ``v @ u``, computed by the caller with numpy's own
        matmul, which may round differently from a sum of products)
    u : (3,) float64, the revolute axis u_i
    i : int, the leg
    out : (n, 3, 4) float64, out[:, i] is written

    Frame: x = v, y = u made orthogonal to v (normalized), z = x × y; the quaternion by
    Shepperd's method from the largest of trace, m00, m11, m22, then normalized -- each
    operation in numpy's order in ``_trace_scene`` (same bits).
    """
    for r in range(v.shape[0]):
        v0, v1, v2 = v[r, 0], v[r, 1], v[r, 2]
        d = vu[r]
        y0 = u[0] - d * v0
        y1 = u[1] - d * v1
        y2 = u[2] - d * v2
        ny = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
        y0 /= ny
        y1 /= ny
        y2 /= ny
        z0 = v1 * y2 - v2 * y1
        z1 = v2 * y0 - v0 * y2
        z2 = v0 * y1 - v1 * y0
        # R's columns are x, y, z: R[j][0] = v_j, R[j][1] = y_j, R[j][2] = z_j, so
        # R01 = y0, R10 = v1, R02 = z0, R20 = v2, R12 = z1, R21 = y2
        ok = (math.isfinite(v0) and math.isfinite(v1) and math.isfinite(v2) and math.isfinite(y0)
              and math.isfinite(y1) and math.isfinite(y2) and math.isfinite(z0) and math.isfinite(z1)
              and math.isfinite(z2))
        if not ok:
            for k in range(4):
                out[r, i, k] = np.nan
            continue
        m00, m11, m22 = v0, y1, z2
        tr = m00 + m11 + m22
        # argmax of (tr, m00, m11, m22), the first on ties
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
        out[r, i, 0] = q0 / nq
        out[r, i, 1] = q1 / nq
        out[r, i, 2] = q2 / nq
        out[r, i, 3] = q3 / nq


#: the per-sample fields gathered by :func:`gather_samples`, columns of its two matrices
SAMPLE_FLOATS = ("t", "feed", "speed", "kappa", "det", "x", "y", "z",
                 *(f"{name}_{k}" for name in ("rho", "rho_dot", "rho_ddot", "psi", "alpha", "bar_force",
                                              "stress", "buckling_margin", "v_util", "a_util")
                   for k in (1, 2, 3)))
SAMPLE_INTS = ("ns", "sample", "segment", "line", "reachable")
_DEG_PER_RAD = 180.0 / math.pi  # numpy's degrees: x * (180 / pi)


@kernel
def gather_samples(idx, t, ns, first_sample, seg, first_segment, line, feed, speed, reachable,
                   kappa, det, p, rho, rho_dot, rho_ddot, psi, alpha, bar_force, stress, buckling,
                   velocity_max, acceleration_max, F, I):
    """Every per-sample field of the samples ``idx``, into the rows of two matrices.

    Parameters
    ----------
    idx : (k,) int64, chunk-local sample indices
    t, ns : (k,) float64 s and int64 ns, the kept samples' times (the writer's own)
    first_sample, first_segment : int, the chunk's offsets (whole-program indices)
    seg : (n,) int, each sample's chunk-local segment; line, feed : (m,) per segment
        (int, mm/min; m may be 0 when there are no segments: line 0, feed NaN)
    speed, kappa, det : (n,) float64; reachable : (n,) bool
    p, rho, rho_dot, rho_ddot, psi, alpha (rad), bar_force, stress, buckling : (n, 3) float64
    velocity_max, acceleration_max : (3,) float64
    F : (k, len(SAMPLE_FLOATS)) float64, out; I : (k, len(SAMPLE_INTS)) int64, out

    The values are those of ``trace._sample_columns`` (the same operations: alpha in
    degrees as numpy's ``degrees``, utilisations as ``abs(x) / limit``).
    """
    m = line.shape[0]
    for r in range(idx.shape[0]):
        i = idx[r]
        s = seg[i]
        F[r, 0] = t[r]
        F[r, 1] = feed[s] if m > 0 else np.nan
        F[r, 2] = speed[i]
        F[r, 3] = kappa[i]
        F[r, 4] = det[i]
        for k in range(3):
            F[r, 5 + k] = p[i, k]
            F[r, 8 + k] = rho[i, k]
            F[r, 11 + k] = rho_dot[i, k]
            F[r, 14 + k] = rho_ddot[i, k]
            F[r, 17 + k] = psi[i, k]
            F[r, 20 + k] = alpha[i, k] * _DEG_PER_RAD
            F[r, 23 + k] = bar_force[i, k]
            F[r, 26 + k] = stress[i, k]
            F[r, 29 + k] = buckling[i, k]
            F[r, 32 + k] = abs(rho_dot[i, k]) / velocity_max[k]
            F[r, 35 + k] = abs(rho_ddot[i, k]) / acceleration_max[k]
        I[r, 0] = ns[r]
        I[r, 1] = i + first_sample
        I[r, 2] = s + first_segment
        I[r, 3] = line[s] if m > 0 else 0
        I[r, 4] = 1 if reachable[i] else 0


@kernel
def times_and_firsts(t, rate_hz, prev_bin, has_prev, ns_floor, ns, first):
    """Log times and interval starts of a chunk's samples, in one pass.

    Parameters
    ----------
    t : (n,) float64, s, the samples' planned times
    rate_hz : float, the decimation rate
    prev_bin : float, floor(t * rate) of the sample before t[0]; ``has_prev`` False at
        the program's start (then t[0] starts an interval)
    ns_floor : int, the largest log time so far (log times never decrease)
    ns : (n,) int64, out: ``rint(max(t, 0) * 1e9)``, made non-decreasing from ``ns_floor``
    first : (n,) bool, out: sample i is the first of its interval ``floor(t * rate)``

    The same values as numpy's ``rint``/``maximum.accumulate`` and ``floor`` comparisons.
    """
    run = ns_floor
    prev = prev_bin
    for i in range(t.shape[0]):
        x = max(t[i], 0.0) * 1e9
        f = math.floor(x)  # round half to even, as np.rint
        d = x - f
        v = np.int64(f)
        if d > 0.5 or (d == 0.5 and v % 2 == 1):
            v += 1
        run = max(run, v)
        ns[i] = run
        b = math.floor(t[i] * rate_hz)
        first[i] = (i == 0 and not has_prev) or b != prev
        prev = b


@kernel
def scene_select(g0, corner, corners_before, level, always, corner_base, keep, prio):
    """The toolpath scene's priorities of consecutive samples, and those at ``level`` or above.

    Parameters
    ----------
    g0 : int, whole-program index of the first sample
    corner : (n,) bool, the sample ends a segment
    corners_before : int, corners seen before these samples
    level : int, the scene's current level
    always, corner_base : int, priority of sample 0 and of the corners' base
    keep : (n,) int64, out: the positions (0..n-1) selected, in order
    prio : (n,) int64, out: their priorities

    Returns
    -------
    (count selected, corners seen including these)

    A corner's priority is ``corner_base`` + the trailing zero bits of its ordinal
    (1, 2, ...); another sample's the trailing zero bits of its index; sample 0 has
    ``always`` (``trace.ScenePoints``).
    """
    c = corners_before
    k = 0
    for j in range(corner.shape[0]):
        g = g0 + j
        if corner[j]:
            c += 1
            x = max(c, 1)
            base = corner_base
        else:
            x = max(g, 1)
            base = 0
        tz = 0
        while (x & 1) == 0:
            x >>= 1
            tz += 1
        pr = always if g == 0 else base + tz
        if pr >= level:
            keep[k] = j
            prio[k] = pr
            k += 1
    return k, c
