"""Junctions between segments: where they are, and how fast the tool may pass them.

A *junction* is a sample ``j`` whose leaving step ``j -> j+1`` belongs to
another segment than the sample itself (sample 0, the start, is listed too:
its leaving side is recomputed exactly).  At a junction the path's tangent and
curvature may jump; so do ``a = dq/ds`` and ``b = d²q/ds²`` of every axis.

Junction model (docs/time-law.md derives it)
--------------------------------------------
The planned samples pass *through* the programmed vertex (the joint-space
program follows the programmed path).  With the deflection angle ``phi``
between the arriving and leaving unit tangents:

* **exact stop** (``x = 0``): G61.1 at every junction; G61 where
  ``phi > CORNER_ANGLE``; any dwell; the program's start and end.
* **pass** (G61 below ``CORNER_ANGLE``, and G64 [P]) at the smallest of

  - the *sampled-corner bound*: the direction change happens over the two
    neighbouring steps; the finite-difference acceleration it causes is
    ``|a_out - a_in| x / ds_mean`` (``ds_mean`` the mean of the two steps),
    allowed a share ``CORNER_SHARE`` of each axis' limit::

        x <= CORNER_SHARE a_max ds_mean / |a_out - a_in|

    and the two neighbouring steps keep ``a_max - |a_out - a_in| x / ds_mean``;
  - the *blend bound* (``phi > CORNER_ANGLE``): a controller blending the
    corner by the circular arc tangent to both segments whose distance from
    the vertex is the G64 P tolerance ``delta`` has radius::

        r = delta cos(phi/2) / (1 - cos(phi/2))

    limited so that the arc's tangent length ``r tan(phi/2)`` is at most half
    of either segment (G64 without P: only that limit).  On the arc every
    axis has ``b = d²q/ds²`` (the curvature ``1/r`` through the kinematics),
    so ``x <= a_max / max over the arc |b|``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import tolerances
from ..densify import arc_points
from ..gcode.toolpath import PathMode, SegmentKind
from .plan import Constraint

__all__ = ["Junctions", "find_junctions", "blend_radius", "blend_arc", "corner_caps",
           "BLEND_POINTS"]

#: Points at which a blend arc is evaluated for its largest |b|.  Between two
#: of them the angle is phi / (BLEND_POINTS - 1); the dominant term of b is a
#: sinusoid of the arc angle, so its sampled maximum is at least
#: cos(phi / (2 (BLEND_POINTS - 1))) of the true one, and the bound divides by
#: that factor (0.5 % at phi = 180 degrees).
BLEND_POINTS = 17


@dataclass(frozen=True)
class Junctions:
    """Geometry of the ``J`` junctions of a sampled path.

    Attributes
    ----------
    at : (J,) int64, sample index (0 is the program start)
    seg_in, seg_out : (J,) int64, segment arriving at / leaving the sample
        (``seg_in = -1`` at the start)
    t_in, t_out : (J, 3) float64, unit tangents arriving / leaving (machine frame)
    c_out : (J, 3) float64, 1/mm, d²p/ds² of the leaving segment at its start
    phi : (J,) float64, rad, deflection angle between ``t_in`` and ``t_out``
    stop : (J,) bool, exact stop
    radius : (J,) float64, mm, blend radius (0 at stops, ``inf`` where the
        junction is tangent and no blend bound applies)
    ds_mean : (J,) float64, mm, mean length of the two neighbouring steps
    """

    at: np.ndarray
    seg_in: np.ndarray
    seg_out: np.ndarray
    t_in: np.ndarray
    t_out: np.ndarray
    c_out: np.ndarray
    phi: np.ndarray
    stop: np.ndarray
    radius: np.ndarray
    ds_mean: np.ndarray

    def __len__(self) -> int:
        return len(self.at)


def _start_curvature(toolpath, seg: np.ndarray, length=None) -> np.ndarray:
    """d²p/ds² (J, 3), 1/mm, of segments ``seg`` at their start (0 on straight moves);
    ``length`` (m,) mm: ``toolpath.length`` if the caller has it."""
    out = np.zeros((len(seg), 3))
    arc = toolpath.kind[seg] == SegmentKind.ARC
    if arc.any():
        s = seg[arc]
        length = (toolpath.length if length is None else length)[s]
        h = np.einsum("ij,ij->i", toolpath.end[s] - toolpath.start[s], toolpath.normal[s])
        _, _, d2p = arc_points(toolpath.start[s], toolpath.center[s], toolpath.normal[s],
                               toolpath.sweep[s], h, np.zeros(len(s)))
        out[arc] = d2p / (length**2)[:, None]
    return out


def blend_radius(phi, tolerance, len_in, len_out):
    """Radius (mm) of the blend arc of a corner (see the module docstring).

    Parameters
    ----------
    phi : (J,) float, rad, deflection angle (0 = straight on, pi = reversal)
    tolerance : (J,) float, mm, G64 P (NaN = no tolerance given)
    len_in, len_out : (J,) float, mm, lengths of the two segments

    Returns
    -------
    (J,) float64, mm; 0 for a reversal
    """
    half = 0.5 * np.asarray(phi, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        # 1 - cos(phi/2) = 2 sin²(phi/4), without cancellation at small angles
        r_tol = tolerance * np.cos(half) / (2.0 * np.sin(0.5 * half) ** 2)
        r_len = 0.5 * np.minimum(len_in, len_out) / np.tan(half)
    r_tol = np.where(np.isnan(tolerance), np.inf, r_tol)
    r = np.minimum(r_tol, r_len)
    return np.where(half >= 0.5 * np.pi, 0.0, np.maximum(r, 0.0))


def blend_arc(t_in, t_out, phi, radius, points: int = BLEND_POINTS):
    """Tangents and curvatures along blend arcs, ``points`` per junction.

    Parameters
    ----------
    t_in, t_out : (J, 3) unit tangents; phi (J,) rad; radius (J,) mm, > 0

    Returns
    -------
    tangent, curvature : (J, points, 3), unit and 1/mm
    """
    w = t_out - np.einsum("ij,ij->i", t_out, t_in)[:, None] * t_in
    wn = np.linalg.norm(w, axis=1)
    w = w / np.where(wn > 0, wn, 1.0)[:, None]
    th = phi[:, None] * np.linspace(0.0, 1.0, points)[None, :]  # (J, points)
    c, s = np.cos(th)[..., None], np.sin(th)[..., None]
    tangent = c * t_in[:, None, :] + s * w[:, None, :]
    curvature = (-s * t_in[:, None, :] + c * w[:, None, :]) / radius[:, None, None]
    return tangent, curvature


def find_junctions(toolpath, samples) -> Junctions:
    """Locate junctions and decide exact stops and blend radii.

    Parameters
    ----------
    toolpath : Toolpath (path modes, G64 tolerances, lengths)
    samples : PathSamples (``n >= 2``)
    """
    from . import _kernels as K

    seg = np.ascontiguousarray(samples.segment)
    # the junctions and their steps' mean length in one compiled pass over the samples
    at, ds_mean = K.junction_samples(seg, np.ascontiguousarray(samples.s, dtype=np.float64))
    seg_out = seg[at + 1].astype(np.int64)
    seg_in = np.where(at == 0, -1, seg[at].astype(np.int64))
    si = np.maximum(seg_in, 0)
    t_in = samples.tangent_out[si]
    t_out = samples.tangent_in[seg_out]
    cosphi = np.clip(np.einsum("ij,ij->i", t_in, t_out), -1.0, 1.0)
    phi = np.arccos(cosphi)
    phi[0] = 0.0

    mode = toolpath.path_mode[si]
    sharp = phi > tolerances.CORNER_ANGLE
    stop = ((at == 0) | (samples.dwell[at] > 0) | (mode == PathMode.EXACT_STOP)
            | ((mode == PathMode.EXACT_PATH) & sharp))
    length = getattr(samples, "seg_length", None)  # densify's (Toolpath.length's values)
    if length is None or len(length) != len(toolpath):
        length = toolpath.length  # (a property that computes them: once)
    r = blend_radius(phi, toolpath.blend_tolerance[si], length[si], length[seg_out])
    radius = np.where(stop, 0.0, np.where(sharp, r, np.inf))
    stop = stop | (radius <= 0)

    return Junctions(at=at, seg_in=seg_in, seg_out=seg_out, t_in=t_in, t_out=t_out,
                     c_out=_start_curvature(toolpath, seg_out, length), phi=phi, stop=stop,
                     radius=radius, ds_mean=ds_mean)


def corner_caps(jn: Junctions, jump: np.ndarray, a_max: np.ndarray, b_blend: np.ndarray,
                slopes=None):
    """Speed caps of the junctions and the acceleration left to their neighbouring steps.

    Parameters
    ----------
    jn : Junctions
    jump : (q, J) float64, |a_out - a_in| of every axis (its direction change)
    a_max : (q,) float64, mm/s²
    b_blend : (q, J) float64, 1/mm, largest |b| of every axis on the blend
        arc (0 where no blend bound applies)
    slopes : optional (a (q, n), a_out (q, J)), the axes' ``dq/ds`` at the samples and
        leaving the junctions, for the sampled path (the safe law): a corner whose cap
        is below ``a_path ds_mean`` (``a_path = min_i a_max_i / max(|a_i|, |a_out_i|)``,
        the path acceleration the axes allow) is passed more slowly than stopping there
        and ramping out, so it becomes an exact stop (cap 0, its steps keep ``a_max``)

    Returns
    -------
    cap_sqr : (J,) float64, mm²/s² (0 at exact stops)
    a_left : (q, J) float64, mm/s², acceleration limit of the two steps next
        to the junction
    passed : (J,) bool, the junctions passed at speed (without ``slopes``: ``~jn.stop``)

    One compiled pass over the junctions (``timing._kernels.corner_caps``).
    """
    from . import _kernels as K

    c = np.ascontiguousarray
    q, J = np.shape(jump)
    cap, a_left, passed = np.empty(J), np.empty((q, J)), np.empty(J, dtype=bool)
    if slopes is None:
        a, a_out, sampled = np.zeros((q, 1)), np.zeros((q, max(J, 1))), False
    else:
        (a, a_out), sampled = slopes, True
    a = c(a, dtype=np.float64)
    if a.flags.writeable:  # one compiled signature (the joints' arrays are read-only)
        a = a.view()
        a.flags.writeable = False
    K.corner_caps(c(jump, dtype=np.float64), c(a_max, dtype=np.float64),
                  c(jn.ds_mean, dtype=np.float64), c(b_blend, dtype=np.float64),
                  c(jn.stop, dtype=bool), float(tolerances.CORNER_SHARE), sampled, a,
                  c(jn.at, dtype=np.int64), c(a_out, dtype=np.float64), cap, a_left, passed)
    return cap, a_left, passed


#: Constraint reported where a junction's cap binds.
CORNER_CODE = Constraint.CORNER
