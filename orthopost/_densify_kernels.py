"""densify's compiled kernel: every sample's point, derivatives, s and u in one pass.

:func:`sample_into` evaluates :func:`orthopost.densify._arc_eval`'s formula (or, on
lines, ``start + u (end - start)``) sample by sample from the per-segment table of
``densify._segment_terms``, with the same operations in the same order as the
numpy chunks it replaced (so the same bits: ``cos``/``sin`` are the C library's,
as numpy's are for float64).  Compiled by :func:`orthopost._jit.kernel`; imported
lazily by :func:`orthopost.densify.densify`.
"""

from __future__ import annotations

import numpy as np

from ._jit import kernel


@kernel
def sample_into(tab, is_arc, seg, p, tangent, curvature, s, u, lo, hi, carry):
    """Fill samples ``lo .. hi-1`` of ``p``, ``tangent``, ``curvature`` (n, 3), ``s``, ``u`` (n,);
    returns ``s[hi - 1]``.

    tab : (18, m) float64, the per-segment table (rows densify._BASE ... _GROW)
    is_arc : (m,) bool, the segments evaluated with the arc formula
    seg : (n,) int32, each sample's segment

    ``s`` is the running sum of the segments' steps ``length / count`` continued from
    ``carry`` (the sum up to sample ``lo - 1``; 0 for ``lo = 1``): the same sequence of
    additions as one ``np.cumsum``.  ``u = (i - base) / count``.
    """
    acc = carry
    for i in range(lo, hi):
        g = seg[i]
        uu = (float(i) - tab[0, g]) / tab[1, g]
        u[i] = uu
        acc = acc + tab[2, g]
        s[i] = acc
        il = tab[3, g]
        if not is_arc[g]:
            for c in range(3):
                hn = tab[7 + c, g]
                p[i, c] = tab[4 + c, g] + hn * uu
                tangent[i, c] = hn * il
                curvature[i, c] = 0.0
            continue
        sweep, grow = tab[16, g], tab[17, g]
        th = uu * sweep
        cs, sn = np.cos(th), np.sin(th)
        scale = uu * grow + 1.0
        w = scale * sweep
        w2 = (grow * 2.0) * sweep
        w3 = scale * (sweep * sweep)
        il2 = il * il
        for c in range(3):
            v0, w0, hn = tab[10 + c, g], tab[13 + c, g], tab[7 + c, g]
            ur = v0 * cs + w0 * sn  # unit_radial
            tu = w0 * cs - v0 * sn  # turning
            p[i, c] = (tab[4 + c, g] + ur * scale) + uu * hn
            tangent[i, c] = ((ur * grow + tu * w) + hn) * il
            curvature[i, c] = (tu * w2 - ur * w3) * il2
    return acc


@kernel
def segment_of(count, seg):
    """``seg[1:]`` = each segment's index repeated ``count`` times (np.repeat of
    ``arange(m)``); count (m,) int64, seg (n,) int32 with n = 1 + count.sum()."""
    i = 1
    for g in range(count.shape[0]):
        for _ in range(count[g]):
            seg[i] = g
            i += 1


@kernel
def line_terms(is_arc, is_dwell, start, end, max_step, zero_length, length, count, tab,
               t_in, t_out):
    """The per-segment terms of every segment but arcs (numpy does those, on their few
    rows), with the operations of ``Toolpath.length``, ``densify._counts`` and of the
    numpy table and end tangents they replaced (tests/densify/_densify_reference.py):

    length (m,) mm, ``sqrt((d_0² + d_1²) + d_2²)`` of d = end - start (np.linalg.norm's
    order); count (m,) int64, ``max(ceil(length / max_step), 1)`` where moving (not a
    dwell, longer than ``zero_length``), else 0; tab (18, m) rows 2-17 (densify's
    table: the step, 1 / length, centre = start, hn = d, the rest 0; rows 0-1 come from
    the counts); t_in, t_out (m, 3), ``d / length`` where moving, else 0.
    """
    for g in range(is_arc.shape[0]):
        if is_arc[g]:
            continue
        d0, d1, d2 = end[g, 0] - start[g, 0], end[g, 1] - start[g, 1], end[g, 2] - start[g, 2]
        ln = np.sqrt((d0 * d0 + d1 * d1) + d2 * d2)
        length[g] = ln
        moving = (not is_dwell[g]) and ln > zero_length
        k = np.ceil(ln / max_step)
        c = 0
        if moving:
            c = int(k if k >= 1.0 else 1.0)
        count[g] = c
        tab[2, g] = ln / (c if c > 1 else 1)
        safe = ln if ln > 0.0 else 1.0
        tab[3, g] = 1.0 / safe
        tab[4, g], tab[5, g], tab[6, g] = start[g, 0], start[g, 1], start[g, 2]
        tab[7, g], tab[8, g], tab[9, g] = d0, d1, d2
        for r in range(10, 18):
            tab[r, g] = 0.0
        if moving:
            t_in[g, 0], t_in[g, 1], t_in[g, 2] = d0 / safe, d1 / safe, d2 / safe
        else:
            t_in[g, 0], t_in[g, 1], t_in[g, 2] = 0.0, 0.0, 0.0
        t_out[g, 0], t_out[g, 1], t_out[g, 2] = t_in[g, 0], t_in[g, 1], t_in[g, 2]
