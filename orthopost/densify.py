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
from ._buffers import Recycler
from .gcode.toolpath import SegmentKind, Toolpath

__all__ = ["PathSamples", "densify", "arc_points", "spiral_arc_points", "arc_spread", "CHUNK"]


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
    seg_length : (m,) float64, mm, each segment's path length (``Toolpath.length``'s
        values, which densify computes anyway), or None where the samples were built
        otherwise (the time law then asks the toolpath)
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
    seg_length: np.ndarray | None = None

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
    """(m,) int64 samples per segment for segment lengths ``length`` (mm): what
    :func:`densify` counts (its compiled pass gives the same), for the callers that need
    the counts alone (``pipeline``'s sample limit, the streamed run's ``Segments``)."""
    k = np.ceil(length / max_step)
    arc = tp.kind == SegmentKind.ARC
    if arc.any():
        r = np.linalg.norm(tp.start[arc] - tp.center[arc], axis=1)
        # largest angle step whose chord stays within tolerance of the circle
        dth = 2.0 * np.arccos(np.clip(1.0 - chord_tol / np.maximum(r, 1e-300), -1.0, 1.0))
        k[arc] = np.maximum(k[arc], np.ceil(np.abs(tp.sweep[arc]) / dth))
    moving = (tp.kind != SegmentKind.DWELL) & (length > tolerances.ZERO_LENGTH)
    return np.where(moving, np.maximum(k, 1), 0).astype(np.int64)


#: Samples per call of :func:`densify`'s compiled kernel (speed only: each call
#: costs a few microseconds; the result does not depend on it).
CHUNK = 65536

# rows of the per-segment table (component-first, (18, m)): the line formula
# needs the first 10, the arc formula all of them (_densify_kernels reads them by number)
_BASE, _COUNT, _DS, _INV_LEN = 0, 1, 2, 3
_CENTER, _HN, _V0, _W0 = slice(4, 7), slice(7, 10), slice(10, 13), slice(13, 16)
_SWEEP, _GROW = 16, 17
_ARC_ROWS = 18


def densify(tp: Toolpath, max_step: float = tolerances.MAX_STEP,
            chord_tolerance: float = tolerances.ARC_CHORD, *, chunk: int = CHUNK) -> PathSamples:
    """Sample a toolpath.

    Parameters
    ----------
    tp : Toolpath
    max_step : float, mm
        Largest path-length step between samples (default 0.5 mm).
    chord_tolerance : float, mm
        Largest distance between an arc and the chord of two samples (default 1 µm).
    chunk : int
        Samples per internal chunk (speed only; the result does not depend on it).
    """
    if max_step <= 0 or chord_tolerance <= 0:
        raise ValueError("max_step and chord_tolerance must be > 0")
    if int(chunk) < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    m = len(tp)
    length, count, tab, t_in, t_out, seg_first = _segment_terms(tp, max_step, chord_tolerance)
    n_move = int(count.sum())
    first_moving = int(np.argmax(count > 0)) if n_move else 0
    n = n_move + 1 if m else 0  # no segment at all: no sample (sample 0 needs a segment)
    if m:
        seg_first[0] = 1
        np.cumsum(count[:-1], out=seg_first[1:])
        seg_first[1:] += 1
    p, tangent, curvature, s, u, dwell, seg = _storage(n)
    seg[:1] = first_moving
    if n > 1:
        from ._densify_kernels import segment_of

        segment_of(count, seg)
        tab[_BASE] = seg_first
        tab[_BASE] -= 1.0  # u = (sample index - base) / count
        tab[_COUNT] = count
        _sample(tp, tab, seg, p, tangent, curvature, s, u, int(chunk))
    if n:
        # sample 0: the first moving segment's start, with the derivatives of its first sample
        p[0] = tp.start[first_moving]
        tangent[0] = tangent[1] if n > 1 else 0.0
        curvature[0] = curvature[1] if n > 1 else 0.0
        s[0] = 0.0
        u[0] = 0.0

    dwell[:] = 0.0
    dw = np.nonzero(tp.kind == SegmentKind.DWELL)[0]
    if len(dw):
        # the tool stands at the last sample before the dwell's position in the program
        at = np.maximum(seg_first[dw] - 1, 0)
        np.add.at(dwell, at, tp.dwell[dw])

    return PathSamples(p=p, tangent=tangent, curvature=curvature, s=s, u=u, segment=seg,
                       dwell=dwell, seg_first=seg_first, seg_count=count,
                       tangent_in=t_in, tangent_out=t_out, seg_length=length)


#: densify's output storage, reused once a window's PathSamples are gone (orthopost._buffers):
#: the samples' arrays, and the segments' (with the per-segment table while densify runs)
_OUTPUTS = Recycler()
_SEGMENTS = Recycler()


def _storage(n: int):
    """p, tangent, curvature (n, 3), s, u, dwell (n,) float64 and segment (n,) int32, as
    views of one buffer of :data:`_OUTPUTS` (contents undefined)."""
    buf = _OUTPUTS.take(8 * 12 * n + 4 * n)
    k = 3 * n
    p, tangent, curvature = (buf[i * k:(i + 1) * k].reshape(n, 3) for i in range(3))
    s, u, dwell = (buf[3 * k + i * n:3 * k + (i + 1) * n] for i in range(3))
    seg = buf[12 * n:].view(np.int32)[:n]
    return p, tangent, curvature, s, u, dwell, seg


def _segment_terms(tp, max_step, chord_tol):
    """Per segment: length (m,) mm (``Toolpath.length``'s values), count (m,) int64,
    room for seg_first (m,) int64 (returned last, filled by the caller),
    the (18, m) table of the sample kernel but its rows ``_BASE`` and ``_COUNT`` (a line
    is written as an arc without turn: centre = start, v0 = w0 = 0, hn = end - start,
    sweep = grow = 0, for which the arc formula reduces to ``start + u (end - start)``
    exactly: products with 0 are exact), and the end tangents ``t_in``, ``t_out``
    (m, 3) (zeros for segments without length): one compiled pass over the segments
    (``_densify_kernels.line_terms``, numpy's operations), then numpy for the arcs alone
    (:func:`_arc_terms`, :func:`_arc_eval`), as before on every segment.
    """
    from ._densify_kernels import line_terms

    m = len(tp)
    kind = np.asarray(tp.kind)
    is_arc = np.ascontiguousarray(kind == SegmentKind.ARC)
    # one buffer of the segments' pool: length, the table, t_in, t_out, count, seg_first
    buf = _SEGMENTS.take(8 * m * (_ARC_ROWS + 9))
    length = buf[:m]
    tab = buf[m:(_ARC_ROWS + 1) * m].reshape(_ARC_ROWS, m)
    at = (_ARC_ROWS + 1) * m
    t_in, t_out = buf[at:at + 3 * m].reshape(m, 3), buf[at + 3 * m:at + 6 * m].reshape(m, 3)
    count = buf[at + 6 * m:at + 7 * m].view(np.int64)
    seg_first = buf[at + 7 * m:at + 8 * m].view(np.int64)
    line_terms(is_arc, np.ascontiguousarray(kind == SegmentKind.DWELL), tp.start, tp.end,
               float(max_step), float(tolerances.ZERO_LENGTH), length, count, tab, t_in, t_out)
    a = np.flatnonzero(is_arc)
    if a.size:
        start, end, center, normal, sweep = (tp.start[a], tp.end[a], tp.center[a],
                                             tp.normal[a], tp.sweep[a])
        # Toolpath.length of arcs
        r = np.linalg.norm(start - center, axis=1)
        h = np.einsum("ij,ij->i", end - start, normal)
        la = np.hypot(r * sweep, h)
        length[a] = la
        # _counts: the step, and the largest angle step whose chord stays within
        # tolerance of the circle
        k = np.ceil(la / max_step)
        dth = 2.0 * np.arccos(np.clip(1.0 - chord_tol / np.maximum(r, 1e-300), -1.0, 1.0))
        k = np.maximum(k, np.ceil(np.abs(sweep) / dth))
        moving = la > tolerances.ZERO_LENGTH
        ca = np.where(moving, np.maximum(k, 1), 0).astype(np.int64)
        count[a] = ca
        safe = np.where(la > 0, la, 1.0)
        tab[_DS, a] = la / np.maximum(ca, 1)
        tab[_INV_LEN, a] = 1.0 / safe
        v0, w0, hn, grow = _arc_terms(start, end, center, normal)
        tab[_CENTER, a] = center.T
        tab[_V0, a] = v0.T
        tab[_W0, a] = w0.T
        tab[_HN, a] = hn.T
        tab[_SWEEP, a] = sweep
        tab[_GROW, a] = grow
        # _end_tangents: d / length where moving, the arc formula's dp/du / length at u = 0, 1
        d = (end - start) / safe[:, None]
        t_in[a] = np.where(moving[:, None], d, 0.0)
        t_out[a] = t_in[a]
        mv = np.flatnonzero(moving)
        if mv.size:
            for u0, out in ((0.0, t_in), (1.0, t_out)):
                _, dp, _ = _arc_eval(center[mv], v0[mv], w0[mv], hn[mv], sweep[mv],
                                     np.full(mv.size, u0), grow[mv])
                out[a[mv]] = dp / safe[mv, None]
    return length, count, tab, t_in, t_out, seg_first


def _sample(tp, tab, seg, p, tangent, curvature, s, u, chunk):
    """Fill samples 1..n-1 of ``p``, ``tangent``, ``curvature``, ``s`` and ``u`` in place.

    One compiled pass over the samples (``_densify_kernels.sample_into``), in calls of
    ``chunk`` samples: each sample reads its segment's terms from the per-segment
    table and evaluates the arc formula of :func:`_arc_eval` (arcs) or the line
    formula ``start + u (end - start)`` (everything else).  The path length ``s`` is
    the running sum of the analytic per-segment steps ``length / k`` (not of chord
    lengths), carried from call to call so that it is the same sum as one
    ``np.cumsum`` over the whole path.
    """
    from ._densify_kernels import sample_into

    n = len(seg)
    is_arc = np.ascontiguousarray(tp.kind == SegmentKind.ARC)
    carry = 0.0
    for lo in range(1, n, chunk):
        carry = sample_into(tab, is_arc, seg, p, tangent, curvature, s, u, lo,
                            min(lo + chunk, n), carry)
