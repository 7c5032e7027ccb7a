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
           "evaluate_bounds", "pair_steps", "SampleBounds", "sample_bounds", "chord_at",
           "feed_caps_sqr", "CHUNK", "LazyTerms",
           "segment_feed_sqr", "feed_sqr_at"]

#: Samples per chunk of the constraint building: the (q, CHUNK) temporaries
#: stay in the L2 cache, and only the results are full length.
CHUNK = 32768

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
    """``acc(x_hat) = min_i (alpha_i - max(beta_i, 0) x_hat)``,
    ``dec(x_hat) = min_i (alpha_i - max(-beta_i, 0) x_hat)``.

    The speed-dependent term helps one direction and hurts the other, so one
    signed coefficient holds both: ``alpha`` (q, k) mm/s² and ``beta`` (q, k)
    1/mm (``b sgn(a) / |a|``).  ``acc_beta`` / ``dec_beta`` are its two halves.
    """

    alpha: np.ndarray
    beta: np.ndarray

    @property
    def acc_alpha(self) -> np.ndarray:
        return self.alpha

    dec_alpha = acc_alpha

    @property
    def acc_beta(self) -> np.ndarray:
        return np.maximum(self.beta, 0.0)

    @property
    def dec_beta(self) -> np.ndarray:
        return np.maximum(-self.beta, 0.0)

    def take(self, cols) -> AffineBounds:
        """The bounds of columns ``cols`` only."""
        return AffineBounds(alpha=self.alpha[:, cols], beta=self.beta[:, cols])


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


def feed_caps_sqr(toolpath, samples, rapid_feed: float, max_feed: float,
                  chunk: int | None = None):
    """The caps of :func:`feed_caps` at the samples, squared: the lower of the
    two steps meeting at a sample (the only step at either end).

    The cap is a function of the segment, so it is found per segment and
    gathered chunk by chunk.

    Returns
    -------
    feed_sqr : (n,) float64, mm²/s²
    code : (n,) int8, :class:`Constraint` FEED or RAPID of the step arriving
        at the sample (of the first step at sample 0)
    """
    chunk = CHUNK if chunk is None else max(int(chunk), 1)
    kind = toolpath.kind
    feed = toolpath.feed
    rapid = kind == SegmentKind.RAPID
    with np.errstate(invalid="ignore"):
        speed = np.where(rapid | ~(feed > 0), rapid_feed, np.minimum(feed, max_feed)) / 60.0
    f2 = speed * speed  # (m,)
    code_seg = np.where(rapid, Constraint.RAPID, Constraint.FEED).astype(np.int8)
    seg = samples.segment
    n = len(seg)
    feed_sqr = np.empty(n)
    code = np.empty(n, dtype=np.int8)
    if n < 2:
        return feed_sqr, code
    for lo in range(0, n, chunk):
        hi = min(lo + chunk, n)
        s = seg[lo:min(hi + 1, n)]
        f = f2[s]  # cap of the step arriving at each sample lo .. (hi or n-1)
        k0 = max(lo, 1) - lo
        k1 = min(hi, n - 1) - lo  # inner samples: both steps
        np.minimum(f[k0:k1], f[k0 + 1:k1 + 1], out=feed_sqr[lo + k0:lo + k1])
        code[lo:hi] = code_seg[s[:hi - lo]]
    feed_sqr[0] = f2[seg[1]]
    feed_sqr[-1] = f2[seg[-1]]
    code[0] = code_seg[seg[1]]
    return feed_sqr, code


def segment_feed_sqr(toolpath, rapid_feed: float, max_feed: float):
    """Squared speed cap (m,) mm²/s² of every segment (F, or the rapid feed for G0, as
    :func:`feed_caps_sqr`) and its code (m,) int8, FEED or RAPID."""
    rapid = toolpath.kind == SegmentKind.RAPID
    with np.errstate(invalid="ignore"):
        speed = np.where(rapid | ~(toolpath.feed > 0), rapid_feed,
                         np.minimum(toolpath.feed, max_feed)) / 60.0
    code = np.where(rapid, Constraint.RAPID, Constraint.FEED).astype(np.int8)
    return speed * speed, code


def feed_sqr_at(f2, code_seg, segment, idx):
    """:func:`feed_caps_sqr` at the samples ``idx`` (k,) only: (k,) mm²/s² and (k,) int8,
    from the segments' ``f2``, ``code_seg`` (:func:`segment_feed_sqr`) and the samples'
    ``segment`` (n,)."""
    idx = np.asarray(idx, dtype=np.int64)
    n = len(segment)
    nxt = np.minimum(idx + 1, n - 1)
    f = np.minimum(f2[segment[idx]], f2[segment[nxt]])
    f = np.where(idx == 0, f2[segment[min(1, n - 1)]], f)
    f = np.where(idx == n - 1, f2[segment[n - 1]], f)
    code = code_seg[segment[idx]]
    code = np.where(idx == 0, code_seg[segment[min(1, n - 1)]], code).astype(np.int8)
    return f, code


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


def bound_terms(a: np.ndarray, b: np.ndarray, a_max: np.ndarray, out: AffineBounds | None = None,
                ) -> AffineBounds:
    """Affine coefficients of the acceleration interval (see the module docstring).

    Parameters
    ----------
    a, b : (q, k) float64, dq/ds (-) and d²q/ds² (1/mm)
    a_max : (q,) float64, mm/s², or (q, k) for per-point limits
    out : AffineBounds of (q, k) arrays to write into (chunk views), optional

    Returns
    -------
    AffineBounds of (q, k) arrays
    """
    a_max = np.asarray(a_max, dtype=np.float64)
    if a_max.ndim == 1:
        a_max = a_max[:, None]
    if out is None:
        out = AffineBounds(alpha=np.empty(a.shape), beta=np.empty(a.shape))
    inv = np.abs(a)
    still = ~(inv > _A_TINY)  # the axis does not move along the path here
    if still.any():
        np.divide(1.0, inv, out=inv, where=~still)
        inv[still] = 0.0
    else:
        np.divide(1.0, inv, out=inv)
    alpha = np.multiply(a_max, inv, out=out.alpha)
    if still.any():
        np.copyto(alpha, np.inf, where=still)
    bs = np.multiply(b, inv, out=out.beta)
    np.negative(bs, out=bs, where=a < 0)  # b sgn(a) / |a|
    return out


def _evaluate_into(terms: AffineBounds, x_hat, acc, dec, tmp, tmp2):
    """:func:`evaluate_bounds` (no axes) into ``acc``, ``dec`` with scratch
    ``tmp``, ``tmp2`` (all (k,)), without allocation.

    For finite ``x_hat >= 0`` (every estimate is) ``max(beta, 0) x_hat =
    max(beta x_hat, 0)`` and ``max(-beta, 0) x_hat = -min(beta x_hat, 0)``
    exactly, so one product per axis serves both bounds.
    """
    q = terms.alpha.shape[0]
    for i in range(q):
        w = np.multiply(terms.beta[i], x_hat, out=tmp2)
        dst = acc if i == 0 else tmp
        np.maximum(w, 0.0, out=dst)
        np.subtract(terms.alpha[i], dst, out=dst)
        if i:
            np.minimum(acc, dst, out=acc)
        dst = dec if i == 0 else tmp
        np.minimum(w, 0.0, out=dst)
        np.add(terms.alpha[i], dst, out=dst)
        if i:
            np.minimum(dec, dst, out=dec)
    np.maximum(acc, 0.0, out=acc)
    np.maximum(dec, 0.0, out=dec)
    return acc, dec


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
    q = terms.alpha.shape[0]
    if with_axes:
        acc_beta, dec_beta = terms.acc_beta, terms.dec_beta
        acc, acc_axis = _argmin_rows([terms.alpha[i] - acc_beta[i] * x_hat for i in range(q)])
        dec, dec_axis = _argmin_rows([terms.alpha[i] - dec_beta[i] * x_hat for i in range(q)])
        return np.maximum(acc, 0.0), np.maximum(dec, 0.0), acc_axis, dec_axis
    k = np.shape(x_hat)[0]
    return _evaluate_into(terms, x_hat, np.empty(k), np.empty(k), np.empty(k), np.empty(k))


@dataclass(frozen=True)
class LazyTerms:
    """The acceleration terms of every sample and step, not stored but derived where used.

    At sample ``k`` the terms are :func:`bound_terms` of ``a[:, k]``, ``b[:, k]``; at step
    ``k`` (with ``rho``) of its chord ``(rho[:, k+1] - rho[:, k]) / ds[k]`` (0 where not
    finite) and ``b[:, k+1]``.  The limit is ``a_max`` except at the samples ``at`` and the
    steps ``steps`` (sorted, unique), which have their own (what a corner leaves).

    Attributes
    ----------
    a, b : (q, n) float64, dq/ds (-) and d²q/ds² as the samples see it (1/mm)
    rho : (q, n) float64, mm, or None (no step terms)
    ds : (n-1,) float64, mm
    a_max : (q,) float64, mm/s²
    at : (J,) int64; a_at : (q, J) float64, mm/s²
    steps : (K,) int64; a_steps : (q, K) float64, mm/s²
    """

    a: np.ndarray
    b: np.ndarray
    rho: np.ndarray | None
    ds: np.ndarray
    a_max: np.ndarray
    at: np.ndarray
    a_at: np.ndarray
    steps: np.ndarray
    a_steps: np.ndarray

    def args(self):
        """The kernels' arguments: a, b, rho, ds, a_max, at, a_at, steps, a_steps, has_step."""
        q = self.a.shape[0]
        c = np.ascontiguousarray
        rho = self.a if self.rho is None else self.rho
        a_at = self.a_at if len(self.at) else np.zeros((q, 1))
        a_steps = self.a_steps if len(self.steps) else np.zeros((q, 1))
        return (self.a, self.b, rho, self.ds, self.a_max, c(self.at, dtype=np.int64),
                c(a_at, dtype=np.float64), c(self.steps, dtype=np.int64),
                c(a_steps, dtype=np.float64), self.rho is not None)

    def take(self, idx) -> AffineBounds:
        """The sample terms of columns ``idx`` (k,) int."""
        idx = np.asarray(idx)
        am = np.repeat(np.asarray(self.a_max, dtype=np.float64)[:, None], len(idx), axis=1)
        if len(self.at) and len(idx):
            pos = np.minimum(np.searchsorted(self.at, idx), len(self.at) - 1)
            hit = self.at[pos] == idx
            am[:, hit] = self.a_at[:, pos[hit]]
        return bound_terms(self.a[:, idx], self.b[:, idx], am)

    def materialize(self):
        """Stored terms: (AffineBounds (q, n), AffineBounds (q, n-1) or None)."""
        from . import _kernels as K

        q, n = self.a.shape
        a, b, rho, ds, a_max, at, a_at, steps, a_steps, has_step = self.args()
        terms = AffineBounds(alpha=np.empty((q, n)), beta=np.empty((q, n)))
        step = (AffineBounds(alpha=np.empty((q, n - 1)), beta=np.empty((q, n - 1)))
                if has_step else None)
        s_a, s_b = (step.alpha, step.beta) if has_step else (np.empty((q, 1)), np.empty((q, 1)))
        K.split(K.terms_range, n, a, b, rho, ds, a_max, at, a_at, steps, a_steps, has_step,
                terms.alpha, terms.beta, s_a, s_b)
        return terms, step


@dataclass(frozen=True)
class SampleBounds:
    """Per-sample and per-step limits of one set of axes (``q`` axes, ``n`` samples).

    Attributes
    ----------
    vel : (n,) float64, mm²/s², velocity cap (also by steep chords)
    vel_axis : (n,) int8, its axis
    b : (q, n) float64, 1/mm, d²q/ds² as the samples see it (the analytic
        ``b`` where chords are not checked)
    curv : (n,) float64, mm²/s², curvature cap; curv_axis (n,) int8
    terms : LazyTerms, the acceleration terms of every sample (arriving side) and,
        with ``rho``, every step (its chord), without junction corrections
    free, top : (n,) float64, mm²/s², or None: ``min(feed, vel)`` and
        ``min(free, curv)`` (with the ``feed`` argument of :func:`sample_bounds`)
    """

    vel: np.ndarray
    vel_axis: np.ndarray
    b: np.ndarray
    curv: np.ndarray
    curv_axis: np.ndarray
    terms: LazyTerms
    free: np.ndarray | None = None
    top: np.ndarray | None = None


def _min_into(best, best_axis, row, row_axis):
    """``best = min(best, row)``, ``best_axis = row_axis`` where ``row`` is strictly lower."""
    lower = row < best
    np.copyto(best, row, where=lower)
    np.copyto(best_axis, row_axis, where=lower)


def readonly(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (the kernels are compiled once for read-only inputs)."""
    if not a.flags.writeable:
        return a
    v = a.view()
    v.flags.writeable = False
    return v


def sample_bounds(a: np.ndarray, b: np.ndarray, v_max: np.ndarray, a_max: np.ndarray,
                  ds: np.ndarray, rho: np.ndarray | None = None, at: np.ndarray | None = None,
                  feed=None) -> SampleBounds:
    """Velocity and curvature caps and acceleration terms of every sample and step.

    One compiled loop over the samples (``timing._kernels.sample_bounds_range``, or
    ``sample_bounds3_range`` for three axes, on both cores), with the same arithmetic as :func:`velocity_caps`,
    :func:`curvature_caps` and :func:`bound_terms` on whole arrays.  With ``rho`` (the
    actuators), each step's chord ``(rho[k+1] - rho[k]) / ds`` is what finite
    differences of rho(t) see, and three things follow from it:

    * where a chord is steeper than ``a`` at both its ends (by 1e-4), it caps
      the velocity at both ends (samples a hair off the smooth path);
    * ``b`` becomes the discrete curvature where that is larger in magnitude:
      the turn of two neighbouring chords over the mean step (the junction
      samples ``at`` keep the analytic value: the junction model covers them);
    * each step gets its own terms: its chord, with ``b`` at its end sample.

    Parameters
    ----------
    a, b : (q, n) float64, dq/ds (-) and d²q/ds² (1/mm)
    v_max, a_max : (q,) float64, mm/s and mm/s²
    ds : (n-1,) float64, mm
    rho : (q, n) float64, mm, optional (see above)
    at : (J,) int64, sorted junction samples (with ``rho``)
    feed : (f2 (m,) mm²/s², segment (n,) int), optional: the squared feed cap of every
        segment (:func:`segment_feed_sqr`) and the samples' segments; then ``free``
        and ``top`` are filled (see :class:`SampleBounds`)

    The junctions' own corrections (their leaving side, what a corner leaves)
    are the caller's.
    """
    from . import _kernels as K

    q, n = a.shape
    f64 = np.ascontiguousarray
    a = readonly(f64(a, dtype=np.float64))
    b = readonly(f64(b, dtype=np.float64))
    v_max = f64(v_max, dtype=np.float64)
    a_max = f64(a_max, dtype=np.float64)
    ds = f64(ds, dtype=np.float64)
    from ._memory import empty

    vel = empty(n)
    vel_axis = empty(n, dtype=np.int8)
    curv = empty(n)
    curv_axis = empty(n, dtype=np.int8)
    chords = rho is not None and n >= 2
    discrete = chords and n >= 3
    b_seen = empty((q, n)) if discrete else b
    at = np.zeros(0, dtype=np.int64) if at is None else np.ascontiguousarray(at, dtype=np.int64)
    if len(at) > 1 and np.any(at[1:] < at[:-1]):  # the kernel walks them in order
        at = np.sort(at)
    rho_c = readonly(f64(rho, dtype=np.float64)) if chords else a
    if feed is not None and n >= 2:
        f2 = np.ascontiguousarray(feed[0], dtype=np.float64)
        seg = np.ascontiguousarray(feed[1])
        free, top = empty(n), empty(n)
    else:
        f2, seg, free, top = np.zeros(0), np.zeros(1, dtype=np.int32), np.zeros(0), np.zeros(0)
    fn = K.sample_bounds3_range if q == 3 else K.sample_bounds_range  # (the axes written out)
    K.split(fn, n, a, b, rho_c, ds, v_max, a_max, at, chords, discrete,
            vel, vel_axis, b_seen if discrete else np.empty((q, 1)), curv, curv_axis, f2, seg,
            free, top)
    if not len(f2):
        free = top = None
    none = np.zeros(0, dtype=np.int64)
    # the kernels read the terms' inputs through read-only views: one compiled signature
    # for every law (the joints' arrays are read-only, the law's own are not)
    terms = LazyTerms(a=readonly(a), b=readonly(b_seen), rho=readonly(rho_c) if chords else None,
                      ds=ds, a_max=a_max, at=none, a_at=np.zeros((q, 0)), steps=none,
                      a_steps=np.zeros((q, 0)))
    return SampleBounds(vel=vel, vel_axis=vel_axis, b=b_seen, curv=curv, curv_axis=curv_axis,
                        terms=terms, free=free, top=top)


def chord_at(rho: np.ndarray, ds: np.ndarray, steps: np.ndarray) -> np.ndarray:
    """Chord slopes (q, k) of ``rho`` (q, n) over ``steps`` (k,), 0 where not finite."""
    with np.errstate(divide="ignore", invalid="ignore"):
        c = rho[:, steps + 1] - rho[:, steps]
        c /= ds[steps]
    return np.where(np.isfinite(c), c, 0.0)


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
