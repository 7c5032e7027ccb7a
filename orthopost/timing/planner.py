r"""The planner core: the fastest speed profile along the samples under per-step bounds.

The planner essay
=================

What it computes
----------------
The tool moves along the densified path; ``s`` (mm) is path length, and the
unknown is the tool speed ``s_dot`` at each of the ``n`` samples.  We plan its
square, ``x = s_dot²`` (mm²/s², ``*_sqr`` in names, like grbl's
``entry_speed_sqr``), because with a constant path acceleration ``u = s_ddot``
(mm/s²) over a step of length ``ds`` the squares move linearly::

    x[k+1] = x[k] + 2 u[k] ds[k]                                      (1)

A profile is feasible when, at every sample, ``x[k] <= cap_sqr[k]`` (programmed
feed, rapid feed, every axis' velocity limit, the curvature cap, corners,
stops) and, on every step, ``-dec[k] <= u[k] <= acc[k]``.  A typical block
between two exact stops looks like this (speed against path length)::

    s_dot
      ^            F ........................................
      |              ________________________     _____
      |             /                        \   /     \     actuator
      |            /                          \_/       \    cap dips
      |           /    accelerate: u = acc     cap        \   here
      |          /                                         \
      |         /                      decelerate: u = -dec \
      +--------o---------------------------------------------o------> s
             stop                                          stop
             x = 0          cruise at min(caps)            x = 0

The passes
----------
**Backward pass** (look-ahead): the tool must be able to slow down in time for
every cap ahead of it: ``x[k] <= x[k+1] + 2 dec[k] ds[k]``.  Unrolled, with
``G[k] = sum_{i<k} 2 dec[i] ds[i]``::

    x_b[k] = min_{j >= k} (cap_sqr[j] + G[j]) - G[k]                    (2)

a reversed cumulative minimum (``np.minimum.accumulate``), no Python loop.

**Forward pass**: from rest, the tool can only speed up as fast as ``acc``
allows: ``x[k+1] <= x[k] + 2 acc[k] ds[k]``.  With ``H[k] = sum_{i<k} 2 acc[i]
ds[i]``, applied to the backward result (DESIGN.md §3)::

    x[k] = H[k] + min_{j <= k} (x_b[j] - H[j])                          (3)

The result is the pointwise largest feasible profile for the given bounds.
Any feasible profile lies below ``x_b`` and then below ``x``.  And ``x`` is
feasible: (3) gives ``x[k+1] <= x[k] + 2 acc ds`` by construction; where
``x[k+1] = x_b[k+1]``, ``x[k] <= x_b[k] <= x_b[k+1] + 2 dec ds`` by (2), and
elsewhere ``x[k+1] >= x[k]``, so no deceleration bound is broken.

The speed-dependent term
------------------------
Actuator accelerations are ``a u + b x`` (``a = rho'(s)``, ``b = rho''(s)``),
so the bounds on ``u`` depend on ``x`` itself
(:mod:`orthopost.timing.constraints`).  We remove that dependence by planning
against an upper estimate ``x_hat >= x``: with ``x`` known to stay below
``x_hat``, the bounds ``acc(x_hat)``, ``dec(x_hat)`` are valid constants per
step, and adding ``x_hat`` to the caps *guarantees* ``x <= x_hat``.  Every
iterate is therefore feasible; the iteration only makes it faster::

    x_hat[0]   = top caps                   (exact where b is small; an arc
                                             whose curvature cap binds is left
                                             no acceleration at all)
    x_hat[m+1] = x[m] + RELAX (top - x[m])  (halfway back towards the caps)

Exact stops cut the path into independent stretches (``x = 0`` at both ends
of each, in every iterate), so each stretch keeps its own fastest iterate.

Corners
-------
(:mod:`orthopost.timing.corners`; docs/time-law.md §3.)  An exact stop is
``cap_sqr = 0``: G61.1 everywhere, G61 where the deflection ``phi`` exceeds
``CORNER_ANGLE``, dwells, start and end.  A passed corner (G64) is capped twice::

          t_in              The samples pass through the vertex, so the
    ------------->o         direction change happens over the two steps
                   \        around it; its finite-difference acceleration
             phi    \ t_out   (a_out - a_in) x / ds_mean
                     v      may take CORNER_SHARE of each axis' limit:
                              corner_speed_sqr <= 0.5 a_max ds_mean / |a_out - a_in|

and a controller blending it by the arc tangent to both segments that passes
``delta`` (G64 P) from the vertex has ``r = delta cos(phi/2) / (1 - cos(phi/2))``
(the arc's centre lies at ``r / cos(phi/2)`` from the vertex), on which every
axis sees ``b = d²q/ds²`` of curvature ``1/r``::

    corner_speed_sqr <= a_max / max over the arc |b|

The two steps next to a passed corner keep only the acceleration it leaves,
``a_max - |a_out - a_in| corner_speed_sqr / ds_mean``.

Time
----
Inside a step the plan only fixes the end speeds ``v = sqrt(x)``.  The step is
run as fast as its bounds allow without leaving ``[v[k], v[k+1]]``: at the
full bound until the higher speed is reached, then at that speed::

    dt = |v[k+1] - v[k]| / a  +  (ds - |x[k+1] - x[k]| / (2 a)) / max(v)

(``a = acc`` speeding up, ``dec`` slowing down; where the bound binds over the
whole step this is ``2 ds / (v[k] + v[k+1])``).  That is exact for a
trapezoid that switches inside a step, so a straight move's time is its closed
form whatever the sampling.  The finite-difference acceleration of
consecutive steps stays within the bound, because the difference of the mean
speeds of two adjacent intervals, over half their total length, never exceeds
the largest acceleration inside them.  A step that starts and ends at rest (a
one-step move between two stops) is run as accelerate-(cruise)-decelerate:
``dt = 2 sqrt(ds / a)`` or, if its speed cap ``v_c`` is lower,
``ds / v_c + v_c / a``.

Compiled loops
--------------
Each pass is one compiled loop (:mod:`orthopost.timing._kernels`, numba): the
cumulative sums and minima of (2) and (3) are the sequential recurrences, in
order, so the result is the same to the last bit as the numpy ``cumsum`` /
``minimum.accumulate`` form they replaced (tests/timing/test_kernels.py).  An
iterate is four loops over the samples: the estimate and every step's bounds
(on both cores: each sample and step is independent), with the acceleration terms derived
from ``rho'``, ``rho''`` and the chords on the way instead of read from stored
rows (:class:`~orthopost.timing.constraints.LazyTerms`); ``G`` forward and the
backward pass; the forward pass with the step times and the stretch sums.  An
iterate's full-length arrays are one (5, n) block: ``x``, ``x_hat``, ``dt`` and its
step bounds ``acc``, ``dec`` (``G`` lives in ``x`` and the backward result in ``dt``
until they are replaced); the best stretches are copied with their bounds, so no
bound is evaluated twice at the same estimate.

Units: mm, s; ``*_sqr`` is mm²/s²; accelerations mm/s².
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._memory import empty
from .constraints import AffineBounds, LazyTerms

__all__ = ["passes", "Problem", "Profile", "solve", "step_times", "RELAX", "ITERATIONS",
           "PLAN_MARGIN", "ITERATION_RTOL", "step_bounds"]

#: Fraction of the gap to the caps that the next estimate x_hat takes back.
RELAX = 0.5

#: Iterations of the x_hat refinement (the first included).  On lines the
#: second iterate is already within 0.1 % of the limit; on a 2 mm circle whose
#: centripetal term binds everywhere, six iterates come within 2 % of toppra
#: (tests/timing/test_toppra.py), eight within 1.5 %.  On CAM-style HSM output
#: the loop stops after two (the second gains ~2e-5 of the cycle time, moving
#: 3-17 % of the samples): one iterate alone would not give the same plan.
ITERATIONS = 6

#: Stop iterating once an iterate gains less than this fraction of the cycle
#: time (on the sample programs and CAM-style HSM output the second iterate
#: already gains < 1e-4; small arcs whose centripetal term binds keep going).
ITERATION_RTOL = 1e-4

#: The planner aims this fraction inside every acceleration limit, so that
#: rounding in the cumulative sums (relative 1e-16 of sums of up to 1e13
#: mm²/s²) never shows as a violation of 1e-9 relative: 1 ppm of speed.
PLAN_MARGIN = 1e-6


def passes(ds: np.ndarray, cap_sqr: np.ndarray, acc: np.ndarray, dec: np.ndarray) -> np.ndarray:
    """Backward and forward passes in closed form (equations (2) and (3)).

    One compiled loop per pass (``timing._kernels.passes``), in the order of the
    sequential recurrences.

    Parameters
    ----------
    ds : (n-1,) float64, mm, step lengths
    cap_sqr : (n,) float64, mm²/s², finite, >= 0
    acc, dec : (n-1,) float64, mm/s², >= 0, bounds of ``u`` on each step

    Returns
    -------
    x : (n,) float64, mm²/s², the largest profile below ``cap_sqr`` whose
        steps satisfy ``-dec <= (x[k+1] - x[k]) / (2 ds) <= acc``
    """
    from . import _kernels as K

    n = len(cap_sqr)
    if n == 0:
        return np.zeros(0)
    cap = np.ascontiguousarray(cap_sqr, dtype=np.float64)
    x, xb = np.empty(n), np.empty(n)
    f64 = np.ascontiguousarray
    K.passes(f64(ds, dtype=np.float64), cap, cap, float(cap.max()), f64(acc, dtype=np.float64),
             f64(dec, dtype=np.float64), cap, np.zeros(n, dtype=bool), False, x, xb,
             np.empty(0), np.zeros(1))
    return x


@dataclass(frozen=True)
class Problem:
    """One planning problem: caps at samples, affine acceleration bounds at both step ends.

    Attributes
    ----------
    ds : (n-1,) float64, mm
    top_sqr : (n,) float64, mm²/s², every cap (feed, velocity, curvature,
        corners; 0 at stops)
    free_sqr : (n,) float64, mm²/s², the speed caps only (feed and velocity):
        what a one-step move between two stops may reach
    terms : AffineBounds, (q, n), at each sample on its arriving side (at
        blended junctions with the acceleration their corner leaves); or a
        :class:`~orthopost.timing.constraints.LazyTerms`, which derives the
        sample and step terms where they are used (``step_terms`` is then None)
    leave_at : (J,) int64, samples whose leaving step sees other coefficients
    leave_terms : AffineBounds, (q, J), those coefficients
    step_terms : AffineBounds, (q, n-1), optional: bounds of each step as a
        whole, evaluated at the larger estimate of its two ends (the actuator
        law puts the *chord* slope ``(rho[k+1] - rho[k]) / ds`` here, which is
        what finite differences of rho(t) see)
    """

    ds: np.ndarray
    top_sqr: np.ndarray
    free_sqr: np.ndarray
    terms: AffineBounds
    leave_at: np.ndarray
    leave_terms: AffineBounds
    step_terms: AffineBounds | None = None

    def materialized(self) -> "Problem":
        """The same problem with stored terms (``terms``, ``step_terms`` AffineBounds)."""
        if not isinstance(self.terms, LazyTerms):
            return self
        from dataclasses import replace

        terms, step = self.terms.materialize()
        return replace(self, terms=terms, step_terms=step)


@dataclass(frozen=True)
class Profile:
    """A solved profile: ``x`` (n,) mm²/s², the step bounds it was planned with
    (``acc``, ``dec`` (n-1,) mm/s², at ``x_hat`` (n,)), the step times ``dt``
    (n-1,) s and the motion time."""

    x: np.ndarray
    x_hat: np.ndarray
    acc: np.ndarray
    dec: np.ndarray
    dt: np.ndarray
    time: float
    iterations: int
    #: (3, n) float64 scratch of an iterate that is dead: the caller may reuse its pages
    spare: np.ndarray | None = None


def _c(a):
    return np.ascontiguousarray(a, dtype=np.float64)


class _Bounds:
    """A problem's terms as the compiled step bounds take them (contiguous float64)."""

    def __init__(self, problem: Problem, n):
        t = problem.terms
        self.lazy = t.args() if isinstance(t, LazyTerms) else None
        if self.lazy is None:
            self.t_alpha, self.t_beta = _c(t.alpha), _c(t.beta)
        at = np.asarray(problem.leave_at, dtype=np.int64)
        lt = problem.leave_terms
        if len(at) and np.any(at[1:] < at[:-1]):  # the kernel walks them in order
            order = np.argsort(at, kind="stable")
            at, lt = at[order], lt.take(order)
        self.at = np.ascontiguousarray(at)
        if len(at):
            self.l_alpha, self.l_beta = _c(lt.alpha), _c(lt.beta)
        else:
            q = t.a.shape[0] if self.lazy is not None else self.t_alpha.shape[0]
            self.l_alpha, self.l_beta = np.zeros((q, 1)), np.zeros((q, 1))
        if self.lazy is not None:
            return
        st = problem.step_terms
        self.has_step = st is not None
        if st is not None:
            self.s_alpha, self.s_beta = _c(st.alpha), _c(st.beta)
        else:
            self.s_alpha, self.s_beta = self.t_alpha, self.t_beta  # not read

    def into(self, x_hat, acc, dec, same=None, prev=None):
        """Bounds (n-1,) mm/s² of every step at ``x_hat`` (n,) into ``acc``, ``dec``.

        ``same`` (n,) bool and ``prev`` (acc, dec) (n-1,): the bounds of an estimate
        that equals ``x_hat`` where ``same``; the steps with both ends there take them
        (lazy terms only; they are a function of the two estimates)."""
        from . import _kernels as K

        if self.lazy is not None:
            skip = same is not None
            if not skip:
                same, prev = _NO_SAME, (acc, dec)
            K.split(K.lazy_bounds_range, len(acc), x_hat, *self.lazy, self.at, self.l_alpha,
                    self.l_beta, acc, dec, same, skip, prev[0], prev[1])
            return
        K.split(K.step_bounds_range, len(acc), x_hat, self.t_alpha, self.t_beta,
                self.at, self.l_alpha, self.l_beta, self.has_step, self.s_alpha,
                self.s_beta, acc, dec)


_NO_SAME = np.zeros(1, dtype=bool)


def step_bounds(problem: Problem, x_hat: np.ndarray):
    """Acceleration and deceleration bounds (n-1,) mm/s² of every step, valid for ``x <= x_hat``."""
    n = len(x_hat)
    acc, dec = np.empty(n - 1), np.empty(n - 1)
    _Bounds(problem, n).into(_c(x_hat), acc, dec)
    return acc, dec


def step_times(ds, x, acc, dec, free_sqr) -> np.ndarray:
    """Duration (n-1,) s of every step (see "Time" in the essay).

    Parameters
    ----------
    ds : (n-1,) mm; x : (n,) mm²/s²; acc, dec : (n-1,) mm/s²;
    free_sqr : (n,) mm²/s², speed caps without stops
    """
    from . import _kernels as K

    k = len(ds)
    dt = np.empty(k)
    K.split(K.step_times_range, k, _c(ds), _c(x), _c(acc), _c(dec), _c(free_sqr), dt)
    return dt


class _Iterate:
    """The full-length arrays of one iterate: rows of one (5, n) block (``x``,
    ``x_hat``, ``dt`` in the third row, which holds the passes' backward result
    until the step times replace it, and the step bounds ``acc``, ``dec`` it was planned
    with, so that the best stretches keep their own bounds and none is evaluated again)."""

    def __init__(self, n):
        self.block = empty((5, n))
        self.x, self.x_hat, self.dt_buf = self.block[:3]
        self.dt = self.dt_buf[:n - 1]
        self.acc, self.dec = self.block[3, :n - 1], self.block[4, :n - 1]
        self.fresh = True  # its pages not yet touched


def solve(problem: Problem, iterations: int = ITERATIONS) -> Profile:
    """Plan the fastest profile (iterating the estimate ``x_hat``; see the essay).

    Exact stops (``top_sqr == 0``) cut the path into independent stretches;
    each stretch keeps the fastest of its iterates, every one of which
    respects every bound.  Each iterate is a few compiled loops over the
    samples (``timing._kernels``).

    Each iterate keeps its step bounds beside its profile (:class:`_Iterate`): the
    result's bounds are those its stretches were planned with.
    """
    from . import _kernels as K

    top = _c(problem.top_sqr)
    ds, free = _c(problem.ds), _c(problem.free_sqr)
    n = len(top)
    if n == 0:
        z = np.zeros(0)
        return Profile(x=z, x_hat=top, acc=z, dec=z, dt=z, time=0.0, iterations=0)
    if n == 1:
        z = np.zeros(0)
        return Profile(x=np.zeros(1), x_hat=np.array(top, copy=True), acc=z, dec=z, dt=z,
                       time=0.0, iterations=1)
    stop = np.less_equal(top, 0.0, out=empty(n, dtype=bool))
    n_regions = max(int(np.count_nonzero(stop[1:])) + 1, 1)  # a stop starts a stretch
    best_time = np.full(n_regions, np.inf)
    bounds = _Bounds(problem, n)
    best = _Iterate(n)
    cur = best
    spare = None
    same = None
    done = 0
    prev_x = None
    for it in range(max(int(iterations), 1)):
        # the estimate, its caps' largest value, and every step's bounds
        x_hat = cur.x_hat
        # (the iterate's x and dt rows are touched on both cores on the way: the
        # sequential passes below write them first)
        # from the second on, the samples whose estimate is unchanged (bit for bit) are
        # marked: a step with both ends marked keeps the previous iterate's bounds (those
        # of ``best`` after the first iterate, else still in ``cur``'s rows)
        if prev_x is None:
            old, prev = x_hat, None
        else:
            old = best.x_hat if cur.fresh else x_hat
            prev = (best.acc, best.dec) if cur.fresh else (cur.acc, cur.dec)
            if same is None:
                same = np.empty(n, dtype=bool)
        parts = K.split(K.estimate_range, n, top, top if prev_x is None else prev_x, RELAX,
                        prev_x is None, x_hat, cur.fresh, cur.x, cur.dt_buf, old,
                        _NO_SAME if same is None else same)
        cur.fresh = False
        cap_max = np.max(parts)  # (NaN propagates, as within a range)
        bounds.into(x_hat, cur.acc, cur.dec, *(() if prev is None else (same, prev)))
        # the passes, each step timed and summed per stretch as soon as its ends are final
        t_region = np.zeros(n_regions)
        K.passes(ds, top, x_hat, float(cap_max), cur.acc, cur.dec, free, stop, True, cur.x,
                 cur.dt_buf, cur.dt, t_region)
        t_region = np.where(np.isfinite(t_region), t_region, np.inf)  # a stretch that cannot move
        better = t_region < best_time
        done += 1
        gain = float(np.sum(best_time[better] - t_region[better])) if it else np.inf
        best_time = np.minimum(best_time, t_region)
        last = it + 1 >= max(int(iterations), 1) or (
            it and not gain > ITERATION_RTOL * float(best_time.sum()))
        if cur is not best and better.any():
            if last:  # cur.x is not needed any more: merge into cur and keep it
                _merge(cur, best, ~better, stop)
                best, cur = cur, best
            else:
                _merge(best, cur, better, stop)
        if last:
            break  # nothing left to gain: the estimate no longer holds anything back
        prev_x = cur.x
        if cur is best:
            cur = spare = _Iterate(n)
        else:
            # the next estimate is computed from cur.x into cur.x_hat before cur.x
            # is overwritten, so one spare iterate suffices
            cur = spare
    dead = cur.block[:3] if cur is not best else None
    return Profile(x=best.x, x_hat=best.x_hat, acc=best.acc, dec=best.dec, dt=best.dt,
                   time=float(best.dt.sum()), iterations=done, spare=dead)


def _merge(dst: _Iterate, src: _Iterate, take, stop):
    """Copy ``src`` into ``dst`` on the stretches where ``take`` (per stretch) is True."""
    from . import _kernels as K

    if not take.any():
        return
    K.merge(take, stop, dst.block, src.block)
