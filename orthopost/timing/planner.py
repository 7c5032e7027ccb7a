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

Units: mm, s; ``*_sqr`` is mm²/s²; accelerations mm/s².
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .constraints import AffineBounds, evaluate_bounds, pair_steps

__all__ = ["passes", "Problem", "Profile", "solve", "step_times", "RELAX", "ITERATIONS",
           "PLAN_MARGIN", "ITERATION_RTOL"]

#: Fraction of the gap to the caps that the next estimate x_hat takes back.
RELAX = 0.5

#: Iterations of the x_hat refinement (the first included).  On lines the
#: second iterate is already within 0.1 % of the limit; on a 2 mm circle whose
#: centripetal term binds everywhere, six iterates come within 2 % of toppra
#: (tests/timing/test_toppra.py), eight within 1.5 %.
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
    n = len(cap_sqr)
    if n == 0:
        return np.zeros(0)
    top = float(cap_sqr.max()) if n else 0.0
    # increments beyond the largest cap change nothing; clipping them keeps the
    # cumulative sums (and their rounding) small
    G = np.zeros(n)
    np.cumsum(np.minimum(2.0 * dec * ds, top), out=G[1:])
    tmp = cap_sqr + G
    xb = np.minimum.accumulate(tmp[::-1])[::-1] - G
    H = G  # reuse the buffer
    H[0] = 0.0
    np.cumsum(np.minimum(2.0 * acc * ds, top), out=H[1:])
    np.subtract(xb, H, out=tmp)
    x = np.minimum.accumulate(tmp)
    x += H
    np.minimum(x, cap_sqr, out=x)
    return np.maximum(x, 0.0, out=x)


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
        blended junctions with the acceleration their corner leaves)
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


def step_bounds(problem: Problem, x_hat: np.ndarray):
    """Acceleration and deceleration bounds (n-1,) mm/s² of every step, valid for ``x <= x_hat``."""
    acc_s, dec_s = evaluate_bounds(problem.terms, x_hat)
    if len(problem.leave_at):
        acc_l, dec_l = evaluate_bounds(problem.leave_terms, x_hat[problem.leave_at])
    else:
        acc_l = dec_l = None
    acc = pair_steps(acc_s, acc_l, problem.leave_at)
    dec = pair_steps(dec_s, dec_l, problem.leave_at)
    if problem.step_terms is not None:
        acc_c, dec_c = evaluate_bounds(problem.step_terms, np.maximum(x_hat[:-1], x_hat[1:]))
        np.minimum(acc, acc_c, out=acc)
        np.minimum(dec, dec_c, out=dec)
    return acc, dec


def step_times(ds, x, acc, dec, free_sqr) -> np.ndarray:
    """Duration (n-1,) s of every step (see "Time" in the essay).

    Parameters
    ----------
    ds : (n-1,) mm; x : (n,) mm²/s²; acc, dec : (n-1,) mm/s²;
    free_sqr : (n,) mm²/s², speed caps without stops
    """
    v = np.sqrt(x)
    v0, v1 = v[:-1], v[1:]
    dx = x[1:] - x[:-1]
    a = np.where(dx >= 0, acc, dec)
    vhi = np.maximum(v0, v1)
    with np.errstate(divide="ignore", invalid="ignore"):
        # rho = the step's mean acceleration over its bound (1 = bound over the whole
        # step); the ramp takes rho of the step at the constant-acceleration time t_c
        # and the rest is run at the higher speed: a convex combination, stable
        # when both dx and a round to tiny numbers
        t_c = 2.0 * ds / (v0 + v1)
        rho = np.where(a > 0, np.minimum(np.abs(dx) / (2.0 * a * ds), 1.0), 1.0)
        dt = rho * t_c + (1.0 - rho) * (ds / vhi)
    rest = ~(vhi > 0)
    if rest.any():
        a = np.minimum(acc[rest], dec[rest])
        d = ds[rest]
        vc = np.sqrt(np.minimum(free_sqr[:-1][rest], free_sqr[1:][rest]))
        with np.errstate(divide="ignore", invalid="ignore"):
            bang = 2.0 * np.sqrt(d / a)
            trap = d / vc + vc / a
        dt[rest] = np.where(vc * vc < a * d, trap, bang)
    return dt


def solve(problem: Problem, iterations: int = ITERATIONS) -> Profile:
    """Plan the fastest profile (iterating the estimate ``x_hat``; see the essay).

    Exact stops (``top_sqr == 0``) cut the path into independent stretches;
    each stretch keeps the fastest of its iterates, every one of which
    respects every bound.
    """
    top = problem.top_sqr
    n = len(top)
    stop = top <= 0.0
    region = np.cumsum(stop) - 1  # (n,) stretch of each sample (a stop starts one)
    region[0] = 0
    step_region = region[:-1]
    n_regions = int(region[-1]) + 1
    best_time = np.full(n_regions, np.inf)
    best = None
    x_hat = top
    done = 0
    for it in range(max(int(iterations), 1)):
        acc, dec = step_bounds(problem, x_hat)
        x = passes(problem.ds, np.minimum(top, x_hat), acc, dec)
        dt = step_times(problem.ds, x, acc, dec, problem.free_sqr)
        t_region = np.bincount(step_region, weights=dt, minlength=n_regions)
        t_region = np.where(np.isfinite(t_region), t_region, np.inf)  # a stretch that cannot move
        better = t_region < best_time
        done += 1
        if best is None:
            best = dict(x=x, x_hat=np.array(x_hat, copy=True), acc=acc, dec=dec, dt=dt)
        elif better.any():
            on = better[region]
            on_step = better[step_region]
            np.copyto(best["x"], x, where=on)
            np.copyto(best["x_hat"], x_hat, where=on)
            for name, new in (("acc", acc), ("dec", dec), ("dt", dt)):
                np.copyto(best[name], new, where=on_step)
        gain = float(np.sum(best_time[better] - t_region[better])) if it else np.inf
        best_time = np.minimum(best_time, t_region)
        if it and not gain > ITERATION_RTOL * float(best_time.sum()):
            break  # nothing left to gain: the estimate no longer holds anything back
        x_hat = x + RELAX * (top - x)
    if best is None or n == 0:
        z = np.zeros(max(n - 1, 0))
        return Profile(x=np.zeros(n), x_hat=top, acc=z, dec=z, dt=z, time=0.0, iterations=0)
    return Profile(time=float(best["dt"].sum()), iterations=done, **best)
