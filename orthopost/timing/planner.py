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

Chunks
------
Every loop runs over chunks of :data:`PLAN_CHUNK` samples, so that its
temporaries stay in the L2 cache and no full-length temporary is ever made;
only the iterates (``x``, ``x_hat``, ``acc``, ``dec``, ``dt``) are full
length.  The cumulative sums and minima of (2) and (3) carry their running
value into the next chunk by adding it to (comparing it with) the chunk's
first element, which is exactly the sequential arithmetic of the whole-array
form, and the stretch times are summed in order the same way: the result is
the same to the last bit whatever the chunk size.  The backward result lives
in the ``dt`` buffer until the forward pass's step times replace it (one chunk
behind), and ``G`` in ``x`` until ``x`` replaces it.

Units: mm, s; ``*_sqr`` is mm²/s²; accelerations mm/s².
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .constraints import AffineBounds, _evaluate_into, evaluate_bounds

__all__ = ["passes", "Problem", "Profile", "solve", "step_times", "RELAX", "ITERATIONS",
           "PLAN_MARGIN", "ITERATION_RTOL", "PLAN_CHUNK", "step_bounds"]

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


#: Samples per chunk of the planner's loops (bounds, passes, step times): the
#: chunk's temporaries stay in the L2 cache; only the iterates are full length.
PLAN_CHUNK = 32768


def passes(ds: np.ndarray, cap_sqr: np.ndarray, acc: np.ndarray, dec: np.ndarray,
           chunk: int | None = None) -> np.ndarray:
    """Backward and forward passes in closed form (equations (2) and (3)).

    Chunk by chunk: the cumulative sums and minima carry their running value
    from one chunk into the next (added to / compared with its first element),
    so the result is the same as on whole arrays, to the last bit.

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
    chunk = PLAN_CHUNK if chunk is None else max(int(chunk), 1)
    x = np.empty(n)
    xb = np.empty(n)
    _Passes(ds, chunk).run(lambda sl: cap_sqr[sl], float(cap_sqr.max()), acc, dec, x, xb)
    return x


class _Passes:
    """The chunked passes over one grid of ``n`` samples (``ds`` (n-1,) mm)."""

    def __init__(self, ds, chunk):
        self.ds, self.chunk = ds, chunk
        self.n = len(ds) + 1
        m = min(chunk, self.n) + 1
        self.inc, self.tmp, self.h = np.empty(m), np.empty(m), np.empty(m)

    def _increments(self, bound, lo, hi, top):
        """min(2 bound ds, top) of steps lo-1 .. hi-2 as the cumulative sum's
        entries ``lo .. hi-1`` (entry 0 is 0)."""
        k = hi - lo
        inc = self.inc[:k]
        s0 = max(lo - 1, 0)
        off = s0 - (lo - 1)  # 1 in the first chunk (entry 0 has no step)
        if off:
            inc[0] = 0.0
        seg = inc[off:]
        np.multiply(bound[s0:hi - 1], 2.0, out=seg)  # 2.0 * bound, the same product
        seg *= self.ds[s0:hi - 1]
        np.minimum(seg, top, out=seg)
        return inc

    def run(self, cap, top, acc, dec, x, xb, after=None):
        """Fill ``x`` (n,) with the passes' profile below ``cap(slice)``.

        ``xb`` (n,) is scratch (the backward result); ``x`` holds G first.
        ``after(lo, hi)``, if given, is called once ``x[lo:hi]`` is final
        (chunks in order).
        """
        n, chunk = self.n, self.chunk
        carry = 0.0
        for lo in range(0, n, chunk):  # G: cumulative sum of the deceleration increments
            hi = min(lo + chunk, n)
            inc = self._increments(dec, lo, hi, top)
            inc[0] += carry
            np.cumsum(inc, out=x[lo:hi])
            carry = x[hi - 1]
        run_min = np.inf
        tmp = self.tmp
        for hi in range(n, 0, -chunk):  # backward: reversed cumulative minimum of cap + G
            lo = max(hi - chunk, 0)
            k = hi - lo
            t = tmp[:k]
            np.add(cap(slice(lo, hi)), x[lo:hi], out=t)
            r = t[::-1]
            r[0] = min(r[0], run_min)
            np.minimum.accumulate(r, out=r)
            run_min = t[0]
            np.subtract(t, x[lo:hi], out=xb[lo:hi])
        carry, run_min = 0.0, np.inf
        h = self.h
        for lo in range(0, n, chunk):  # forward: H, then H + cumulative minimum of xb - H
            hi = min(lo + chunk, n)
            k = hi - lo
            inc = self._increments(acc, lo, hi, top)
            inc[0] += carry
            H = np.cumsum(inc, out=h[:k])
            carry = H[k - 1]
            t = tmp[:k]
            np.subtract(xb[lo:hi], H, out=t)
            t[0] = min(t[0], run_min)
            np.minimum.accumulate(t, out=t)
            run_min = t[k - 1]
            out = x[lo:hi]
            np.add(t, H, out=out)
            np.minimum(out, cap(slice(lo, hi)), out=out)
            np.maximum(out, 0.0, out=out)
            if after is not None:
                after(lo, hi)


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


class _Scratch:
    """Chunk-sized temporaries, allocated once per solve."""

    def __init__(self, m):
        self.buf = [np.empty(m + 1) for _ in range(10)]
        self.flag = [np.empty(m + 1, dtype=bool) for _ in range(2)]


def _step_bounds_into(problem: Problem, x_hat, lo, hi, acc, dec, leave, sc: _Scratch):
    """Bounds of steps ``lo .. hi-1`` (as :func:`step_bounds`) into ``acc``,
    ``dec`` (views of those steps); ``leave`` = (acc_l, dec_l) of the junctions."""
    k = hi - lo
    b = sc.buf
    acc_s, dec_s = b[0][:k + 1], b[1][:k + 1]
    xs = x_hat[lo:hi + 1]
    t = problem.terms
    _evaluate_into(t.take(slice(lo, hi + 1)), xs, acc_s, dec_s, b[2][:k + 1], b[3][:k + 1])
    at = problem.leave_at
    i0, i1 = np.searchsorted(at, lo), np.searchsorted(at, hi)
    if i1 > i0:  # junctions: the leaving step sees the leaving coefficients
        j = at[i0:i1] - lo
        acc_start, dec_start = b[4][:k], b[5][:k]
        np.copyto(acc_start, acc_s[:k])
        np.copyto(dec_start, dec_s[:k])
        acc_start[j] = leave[0][i0:i1]
        dec_start[j] = leave[1][i0:i1]
    else:
        acc_start, dec_start = acc_s[:k], dec_s[:k]
    np.minimum(acc_start, acc_s[1:], out=acc)
    np.minimum(dec_start, dec_s[1:], out=dec)
    if problem.step_terms is not None:
        xm = np.maximum(xs[:-1], xs[1:], out=b[6][:k])
        acc_c, dec_c = b[7][:k], b[8][:k]
        _evaluate_into(problem.step_terms.take(slice(lo, hi)), xm, acc_c, dec_c, b[2][:k],
                       b[3][:k])
        np.minimum(acc, acc_c, out=acc)
        np.minimum(dec, dec_c, out=dec)


def _leave_bounds(problem: Problem, x_hat):
    if len(problem.leave_at):
        return evaluate_bounds(problem.leave_terms, x_hat[problem.leave_at])
    return np.zeros(0), np.zeros(0)


def step_bounds(problem: Problem, x_hat: np.ndarray, chunk: int | None = None):
    """Acceleration and deceleration bounds (n-1,) mm/s² of every step, valid for ``x <= x_hat``."""
    chunk = PLAN_CHUNK if chunk is None else max(int(chunk), 1)
    n = len(x_hat)
    acc, dec = np.empty(n - 1), np.empty(n - 1)
    sc = _Scratch(min(chunk, n))
    leave = _leave_bounds(problem, x_hat)
    for lo in range(0, n - 1, chunk):
        hi = min(lo + chunk, n - 1)
        _step_bounds_into(problem, x_hat, lo, hi, acc[lo:hi], dec[lo:hi], leave, sc)
    return acc, dec


def _step_times_into(ds, x, acc, dec, free_sqr, out, sc: _Scratch | None = None):
    """:func:`step_times` of the steps of ``ds`` (k,) into ``out`` (k,); ``x``,
    ``free_sqr`` (k+1,).  The same arithmetic, chunk-sized temporaries."""
    k = len(ds)
    sc = _Scratch(k) if sc is None else sc
    b = sc.buf
    v = np.sqrt(x, out=b[0][:k + 1])
    v0, v1 = v[:-1], v[1:]
    dx = np.subtract(x[1:], x[:-1], out=b[1][:k])
    rising = np.greater_equal(dx, 0, out=sc.flag[0][:k])
    a = np.where(rising, acc, dec)
    vhi = np.maximum(v0, v1, out=b[2][:k])
    with np.errstate(divide="ignore", invalid="ignore"):
        # rho = the step's mean acceleration over its bound (1 = bound over the whole
        # step); the ramp takes rho of the step at the constant-acceleration time t_c
        # and the rest is run at the higher speed: a convex combination, stable
        # when both dx and a round to tiny numbers
        t_c = np.add(v0, v1, out=b[3][:k])
        np.divide(2.0 * ds, t_c, out=t_c)
        den = np.multiply(a, 2.0, out=b[4][:k])  # 2.0 * a * ds
        den *= ds
        rho = np.abs(dx, out=b[5][:k])
        rho /= den
        np.minimum(rho, 1.0, out=rho)
        np.copyto(rho, 1.0, where=~(a > 0))
        np.multiply(rho, t_c, out=out)
        rest_t = np.subtract(1.0, rho, out=b[6][:k])
        cruise = np.divide(ds, vhi, out=b[7][:k])
        rest_t *= cruise
        out += rest_t
    rest = ~(vhi > 0)
    if rest.any():
        a = np.minimum(acc[rest], dec[rest])
        d = ds[rest]
        vc = np.sqrt(np.minimum(free_sqr[:-1][rest], free_sqr[1:][rest]))
        with np.errstate(divide="ignore", invalid="ignore"):
            bang = 2.0 * np.sqrt(d / a)
            trap = d / vc + vc / a
        out[rest] = np.where(vc * vc < a * d, trap, bang)
    return out


def step_times(ds, x, acc, dec, free_sqr, chunk: int | None = None) -> np.ndarray:
    """Duration (n-1,) s of every step (see "Time" in the essay).

    Parameters
    ----------
    ds : (n-1,) mm; x : (n,) mm²/s²; acc, dec : (n-1,) mm/s²;
    free_sqr : (n,) mm²/s², speed caps without stops
    """
    chunk = PLAN_CHUNK if chunk is None else max(int(chunk), 1)
    k = len(ds)
    dt = np.empty(k)
    sc = _Scratch(min(chunk, max(k, 1)))
    for lo in range(0, k, chunk):
        hi = min(lo + chunk, k)
        _step_times_into(ds[lo:hi], x[lo:hi + 1], acc[lo:hi], dec[lo:hi], free_sqr[lo:hi + 1],
                         dt[lo:hi], sc)
    return dt


class _Iterate:
    """The full-length arrays of one iterate (see :class:`Profile`)."""

    def __init__(self, n):
        self.x, self.x_hat = np.empty(n), np.empty(n)
        self.acc, self.dec = np.empty(n - 1), np.empty(n - 1)
        # the passes' backward result lives here until the step times replace it
        self.dt_buf = np.empty(n)
        self.dt = self.dt_buf[:n - 1]


def solve(problem: Problem, iterations: int = ITERATIONS, chunk: int | None = None) -> Profile:
    """Plan the fastest profile (iterating the estimate ``x_hat``; see the essay).

    Exact stops (``top_sqr == 0``) cut the path into independent stretches;
    each stretch keeps the fastest of its iterates, every one of which
    respects every bound.  Every loop runs over chunks of ``chunk`` samples
    (default :data:`PLAN_CHUNK`); only the iterates are full length.
    """
    chunk = PLAN_CHUNK if chunk is None else max(int(chunk), 1)
    top = problem.top_sqr
    ds, free = problem.ds, problem.free_sqr
    n = len(top)
    if n == 0:
        z = np.zeros(0)
        return Profile(x=z, x_hat=top, acc=z, dec=z, dt=z, time=0.0, iterations=0)
    if n == 1:
        z = np.zeros(0)
        return Profile(x=np.zeros(1), x_hat=np.array(top, copy=True), acc=z, dec=z, dt=z,
                       time=0.0, iterations=1)
    stop = top <= 0.0
    n_regions = max(int(np.count_nonzero(stop[1:])) + 1, 1)  # a stop starts a stretch
    best_time = np.full(n_regions, np.inf)
    sc = _Scratch(min(chunk, n))
    pas = _Passes(ds, chunk)
    best = _Iterate(n)
    cur = best
    spare = None
    done = 0
    prev_x = None
    for it in range(max(int(iterations), 1)):
        # the estimate, its caps' largest value, and every step's bounds
        x_hat = cur.x_hat
        cap_max = 0.0
        if prev_x is None:
            np.copyto(x_hat, top)
            cap_max = float(top.max())
        else:
            for lo in range(0, n, chunk):  # x_hat = x + RELAX (top - x)
                hi = min(lo + chunk, n)
                h = x_hat[lo:hi]
                np.subtract(top[lo:hi], prev_x[lo:hi], out=h)
                h *= RELAX
                h += prev_x[lo:hi]
                cap_max = max(cap_max, float(np.minimum(top[lo:hi], h, out=sc.buf[9][:hi - lo])
                                             .max()))
        leave = _leave_bounds(problem, x_hat)
        for lo in range(0, n - 1, chunk):
            hi = min(lo + chunk, n - 1)
            _step_bounds_into(problem, x_hat, lo, hi, cur.acc[lo:hi], cur.dec[lo:hi], leave, sc)

        # the passes; each chunk's steps are timed as soon as their end samples are final
        t_region = np.zeros(n_regions)
        state = {"carry": 0.0, "region": 0, "stops": 0}

        def cap(sl, x_hat=x_hat):
            return np.minimum(top[sl], x_hat[sl], out=sc.buf[9][:sl.stop - sl.start])

        def timed(lo, hi, cur=cur, state=state, t_region=t_region):
            s0, s1 = max(lo - 1, 0), hi - 1  # steps whose both ends are final
            if s1 <= s0:
                return
            dt = cur.dt[s0:s1]
            _step_times_into(ds[s0:s1], cur.x[s0:s1 + 1], cur.acc[s0:s1], cur.dec[s0:s1],
                             free[s0:s1 + 1], dt, sc)
            # stretch of each step (that of its start sample), summed per stretch in
            # order: a stretch continued from the last chunk starts from its sum so far
            reg = _region_of(stop, s0, s1, state["stops"])
            state["stops"] += int(np.count_nonzero(stop[s0:s1]))
            r0 = int(reg[0])
            w = dt
            if r0 == state["region"] and state["carry"] != 0.0:
                w = dt.copy()
                w[0] += state["carry"]
            part = np.bincount(reg - r0, weights=w)
            t_region[r0:r0 + len(part)] = part
            state["region"], state["carry"] = int(reg[-1]), float(part[-1])

        pas.run(cap, cap_max, cur.acc, cur.dec, cur.x, cur.dt_buf, after=timed)
        t_region = np.where(np.isfinite(t_region), t_region, np.inf)  # a stretch that cannot move
        better = t_region < best_time
        done += 1
        gain = float(np.sum(best_time[better] - t_region[better])) if it else np.inf
        best_time = np.minimum(best_time, t_region)
        last = it + 1 >= max(int(iterations), 1) or (
            it and not gain > ITERATION_RTOL * float(best_time.sum()))
        if cur is not best and better.any():
            if last:  # cur.x is not needed any more: merge into cur and keep it
                _merge(cur, best, ~better, stop, n, chunk)
                best, cur = cur, best
            else:
                _merge(best, cur, better, stop, n, chunk)
        if last:
            break  # nothing left to gain: the estimate no longer holds anything back
        prev_x = cur.x
        if cur is best:
            cur = spare = _Iterate(n)
        else:
            # the next estimate is computed from cur.x into cur.x_hat before cur.x
            # is overwritten (chunk by chunk), so one spare iterate suffices
            cur = spare
    return Profile(x=best.x, x_hat=best.x_hat, acc=best.acc, dec=best.dec, dt=best.dt,
                   time=float(best.dt.sum()), iterations=done)


def _merge(dst: _Iterate, src: _Iterate, take, stop, n, chunk):
    """Copy ``src`` into ``dst`` on the stretches where ``take`` (per stretch) is
    True; chunks without such a stretch are skipped."""
    if not take.any():
        return
    before = 0
    for lo in range(0, n, chunk):
        hi = min(lo + chunk, n)
        count = int(np.count_nonzero(stop[lo:hi]))
        r0 = max(before + int(stop[lo]) - 1, 0)
        r1 = max(before + count - 1, 0)
        if take[r0:r1 + 1].any():
            on = take[_region_of(stop, lo, hi, before)]
            np.copyto(dst.x[lo:hi], src.x[lo:hi], where=on)
            np.copyto(dst.x_hat[lo:hi], src.x_hat[lo:hi], where=on)
            s1 = min(hi, n - 1)
            if s1 > lo:
                on = on[:s1 - lo]
                for name in ("acc", "dec", "dt"):
                    np.copyto(getattr(dst, name)[lo:s1], getattr(src, name)[lo:s1], where=on)
        before += count


def _region_of(stop, lo, hi, before):
    """Stretch (k,) int64 of samples lo .. hi-1 (a stop starts one; sample 0 is
    in stretch 0); ``before`` = the number of stops before ``lo``."""
    reg = np.cumsum(stop[lo:hi], dtype=np.int64)
    reg += before - 1
    if lo == 0:
        reg[0] = 0
    return np.maximum(reg, 0, out=reg)
