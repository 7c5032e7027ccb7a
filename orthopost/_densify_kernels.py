"""densify's compiled kernel: every sample's point, derivatives, s and u in one pass.

:func:`sample_into` evaluates :func:`orthopost.densify._arc_eval`'s formula (or, on
lines, ``start + u (end - start)``) sample by sample from the per-segment table of
``densify._segment_table``, with the same operations in the same order as the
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
