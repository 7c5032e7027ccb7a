"""What limits the motion: speed caps and acceleration bounds along the samples.

Array forms
-----------
The planner's unknown is ``x = s_dot²`` (mm²/s²) at each of the ``n``
samples; between samples ``k`` and ``k + 1`` lies *step* ``k`` (``n - 1``
steps, ``ds`` mm long) on which the path acceleration ``u = s_ddot`` (mm/s²)
is constant, so ``x[k+1] = x[k] + 2 u[k] ds[k]``.

Every limit is written over ``q`` *axes*: the three actuators in the ``safe``
law, or pseudo-axes of the Cartesian controller in the ``programmed`` law.
An axis ``i`` moves with ``q_i(s)`` along the path, so that its velocity and
acceleration are::

    q_i_dot  = a_i(s) s_dot                      a = dq/ds   (q, n), -
    q_i_ddot = a_i(s) s_ddot + b_i(s) s_dot²     b = d²q/ds² (q, n), 1/mm

Per-axis arrays are **component-first**, ``(q, n)``: each axis' row is
contiguous (``JointSamples.drho_ds.T`` is such a view, without a copy).

(for an actuator, ``a = rho'(s) = J⁻¹ t`` and ``b = rho''(s)``).  The limits
``|q_dot| <= v_max`` and ``|q_ddot| <= a_max`` become, per sample:

* a speed cap ``x <= (v_max / |a|)²`` (:func:`velocity_caps`);
* a curvature cap ``x <= a_max / |b|`` (:func:`curvature_caps`), which keeps
  ``u = 0`` feasible (the tool can hold its speed);
* an acceleration interval for ``u`` that depends on ``x``.  For any
  ``x`` in ``[0, x_hat]`` the interval is at least::

      -dec(x_hat) <= u <= acc(x_hat),
      acc = (a_max - max(0,  b sgn a) x_hat) / |a|
      dec = (a_max - max(0, -b sgn a) x_hat) / |a|

  (:func:`bound_terms` returns the affine coefficients; the centripetal term
  helps one direction and hurts the other, hence the signs).  Both are ``>= 0``
  below the curvature cap.  The planner chooses ``x_hat`` (an upper bound of
  the final profile) and iterates; see :mod:`orthopost.timing.planner`.

Where an axis does not move along the path (``|a|`` below
:data:`~orthopost.tolerances.LIMIT_RTOL`-scale), its bound is infinite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..gcode.toolpath import SegmentKind
from .plan import Constraint

__all__ = ["Axes", "AffineBounds", "feed_caps", "velocity_caps", "curvature_caps", "bound_terms",
           "evaluate_bounds", "pair_steps"]

#: |a| below this (mm/mm) means "the axis does not move along the path here":
#: its acceleration bound is infinite.  1e-12 is far below any real J⁻¹ entry.
_A_TINY = 1e-12


@dataclass(frozen=True)
class Axes:
    """The limited quantities of one time law (``q`` axes, ``n`` samples).

    Attributes
    ----------
    a, b : (q, n) float64, - and 1/mm: dq/ds and d²q/ds² at each sample, on
        the side of the step that *arrives* at the sample (the leaving side of
        junction samples is in :class:`~orthopost.timing.corners.Junctions`);
        0 where an axis is not limited (e.g. unreachable samples)
    v_max : (q,) float64, mm/s (``inf`` = no velocity limit)
    a_max : (q,) float64, mm/s²
    velocity_code, acceleration_code : (q,) int, :class:`Constraint` reported
        when the axis' velocity / acceleration limit binds
    """

    a: np.ndarray
    b: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    velocity_code: np.ndarray
    acceleration_code: np.ndarray

    def __post_init__(self):
        q, n = self.a.shape
        if self.b.shape != (q, n):
            raise ValueError(f"Axes.b must be {(q, n)} like a, got {self.b.shape}")
        for name in ("v_max", "a_max", "velocity_code", "acceleration_code"):
            if np.shape(getattr(self, name)) != (q,):
                raise ValueError(f"Axes.{name} must be ({q},), got {np.shape(getattr(self, name))}")

    @property
    def q(self) -> int:
        return self.a.shape[0]


@dataclass(frozen=True)
class AffineBounds:
    """``acc(x_hat) = min_i (acc_alpha_i - acc_beta_i x_hat)``, same for ``dec``.

    Each array is (q, k): ``*_alpha`` mm/s², ``*_beta`` 1/mm.
    """

    acc_alpha: np.ndarray
    acc_beta: np.ndarray
    dec_alpha: np.ndarray
    dec_beta: np.ndarray


def feed_caps(toolpath, samples, rapid_feed: float, max_feed: float):
    """Speed cap of each step from the program: F, or the rapid feed for G0.

    Parameters
    ----------
    toolpath : Toolpath, ``feed`` in mm/min (G93 already converted)
    samples : PathSamples
    rapid_feed, max_feed : float, mm/min, from the machine

    Returns
    -------
    speed : (n-1,) float64, mm/s, cap of each step (a step belongs to the
        segment of the sample it arrives at)
    code : (n-1,) int8, :class:`Constraint` FEED or RAPID
    """
    seg = samples.segment[1:]
    kind = toolpath.kind[seg]
    feed = toolpath.feed[seg]
    rapid = kind == SegmentKind.RAPID
    # a feed move without a valid F is an interpreter error already; keep times finite
    with np.errstate(invalid="ignore"):
        feed = np.where(rapid | ~(feed > 0), rapid_feed, np.minimum(feed, max_feed))
    code = np.where(rapid, Constraint.RAPID, Constraint.FEED).astype(np.int8)
    return feed / 60.0, code


def _argmin_rows(rows):
    """Elementwise minimum over a list of (k,) arrays, and the index of the minimum."""
    best = rows[0].copy()
    axis = np.zeros(best.shape, dtype=np.int8)
    for i, r in enumerate(rows[1:], start=1):
        lower = r < best
        np.copyto(best, r, where=lower)
        axis[lower] = i
    return best, axis


def velocity_caps(a: np.ndarray, v_max: np.ndarray):
    """Largest ``x`` (mm²/s²) at which every axis stays within its velocity limit.

    Parameters
    ----------
    a : (q, k) float64, dq/ds
    v_max : (q,) float64, mm/s

    Returns
    -------
    cap_sqr : (k,) float64, mm²/s² (``inf`` where nothing limits)
    axis : (k,) int8, the binding axis
    """
    rows = []
    with np.errstate(divide="ignore"):
        for i in range(len(a)):
            r = np.abs(a[i])
            np.divide(v_max[i], r, out=r)
            rows.append(np.multiply(r, r, out=r))
    return _argmin_rows(rows)


def curvature_caps(b: np.ndarray, a_max: np.ndarray):
    """Largest ``x`` at which ``|b_i| x <= a_max_i`` for every axis (mm²/s²), and its axis.

    ``b`` is (q, k), 1/mm; ``a_max`` (q,) mm/s².
    """
    with np.errstate(divide="ignore"):
        return _argmin_rows([a_max[i] / np.abs(b[i]) for i in range(len(b))])


def bound_terms(a: np.ndarray, b: np.ndarray, a_max: np.ndarray) -> AffineBounds:
    """Affine coefficients of the acceleration interval (see the module docstring).

    Parameters
    ----------
    a, b : (q, k) float64, dq/ds (-) and d²q/ds² (1/mm)
    a_max : (q,) float64, mm/s², or (q, k) for per-point limits

    Returns
    -------
    AffineBounds of (q, k) arrays
    """
    a_max = np.asarray(a_max, dtype=np.float64)
    if a_max.ndim == 1:
        a_max = a_max[:, None]
    absa = np.abs(a)
    moving = absa > _A_TINY
    inv = np.zeros_like(absa)
    np.divide(1.0, absa, out=inv, where=moving)
    alpha = np.multiply(a_max, inv)
    alpha[~moving] = np.inf
    bs = np.where(a < 0, -b, b)
    bs *= inv
    acc_beta = np.maximum(bs, 0.0)
    np.negative(bs, out=bs)
    dec_beta = np.maximum(bs, 0.0, out=bs)
    return AffineBounds(acc_alpha=alpha, acc_beta=acc_beta, dec_alpha=alpha, dec_beta=dec_beta)


def evaluate_bounds(terms: AffineBounds, x_hat: np.ndarray, with_axes: bool = False):
    """Acceleration and deceleration bounds valid for every ``x <= x_hat``.

    Parameters
    ----------
    terms : AffineBounds, (q, k) arrays
    x_hat : (k,) float64, mm²/s²
    with_axes : bool, also return the binding axes

    Returns
    -------
    acc, dec : (k,) float64, mm/s², clipped at 0
    acc_axis, dec_axis : (k,) int8 (only ``with_axes``)
    """
    q = terms.acc_alpha.shape[0]
    if with_axes:
        acc, acc_axis = _argmin_rows([terms.acc_alpha[i] - terms.acc_beta[i] * x_hat
                                      for i in range(q)])
        dec, dec_axis = _argmin_rows([terms.dec_alpha[i] - terms.dec_beta[i] * x_hat
                                      for i in range(q)])
        return np.maximum(acc, 0.0), np.maximum(dec, 0.0), acc_axis, dec_axis
    out = []
    for alpha, beta in ((terms.acc_alpha, terms.acc_beta), (terms.dec_alpha, terms.dec_beta)):
        best = np.multiply(beta[0], x_hat)
        np.subtract(alpha[0], best, out=best)
        tmp = np.empty_like(best)
        for i in range(1, q):
            np.multiply(beta[i], x_hat, out=tmp)
            np.subtract(alpha[i], tmp, out=tmp)
            np.minimum(best, tmp, out=best)
        out.append(np.maximum(best, 0.0, out=best))
    return out[0], out[1]


def pair_steps(at_sample: np.ndarray, leaving: np.ndarray | None = None,
               leaving_at: np.ndarray | None = None) -> np.ndarray:
    """Per-step minimum of a per-sample quantity over the step's two ends.

    Parameters
    ----------
    at_sample : (n,) float64, the quantity at each sample (arriving side)
    leaving : (j,) float64, optional, its value on the leaving side of the
        junction samples ``leaving_at`` ((j,) int): the step that starts there
        sees that value instead

    Returns
    -------
    (n-1,) float64
    """
    start = at_sample[:-1]
    if leaving is not None and len(leaving_at):
        start = start.copy()
        start[leaving_at] = leaving
    return np.minimum(start, at_sample[1:])
