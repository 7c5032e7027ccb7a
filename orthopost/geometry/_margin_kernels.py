"""The workspace margin's compiled passes (:mod:`orthopost.geometry.workspace`).

The fields themselves (inverse kinematics, strokes, transmission factors) come from the
kinematics stage's kernels (``kinematics._stage_kernels.field_prepare`` /
``field_finish``, with numpy's vectorized ``arccos`` and ``log`` between them, as the
numpy formulation had them); these kernels do what numpy did around them, with the same
operations in the same order, so the margins are the same bits
(tests/geometry/test_margin_kernels.py compares them with the numpy formulation kept in
tests/geometry/_margin_reference.py):

- :func:`offset_points`: the seven points of each sample's finite differences;
- :func:`field_columns`: the (n, 9) ``constraint_margins`` table;
- :func:`margin_combine`: ``boundary_margin``'s first-order distance per sample from its
  seven points' fields, without the (7, n, 9) temporaries;
- :func:`conditioned_inside`: the ray casting's inside test;
- :func:`prune_keep`: the samples ``_pruned_margins`` measures first (one every
  ``PRUNE_STEP`` mm of path).

Compiled by :func:`orthopost._jit.kernel`; imported lazily by workspace.py.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import kernel


@kernel
def _fmin(a, b):
    """np.fmin of two floats: the other one where one is NaN."""
    if a != a:
        return b
    if b != b:
        return a
    return a if a <= b else b


@kernel
def _fmax(a, b):
    """np.fmax of two floats: the other one where one is NaN."""
    if a != a:
        return b
    if b != b:
        return a
    return a if a >= b else b


@kernel
def _log_margin(v, L):
    """``clip(nan_to_num(L * v, nan=-L, neginf=-L, posinf=L), -L, L)``, v = log(ratio)."""
    g = L * v
    if g != g or g < -L:
        return -L
    if g > L:
        return L
    return g


@kernel
def offset_points(p, lo, hi, off, out):
    """``out[o * c + k] = p[lo + k] + off[o]`` for the c = hi - lo samples (7 offsets).

    p : (n, 3) mm; off : (7, 3) mm; out : (7 c, 3)."""
    c = hi - lo
    for o in range(off.shape[0]):
        for k in range(c):
            for j in range(3):
                out[o * c + k, j] = p[lo + k, j] + off[o, j]


@kernel
def field_columns(F, R, ok, L, out):
    """constraint_margins' (n, 9) table from field_prepare's ``F`` (6, n) and the logs
    of field_finish's ratios ``R`` (3, n): NaN columns 6-8 where not ``ok``."""
    for k in range(F.shape[1]):
        for j in range(6):
            out[k, j] = F[j, k]
        if ok[k]:
            for j in range(3):
                out[k, 6 + j] = _log_margin(R[j, k], L)
        else:
            for j in range(3):
                out[k, 6 + j] = np.nan


@kernel
def margin_combine(F, R, ok, c, L, step, out, W):
    """boundary_margin of ``c`` samples from the fields at their seven points (point
    ``o * c + k`` is sample k's offset o: 0, +step e_0..e_2, -step e_0..e_2): per
    constraint the slope from the larger of the forward and backward differences per
    axis, ``d = f / slope`` (NaN where not finite); inside the conditioned workspace
    the smallest ``d``, outside the most negative (0 if none).  out : (c,) mm;
    W : (7, 9) float64 scratch (the sample's seven rows of the table)."""
    nan = np.nan
    abs_step = abs(step)
    for k in range(c):
        for o in range(7):
            i = o * c + k
            for j in range(6):
                W[o, j] = F[j, i]
            if ok[i]:
                for j in range(3):
                    W[o, 6 + j] = _log_margin(R[j, i], L)
            else:
                for j in range(3):
                    W[o, 6 + j] = nan
        m_in = nan
        m_out = nan
        reach = nan
        cond = nan
        for j in range(9):
            f0 = W[0, j]
            acc = 0.0
            for a in range(3):
                # fmax(|fwd / h|, |bwd / h|) is fmax(|fwd|, |bwd|) / |h| to the bit: a
                # correctly rounded division by |h| > 0 is monotone and sign-symmetric
                # (NaN: fmax takes the other in both forms)
                m = _fmax(abs(W[1 + a, j] - f0), abs(f0 - W[4 + a, j])) / abs_step
                acc = m * m if a == 0 else acc + m * m
            d = f0 / math.sqrt(acc)
            if not np.isfinite(d):
                d = nan
            m_in = _fmin(m_in, d)
            if d < 0.0:
                m_out = _fmin(m_out, d)
            if j < 6:
                reach = _fmin(reach, f0)
            else:
                cond = _fmin(cond, f0)
        if reach >= 0.0:
            cond = _fmin(reach, cond)
        else:
            cond = reach
        if cond > 0.0:
            out[k] = m_in
        elif m_out != m_out:
            out[k] = 0.0
        else:
            out[k] = m_out


@kernel
def conditioned_inside(F, R, ok, L, out):
    """``out[k]``: point k's conditioned field ``_combine(constraint_margins)[1]`` is > 0
    (the reach columns' fmin, then with the conditioning columns where it is >= 0)."""
    for k in range(F.shape[1]):
        reach = np.nan
        for j in range(6):
            reach = _fmin(reach, F[j, k])
        if not reach >= 0.0:
            out[k] = reach > 0.0
            continue
        cond = np.nan
        if ok[k]:
            for j in range(3):
                cond = _fmin(cond, _log_margin(R[j, k], L))
        out[k] = _fmin(reach, cond) > 0.0


@kernel
def prune_keep(s, step, keep):
    """The samples measured first: 0, every one whose ``floor((s_i - s_0) / step)`` exceeds
    the previous sample's, and n - 1 (ascending, distinct).  s : (n,) mm, n >= 1;
    keep : (n,) int64 out; returns how many."""
    n = s.shape[0]
    s0 = s[0]
    keep[0] = 0
    m = 1
    prev = np.floor((s[0] - s0) / step)
    for i in range(1, n):
        cell = np.floor((s[i] - s0) / step)
        if cell - prev > 0.0:
            keep[m] = i
            m += 1
        prev = cell
    if keep[m - 1] != n - 1:
        keep[m] = n - 1
        m += 1
    return m
