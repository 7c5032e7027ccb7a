"""Compiled kernels of the fast path's segment stage (:mod:`.fast`).

Imported lazily by :mod:`.fast` only (orthopost/_jit.py's rules).  Each kernel
does in one pass over the segments what numpy does in several (scatter,
forward fill, gathers), writing straight into the Toolpath's arrays.
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel


@kernel
def fill_axis(seg_of, line, value, pos, k_seg, first, out, col):
    """One axis of the segments' end points in G90 with no offset: the last value given.

    Parameters
    ----------
    seg_of : (n_lines,) int32, index of each line's (first) segment; every line in
        ``line`` has one, and they increase with the line.
    line : (m,) int32, increasing 0-based lines of the axis words; ``value`` : (m,)
        float64, their numbers (program units); ``pos`` : (m,) int32, byte offsets
        of their letters.
    k_seg : (n,) float64, mm per program unit of each segment (may be a broadcast of
        one value).
    first : float, the coordinate before the first word (mm: 0 at the program's
        start, where the previous piece ended for a piece).
    out : (n,) float64 (may be a strided view), set to ``value * k_seg`` at the
        words' segments and forward-filled between them (``first`` before the
        first), mm.
    col : (n,) int32, lowered to the word's offset where it is smaller (the
        segment's column candidate).
    """
    n = out.shape[0]
    m = line.shape[0]
    j = 0
    nxt = seg_of[line[0]] if m else n
    last = first
    for i in range(n):
        if i == nxt:
            last = value[j] * k_seg[i]
            if pos[j] < col[i]:
                col[i] = pos[j]
            j += 1
            nxt = seg_of[line[j]] if j < m else n
        out[i] = last


@kernel
def columns(col, line_start, seg_line, out):
    """``out[i] = col[i] - line_start[seg_line[i]] + 1``: 1-based columns from byte offsets.

    ``col`` : (n,) int32 byte offset of each segment's word; ``line_start`` :
    (n_lines + 1,) int32; ``seg_line`` : (n,) 0-based lines; ``out`` : (n,) int32,
    may be ``col`` itself.
    """
    for i in range(col.shape[0]):
        out[i] = col[i] - line_start[seg_line[i]] + 1


@kernel
def ffill_at(at, table, query, out):
    """``out[i] = table[k]``, k the number of ``at`` entries ``<= query[i]``.

    ``at`` : (m,) strictly increasing lines of the changes; ``table`` : (m + 1,),
    the value before the first change then after each; ``query`` : (q,)
    non-decreasing lines; ``out`` : (q,) of ``table``'s dtype.  One merge of the
    two sorted arrays (a forward fill read at the query lines).
    """
    j = 0
    m = at.shape[0]
    for i in range(query.shape[0]):
        q = query[i]
        while j < m and at[j] <= q:
            j += 1
        out[i] = table[j]


@kernel
def finish(mode, dwell, seg_line, line0, feed, kind, line):
    """Segment kinds and lines; rapids and dwells get a NaN feed.

    ``mode`` : (n,) int16 motion code x 10 of each segment (0, 10, 20, 30; -1 on a
    dwell); ``dwell`` : (n,) bool; ``seg_line`` : (n,) int64, 0-based lines of
    the piece, whose first line is the program's ``line0``; ``feed`` : (n,) float64 mm/min, NaN written where nothing feeds; ``kind`` : (n,)
    int8 :class:`~orthopost.gcode.toolpath.SegmentKind` out; ``line`` : (n,) int32,
    1-based lines of the program, out.  Returns False if a feed move has no feed rate (``feed <= 0``).
    """
    ok = True
    nan = np.nan
    for i in range(mode.shape[0]):
        md = mode[i]
        if dwell[i]:
            kind[i] = 3  # DWELL
            feed[i] = nan
        elif md == 0:
            kind[i] = 0  # RAPID
            feed[i] = nan
        else:
            if not feed[i] > 0.0:
                ok = False
            kind[i] = 1 if md == 10 else 2  # LINE, ARC
        line[i] = seg_line[i] + line0 + 1
    return ok


#: Error codes of :func:`arcs` (0: none), worded by ``fast._ARC_REASONS``.
ARC_OFF_PLANE, ARC_R_AND_IJK, ARC_NO_CENTRE, ARC_ZERO_RADIUS, ARC_RADII, ARC_R_CLOSED, \
    ARC_R_SMALL, ARC_R_HALF, ARC_PLANE = range(1, 10)


@kernel
def _at(line, j, q):
    """First index ``>= j`` of sorted ``line`` not below ``q`` (a merge's step)."""
    m = line.shape[0]
    while j < m and line[j] < q:
        j += 1
    return j


@kernel
def _same_point(a0, b0, a1, b1):
    """Equal up to rounding, as ``motion._same_point`` decides."""
    eps = 1e-12 * max(max(max(1.0, abs(a0)), max(abs(b0), abs(a1))), abs(b1))
    return abs(a1 - a0) <= eps and abs(b1 - b0) <= eps


@kernel
def arcs(rows, lines, plane, ijk_abs, mode, k, p_start, p_end, offset, turns, axes,
         i_line, i_val, j_line, j_val, k_line, k_val, r_line, r_val, tol,
         center, normal, sweep):
    """Centres, normals and sweeps of the arc segments, written at their rows.

    Mirrors ``MotionMixin._arc`` / ``_arc_r`` (and the numpy reading it replaces, operation
    for operation).

    Parameters
    ----------
    rows : (m,) int64, the arcs' segment indices; ``lines`` : (m,) increasing 0-based lines.
    plane : (m,) int64, G17/G18/G19 x 10; ``ijk_abs`` : (m,) bool, G90.1 in force;
        ``mode`` : (m,) int16, 20 (G2) or 30 (G3); ``k`` : (m,) float64 mm per program unit.
    p_start, p_end : (m, 3) float64, program coordinates of the ends, mm; ``offset`` : (m, 3)
        float64, the tool length offset added to the centres, mm ((0, 3): none, nothing
        added); ``turns`` : (m,) float64, the P word (1 without).
    axes : (3, 3) int64, the (first, second, normal) axes of G17, G18, G19.
    i_line .. r_val : the I, J, K, R words: (w,) int32 increasing lines, (w,) float64 values
        (program units).
    tol : (6,) float64: radius tolerance in inch programs and in mm programs (mm), spiral
        absolute tolerance the same two ways (mm), spiral relative tolerance, the margin
        (relative) within which a decision is left to the general interpreter.
    center, normal : (n, 3) float64 out (zeros elsewhere), mm and unit; ``sweep`` : (n,)
        float64 out, rad, signed, turns included.

    Returns
    -------
    int, 0, or the first arc's error code (``ARC_*``).
    """
    two_pi = 2.0 * np.pi
    tol_r_in, tol_r_mm, abs_in, abs_mm, rel_tol, margin = (tol[0], tol[1], tol[2], tol[3],
                                                           tol[4], tol[5])
    ji = 0
    jj = 0
    jk = 0
    jr = 0
    for i in range(rows.shape[0]):
        q = lines[i]
        pidx = plane[i] // 10 - 17
        if pidx < 0 or pidx > 2:
            return ARC_PLANE
        ia = axes[pidx, 0]
        ib = axes[pidx, 1]
        ic = axes[pidx, 2]
        ji = _at(i_line, ji, q)
        jj = _at(j_line, jj, q)
        jk = _at(k_line, jk, q)
        jr = _at(r_line, jr, q)
        has_i = ji < i_line.shape[0] and i_line[ji] == q
        has_j = jj < j_line.shape[0] and j_line[jj] == q
        has_k = jk < k_line.shape[0] and k_line[jk] == q
        has_r = jr < r_line.shape[0] and r_line[jr] == q
        vi = i_val[ji] if has_i else 0.0
        vj = j_val[jj] if has_j else 0.0
        vk = k_val[jk] if has_k else 0.0
        # G17: I J (K off the plane), G18: K I (J), G19: J K (I)
        if pidx == 0:
            has_a, has_b, has_o, va, vb = has_i, has_j, has_k, vi, vj
        elif pidx == 1:
            has_a, has_b, has_o, va, vb = has_k, has_i, has_j, vk, vi
        else:
            has_a, has_b, has_o, va, vb = has_j, has_k, has_i, vj, vk
        if has_o:
            return ARC_OFF_PLANE
        if has_r and (has_a or has_b):
            return ARC_R_AND_IJK
        if not (has_r or has_a or has_b):
            return ARC_NO_CENTRE
        kk = k[i]
        inch = kk != 1.0
        tol_r = tol_r_in if inch else tol_r_mm
        a0 = p_start[i, ia]
        b0 = p_start[i, ib]
        a1 = p_end[i, ia]
        b1 = p_end[i, ib]
        same = _same_point(a0, b0, a1, b1)
        if not has_r:
            oa = va * kk
            ob = vb * kk
            if ijk_abs[i]:
                ca = oa if has_a else a0
                cb = ob if has_b else b0
            else:
                ca = a0 + oa
                cb = b0 + ob
            r0 = np.hypot(ca - a0, cb - b0)
            r1 = np.hypot(ca - a1, cb - b1)
            if not (min(r0, r1) >= tol_r * (1 + margin)):
                return ARC_ZERO_RADIUS
            err = abs(r0 - r1)
            abs_tol = abs_in if inch else abs_mm
            rel = err / max(r0, r1)
            if not ((err <= 100.0 * abs_tol * (1 - margin)) and (
                    (err <= abs_tol * (1 - margin)) or (rel <= rel_tol * (1 - margin)))):
                return ARC_RADII
        else:
            radius = r_val[jr] * kk
            if same:
                return ARC_R_CLOSED
            abs_r = abs(radius)
            ma = (a0 + a1) / 2.0
            mb = (b0 + b1) / 2.0
            half = np.hypot(ma - a1, mb - b1)
            if not (half - abs_r <= tol_r - margin * max(abs_r, 1.0)):
                return ARC_R_SMALL
            ratio = half / abs_r
            thr = 1.0 - 1e-12
            if not (abs(ratio - thr) > 1e-14):
                return ARC_R_HALF
            if ratio > thr:
                half = abs_r
            cw_pos = (mode[i] == 20 and radius > 0) or (mode[i] == 30 and radius < 0)
            base = np.arctan2(b1 - b0, a1 - a0)
            theta = base - np.pi / 2 if cw_pos else base + np.pi / 2
            off = abs_r * np.cos(np.arcsin(half / abs_r))
            ca = ma + off * np.cos(theta)
            cb = mb + off * np.sin(theta)
        t0 = np.arctan2(b0 - cb, a0 - ca)
        t1 = t0 if same else np.arctan2(b1 - cb, a1 - ca)
        ccw = mode[i] == 30
        if ccw and t1 <= t0:
            t1 = t1 + two_pi
        if not ccw and t1 >= t0:
            t1 = t1 - two_pi
        extra = (turns[i] - 1) * two_pi
        r = rows[i]
        sweep[r] = (t1 - t0) + extra if ccw else (t1 - t0) - extra
        center[r, ia] = ca
        center[r, ib] = cb
        center[r, ic] = p_start[i, ic]
        if offset.shape[0]:
            for c in range(3):
                center[r, c] += offset[i, c]
        normal[r, ic] = 1.0
    return 0


@kernel
def index_segments(is_seg, two, seg_of, seg_line):
    """Number the segments of the lines, in order.

    ``is_seg`` : (n_lines,) bool, lines with a segment; ``two`` : (n_lines,) bool, lines
    with two (a G28: its intermediate point, then home); ``seg_of`` : (n_lines,) int32 out,
    index of each line's first segment (-1: none); ``seg_line`` : (n,) int32 out, 0-based
    line of each segment (``n`` = segment lines + ``two`` lines).  Returns ``n``.
    """
    k = 0
    for ln in range(is_seg.shape[0]):
        if is_seg[ln]:
            seg_of[ln] = k
            seg_line[k] = ln
            k += 1
            if two[ln]:
                seg_line[k] = ln
                k += 1
        else:
            seg_of[ln] = -1
    return k


@kernel
def _next_seg(seg_of, line, j, n):
    """The segment of word ``j`` of an axis (``n`` past the last word)."""
    return seg_of[line[j]] if j < line.shape[0] else n


@kernel
def fill_xyz(seg_of, xl, xv, xp, yl, yv, yp, zl, zv, zp, k_seg, origin, out, col):
    """:func:`fill_axis` for the three axes at once, and the columns' offsets written whole.

    ``xl, xv, xp`` (and Y, Z) : the axis words' lines, values and byte offsets as in
    :func:`fill_axis`; ``origin`` : (3,) float64, mm; ``out`` : (n, 3) float64 out, mm;
    ``col`` : (n,) int32 out, the smallest offset of the segment's axis words (2**31 - 1
    where it has none).
    """
    n = out.shape[0]
    jx = 0
    jy = 0
    jz = 0
    nx = _next_seg(seg_of, xl, 0, n)
    ny = _next_seg(seg_of, yl, 0, n)
    nz = _next_seg(seg_of, zl, 0, n)
    x = origin[0]
    y = origin[1]
    z = origin[2]
    for i in range(n):
        c = 2147483647
        if i == nx:
            x = xv[jx] * k_seg[i]
            c = min(c, xp[jx])
            jx += 1
            nx = _next_seg(seg_of, xl, jx, n)
        if i == ny:
            y = yv[jy] * k_seg[i]
            c = min(c, yp[jy])
            jy += 1
            ny = _next_seg(seg_of, yl, jy, n)
        if i == nz:
            z = zv[jz] * k_seg[i]
            c = min(c, zp[jz])
            jz += 1
            nz = _next_seg(seg_of, zl, jz, n)
        out[i, 0] = x
        out[i, 1] = y
        out[i, 2] = z
        col[i] = c


@kernel
def fill_axis_offset(seg_of, line, value, pos, k_seg, first, o, copy, arc, out, col, p_end):
    """One axis in G90 under a tool length offset: what ``fast._positions`` computes.

    The general interpreter goes through program coordinates: a coordinate the block
    gives ends at ``v + o``, one it does not at ``(m - o) + o`` (``m`` the machine
    coordinate where the last given value, or the run's start, left it: the map is
    idempotent, checked), a dwell (``copy``) keeps the machine coordinate as it is
    (mapped only after an absent move).  A run of one offset starts from the machine
    coordinate the previous one ended at; where ``o`` is 0 nothing is mapped.

    Parameters are :func:`fill_axis`'s, and ``o`` : (n,) float64, the offset along the
    axis of each segment, mm (may be strided); ``copy`` : (n,) bool, dwell segments;
    ``arc`` : (a,) int64 increasing, the arc segments; ``p_end`` : (a,) float64 out (may
    be strided), their end coordinate in program coordinates (the value given, else
    where the last segment left the machine, less the offset), mm.

    Returns
    -------
    (ok, changes) : ok is False where the map is not idempotent (a rounding case left to
    the general interpreter); changes : the number of offset changes between segments.
    """
    n = out.shape[0]
    m = line.shape[0]
    j = 0
    nxt = seg_of[line[0]] if m else n
    g = first  # the machine value as last given (or where the run started)
    moved = False  # an absent move since the last given value, in this run
    ok = True
    changes = 0
    ja = 0
    na = arc[0] if arc.shape[0] else n
    for i in range(n):
        oo = o[i]
        if i > 0 and oo != o[i - 1]:
            changes += 1
            g = out[i - 1]
            moved = False
        if i == na:  # (before the segment's own value: the program position where it starts)
            prev = out[i - 1] if i > 0 else first
            p_end[ja] = prev - oo
            if i == nxt:
                p_end[ja] = value[j] * k_seg[i]
            ja += 1
            na = arc[ja] if ja < arc.shape[0] else n
        if i == nxt:
            g = value[j] * k_seg[i] + oo
            if pos[j] < col[i]:
                col[i] = pos[j]
            j += 1
            nxt = seg_of[line[j]] if j < m else n
            moved = False
            e = g
        elif oo == 0.0:
            e = g
        else:
            mp = (g - oo) + oo
            if copy[i] and not moved:
                e = g
            else:
                e = mp
                if not copy[i]:
                    moved = True
        if oo != 0.0:
            mp = (g - oo) + oo
            if ((mp - oo) + oo) != mp:
                ok = False
        out[i] = e
    return ok, changes
