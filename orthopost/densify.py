"""Densify: sample every segment of a :class:`~orthopost.gcode.Toolpath` into points.

Sampling scheme
---------------
The samples form one continuous polyline without repeated points: sample 0 is
the start of the first moving segment; every moving segment then contributes
``k >= 1`` samples at parameters ``u = 1/k, 2/k, ..., 1`` (its end included,
its start -- the previous segment's end -- not).  Zero-length segments and
dwells contribute none; a dwell's time is attached to the sample where the
tool stands (``PathSamples.dwell``).

``k`` is the smallest count such that the path-length step is at most
``max_step`` and, on arcs, the chord deviation ``r (1 - cos(dtheta / 2))`` is at
most ``chord_tolerance``.

Every sample carries analytic derivatives with respect to path length ``s``:
the unit ``tangent`` dp/ds and ``curvature`` d²p/ds² of the segment it belongs
to, which the time law needs for rho'(s) and rho''(s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import tolerances
from .gcode.toolpath import SegmentKind, Toolpath

__all__ = ["PathSamples", "densify", "arc_points", "spiral_arc_points", "arc_spread"]


@dataclass(frozen=True)
class PathSamples:
    """Points along the toolpath (``n`` samples, ``m`` segments).

    Attributes
    ----------
    p : (n, 3) float64, mm, machine coordinates
    tangent : (n, 3) float64, unit, dp/ds of the sample's segment
    curvature : (n, 3) float64, 1/mm, d²p/ds² of the sample's segment
    s : (n,) float64, mm, cumulative path length from sample 0
    u : (n,) float64, parameter of the sample along its segment, in (0, 1]
        (0 for sample 0)
    segment : (n,) int32, index into the toolpath's segments
    dwell : (n,) float64, s, time to stand still at the sample
    seg_first : (m,) int64, index of each segment's first sample
    seg_count : (m,) int64, number of samples of each segment (0 for dwells
        and zero-length moves)
    tangent_in, tangent_out : (m, 3) float64, unit tangent at each segment's
        start and end (zeros for segments without length): the corner model
        uses them at junctions
    """

    p: np.ndarray
    tangent: np.ndarray
    curvature: np.ndarray
    s: np.ndarray
    u: np.ndarray
    segment: np.ndarray
    dwell: np.ndarray
    seg_first: np.ndarray
    seg_count: np.ndarray
    tangent_in: np.ndarray
    tangent_out: np.ndarray

    def __len__(self) -> int:
        return len(self.s)


def _arc_eval(center, v0, w0, hn, sweep, u, grow):
    """The arc formula, per point: ``p(u) = center + (1 + u grow) Rot(u sweep) v0 + u hn``.

    center, v0 (start - center), w0 (normal x v0), hn (axial rise h * normal): (n, 3);
    sweep, u, grow (relative change of radius from start to end, 0 for a circle): (n,).
    Returns p, dp_du, d2p_du2, each (n, 3), mm.
    """
    th = u * sweep
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    unit_radial = v0 * c + w0 * s
    turning = w0 * c - v0 * s
    uu, sw, g = u[:, None], sweep[:, None], grow[:, None]
    scale = 1.0 + uu * g
    p = center + unit_radial * scale + uu * hn
    dp = unit_radial * g + turning * (scale * sw) + hn
    d2p = turning * (2.0 * g * sw) - unit_radial * (scale * sw**2)
    return p, dp, d2p


def _arc_terms(start, end, center, normal):
    """Per-arc terms of :func:`_arc_eval`: v0, w0, hn and grow, for (k, 3) inputs.

    An arc whose end radius differs from its start radius (within the
    interpreter's tolerance) is a spiral with ``grow = r_end / r_start - 1``, so
    that it ends exactly at its programmed end point.
    """
    v0 = start - center
    w0 = np.cross(normal, v0)
    hn = np.einsum("ij,ij->i", end - start, normal)[:, None] * normal
    r0 = np.linalg.norm(v0, axis=1)
    r1 = np.linalg.norm(end - hn - center, axis=1)
    grow = np.where(r0 > 0, r1 / np.where(r0 > 0, r0, 1.0) - 1.0, 0.0)
    return v0, w0, hn, grow


def spiral_arc_points(start, end, center, normal, sweep, u):
    """Points and derivatives (d/du, d²/du²) of arcs as densify samples them: the radius
    goes linearly from ``|start - center|`` to the end's, so ``p(1) = end`` exactly.

    start, end, center, normal: (n, 3) per point; sweep, u: (n,).  Returns three (n, 3).
    """
    v0, w0, hn, grow = _arc_terms(start, end, center, normal)
    return _arc_eval(center, v0, w0, hn, sweep, u, grow)


def arc_spread(start, end, center, normal):
    """(n,) relative change of radius from start to end of arcs (0 for a true circle)."""
    return _arc_terms(start, end, center, normal)[3]


def arc_points(start, center, normal, sweep, h, u):
    """Points, tangents (d/du) and second derivatives of circular arcs at parameters ``u``.

    All inputs are per point: start, center, normal (n, 3); sweep, h, u (n,).
    Returns p, dp_du, d2p_du2, each (n, 3), mm.
    """
    v0 = start - center
    return _arc_eval(center, v0, np.cross(normal, v0), h[:, None] * normal, sweep, u,
                     np.zeros(len(u)))


def _counts(tp: Toolpath, length: np.ndarray, max_step: float, chord_tol: float) -> np.ndarray:
    k = np.ceil(length / max_step)
    arc = tp.kind == SegmentKind.ARC
    if arc.any():
        r = np.linalg.norm(tp.start[arc] - tp.center[arc], axis=1)
        # largest angle step whose chord stays within tolerance of the circle
        dth = 2.0 * np.arccos(np.clip(1.0 - chord_tol / np.maximum(r, 1e-300), -1.0, 1.0))
        k[arc] = np.maximum(k[arc], np.ceil(np.abs(tp.sweep[arc]) / dth))
    moving = (tp.kind != SegmentKind.DWELL) & (length > tolerances.ZERO_LENGTH)
    return np.where(moving, np.maximum(k, 1), 0).astype(np.int64)


def densify(tp: Toolpath, max_step: float = tolerances.MAX_STEP,
            chord_tolerance: float = tolerances.ARC_CHORD) -> PathSamples:
    """Sample a toolpath.

    Parameters
    ----------
    tp : Toolpath
    max_step : float, mm
        Largest path-length step between samples (default 0.5 mm).
    chord_tolerance : float, mm
        Largest distance between an arc and the chord of two samples (default 1 µm).
    """
    if max_step <= 0 or chord_tolerance <= 0:
        raise ValueError("max_step and chord_tolerance must be > 0")
    m = len(tp)
    length = tp.length
    count = _counts(tp, length, max_step, chord_tolerance)
    n_move = int(count.sum())
    first_moving = int(np.argmax(count > 0)) if n_move else 0
    n = n_move + 1 if m else 0  # no segment at all: no sample (sample 0 needs a segment)
    seg_first = np.empty(m, dtype=np.int64)
    seg_first[:] = 1 + np.concatenate(([0], np.cumsum(count)[:-1])) if m else 0
    seg = np.empty(n, dtype=np.int32)
    seg[:1] = first_moving
    seg[1:] = np.repeat(np.arange(m, dtype=np.int32), count)
    local = np.arange(1, n, dtype=np.int64) - seg_first[seg[1:]] + 1
    u = np.zeros(n)
    u[1:] = local / count[seg[1:]]

    p, tangent, curvature = _sample(tp, length, seg, u, first_moving, n)

    # cumulative path length: analytic per-segment steps (length / k), not chord sums
    ds = np.zeros(n)
    segs = seg[1:]
    ds[1:] = (length / np.maximum(count, 1))[segs]
    s = np.cumsum(ds)

    dwell = np.zeros(n)
    dw = np.nonzero(tp.kind == SegmentKind.DWELL)[0]
    if len(dw):
        # the tool stands at the last sample before the dwell's position in the program
        at = np.maximum(seg_first[dw] - 1, 0)
        np.add.at(dwell, at, tp.dwell[dw])

    t_in, t_out = _end_tangents(tp, length, np.where(length > 0, length, 1.0), count)
    return PathSamples(p=p, tangent=tangent, curvature=curvature, s=s, u=u, segment=seg,
                       dwell=dwell, seg_first=seg_first, seg_count=count,
                       tangent_in=t_in, tangent_out=t_out)


def _sample(tp, length, seg, u, first_moving, n):
    """Positions, tangents and curvatures of every sample (see the module docstring).

    Every sample is first computed as a line, ``p = start + u (end - start)``;
    arc samples are then overwritten with the arc formula.  Per-segment terms
    are computed once per segment and gathered per sample.
    """
    m = len(tp)
    inv_len = 1.0 / np.where(length > 0, length, 1.0)
    p = np.empty((n, 3))
    tangent = np.empty((n, 3))
    curvature = np.zeros((n, 3))
    if n <= 1:
        p[:1] = tp.start[first_moving] if m else 0.0
        tangent[:1] = 0.0
        return p, tangent, curvature
    p[0] = tp.start[first_moving]
    segs = seg[1:]
    us = u[1:, None]
    d = tp.end - tp.start  # (m, 3)
    np.multiply(np.take(d, segs, axis=0), us, out=p[1:])
    p[1:] += np.take(tp.start, segs, axis=0)
    tangent[1:] = np.take(d * inv_len[:, None], segs, axis=0)

    arc_seg = tp.kind == SegmentKind.ARC
    if arc_seg.any():
        idx = np.flatnonzero(arc_seg[segs]) + 1
        sg = seg[idx]
        a = np.flatnonzero(arc_seg)
        v0, w0, hn, grow = _arc_terms(tp.start[a], tp.end[a], tp.center[a], tp.normal[a])
        slot = np.empty(m, dtype=np.int64)
        slot[a] = np.arange(len(a))
        k = slot[sg]  # per sample: its arc's row in the per-arc terms
        pa, dp, d2p = _arc_eval(tp.center[sg], v0[k], w0[k], hn[k], tp.sweep[sg], u[idx], grow[k])
        il = inv_len[sg, None]
        p[idx] = pa
        tangent[idx] = dp * il
        curvature[idx] = d2p * il**2
    tangent[0] = tangent[1]
    curvature[0] = curvature[1]
    return p, tangent, curvature


def _end_tangents(tp, length, safe_len, count):
    m = len(tp)
    t_in = np.zeros((m, 3))
    t_out = np.zeros((m, 3))
    moving = count > 0
    d = (tp.end - tp.start) / safe_len[:, None]
    t_in[moving] = d[moving]
    t_out[moving] = d[moving]
    arc = moving & (tp.kind == SegmentKind.ARC)
    if arc.any():
        a = np.flatnonzero(arc)
        v0, w0, hn, grow = _arc_terms(tp.start[a], tp.end[a], tp.center[a], tp.normal[a])
        for u0, out in ((0.0, t_in), (1.0, t_out)):
            _, dp, _ = _arc_eval(tp.center[a], v0, w0, hn, tp.sweep[a], np.full(len(a), u0), grow)
            out[a] = dp / safe_len[a, None]
    return t_in, t_out
