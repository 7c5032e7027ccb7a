r"""The jerk-limited time law (opt-in, ``plan(..., jerk=True)``; docs/time-law.md §9).

The acceleration-bounded passes (:mod:`orthopost.timing.planner`) give a
profile whose path acceleration ``u(t)`` is piecewise constant: it jumps at
every switch, so its jerk is unbounded.  This module turns such a profile into
one whose jerk is bounded, with a **moving-average (FIR) filter of the path
coordinate in time**, over a window ``T`` per stretch between exact stops::

    s_f(t) = (1/T) * integral_{t-T}^{t} s(t') dt'
    T = min(max_i a_i,max / j_i,max, (L / 2J)^(1/3), sqrt(V / J))      (:class:`~orthopost.timing._fir.Windows`)

so that ``s_f' = (s(t) - s(t-T)) / T`` (the mean speed over the window),
``s_f'' = (v(t) - v(t-T)) / T`` and ``s_f''' = (u(t) - u(t-T)) / T``.  The
filter is exact, not sampled: the pre-filter ``s(t)`` is piecewise quadratic
(each step ramps at its bound and cruises, :class:`~orthopost.timing._fir.Pieces`), its integral is
evaluated in closed form, and every sample's filtered arrival time solves
``s_f(t_k) = s_k`` by safeguarded Newton iterations, all vectorized.

What makes the filtered profile respect the limits (constraints on the
pre-filter problem, solved by the same passes):

* **path jerk** ``|a_i s_f''' + 3 b_i v u| <= f_i j_i``: the pre-filter keeps
  ``|u| (|a_i| / T + 3 |b_i| v) <= f_i j_i`` (extra rows of the acceleration
  bounds, :func:`_rows`; ``f_i`` the share left by the geometry, ``v`` the
  speeds of a first, faster plan), and an acceleration phase and a deceleration phase are never
  closer than ``T`` in time (a speed peak without such a *plateau* is capped
  lower until it has one, :func:`_peaks`); then ``u(t)`` and ``u(t - T)`` never
  have opposite signs.  For a rest-to-rest straight move this is the
  time-optimal 7-phase S-curve.
* **stops**: at every exact stop the pre-filter stands still for ``T`` (plus
  any dwell), so the filtered motion comes to rest there with zero
  acceleration; each stretch is filtered on its own.
* **speed caps**: the filtered speed is a mean of pre-filter speeds within
  ``T`` in time; every cap ``c`` is *eroded* (spread over ``+-c T`` around it,
  :func:`_erode`), and passed corners that would make the tool crawl become
  exact stops (:func:`_crawling_corners`).
* **the path's geometry** (safe law): at constant speed ``v`` the
  finite-difference jerk of the samples' ``rho`` is ``v³ D3`` with ``D3`` the
  same differences at unit speed (curvature changes, passed corners); speed
  caps keep that within :data:`GEOMETRY_SHARE` of each limit
  (:func:`_geometry`), and the path term gets the rest.
* **repair** (safe law): the plan is then checked by the finite differences of
  :mod:`orthopost.timing.verify`; where an actuator still exceeds a limit
  (speed-dependent terms mixed by the filter, ``3 rho'' v u``), the
  pre-filter's caps and bounds are lowered over the window that feeds that
  place, and the plan is made again, at most :data:`REPAIRS` times.  Whatever
  remains is reported by the verification (PT002), never accepted silently.

``plan`` stays a pure function of its inputs.  Arrays: ``(n,)`` per sample,
``(n-1,)`` per step, ``(q, n)`` component-first per axis; mm, s.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from ._fir import PLATEAU_MARGIN, Pieces, Windows, filtered_times, range_min, spread_min
from .constraints import AffineBounds
from .plan import Constraint
from .planner import Profile, solve
from .verify import finite_differences

__all__ = ["limit_jerk", "jerk_limiting", "JerkProfile", "filter_width", "GEOMETRY_SHARE",
           "REPAIRS", "PEAK_ROUNDS"]

#: Share of each actuator's jerk limit the path's own geometry may take at
#: constant speed (the rest is for the path acceleration's changes).
GEOMETRY_SHARE = 0.5

#: Most repairs, and most plateau fixes before each filtering (each re-plans the whole path).
REPAIRS = 8
PEAK_ROUNDS = 8

#: A repair aims this fraction inside the limit it found exceeded.
REPAIR_TARGET = 0.97

#: A finite-difference rate above (1 + this) of its limit is repaired (the
#: verification allows 0.5 %; the repair keeps the plan inside the limit).
REPAIR_RTOL = 1e-4


@dataclass(frozen=True)
class JerkProfile(Profile):
    """A jerk-limited :class:`Profile` (``x``, ``dt`` filtered), with what the codes need:
    ``x_pre`` (n,) mm²/s² the last pre-filter profile, ``top`` (n,) its caps, and
    ``axis`` (n,) int8 the actuator whose jerk limit is tightest along the path."""

    x_pre: np.ndarray | None = None
    top: np.ndarray | None = None
    axis: np.ndarray | None = None


def jerk_limiting(prof, prob, where, limiting, mode: str):
    """``limiting`` (m,) with ``JERK_i`` for the blocks the jerk law holds below their feed.

    A block is held by jerk when, at its fastest sample ``where`` (m,) (-1: none),
    it is below its programmed speed and either the jerk law lowered the cap there
    (erosion, plateau, geometry, repair) or the filter smoothed its peak away.
    Only the ``safe`` law names an actuator (``programmed`` models a Cartesian controller).
    """
    if mode != "safe" or not isinstance(prof, JerkProfile):
        return limiting
    idx = np.flatnonzero(where >= 0)
    k = where[idx]
    free = (limiting[idx] != Constraint.FEED) & (limiting[idx] != Constraint.RAPID)
    held = (prof.top[k] < prob.top_sqr[k] * (1.0 - 1e-6)) | (prof.x[k] < prof.x_pre[k] * (1.0 - 1e-3))
    sel = idx[free & held]
    out = limiting.copy()
    out[sel] = Constraint.JERK_1 + prof.axis[where[sel]]
    return out


def filter_width(a_max, j_max) -> float:
    """Filter window ``T`` (s): the largest ``a_max,i / j_max,i`` over the axes."""
    return float(np.max(np.asarray(a_max, dtype=float) / np.asarray(j_max, dtype=float)))


# -- the extra bounds and caps ---------------------------------------------------------
def _rows(a, b, v, T, f, j_max):
    """Jerk rows as AffineBounds alpha rows (q, k): ``|u| <= f j_i T / (|a_i| + 3 |b_i| v T)``.

    The filtered jerk of axis ``i`` is ``a_i s_f''' + 3 b_i v u + c_i v^3`` with
    ``|s_f'''| <= |u| / T``; the rows keep the first two within ``f_i j_i`` (``f``
    (q, k) the share the geometry's ``c_i v^3`` leaves), ``v`` (k,) an upper bound
    of the speed (the caps), ``T`` (k,) the window, ``a``, ``b`` (q, k).
    """
    den = np.abs(a) + 3.0 * np.abs(b) * (v * T)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 1e-12, f * T * j_max[:, None] / den, np.inf)


def _join(tb: AffineBounds, extra) -> AffineBounds:
    """``tb`` with the rows ``extra`` (q, k) of alpha appended (beta 0)."""
    z = np.zeros_like(extra)
    names = [f.name for f in fields(tb)]
    return type(tb)(**{name: np.vstack((getattr(tb, name), extra if "alpha" in name else z))
                       for name in names})


def _scaled(tb: AffineBounds, f) -> AffineBounds:
    """``tb`` with every coefficient times ``f`` (k,): the bound scales by ``f``."""
    return type(tb)(**{g.name: getattr(tb, g.name) * f for g in fields(tb)})


def _problem(prob, top, coef, jT, fj, fA, v):
    """The pre-filter problem: caps ``top``, acceleration bounds scaled by ``fA`` (n,),
    jerk rows (:func:`_rows`) with shares ``fj`` (q, n).

    ``coef`` = ((a, b) (q, n) at the samples, (a_out, b_out) (q, J) leaving the
    junctions, chord (q, n-1) or None); ``jT`` = (j_max (q,), T_row (n,), T_step (n-1,));
    ``v`` (n,) mm/s an upper bound of the speed.
    """
    (a, b), (a_out, b_out), chord = coef
    at = prob.leave_at
    j_max, T_row, T_step = jT
    T_at = T_step[np.minimum(at, len(T_step) - 1)]
    kw = dict(top_sqr=top,
              terms=_join(_scaled(prob.terms, fA), _rows(a, b, v, T_row, fj, j_max)),
              leave_terms=_join(_scaled(prob.leave_terms, fA[at]),
                                _rows(a_out, b_out, v[at], T_at, fj[:, at], j_max)))
    if getattr(prob, "step_terms", None) is not None:
        kw["step_terms"] = _join(
            _scaled(prob.step_terms, np.minimum(fA[:-1], fA[1:])),
            _rows(chord, b[:, 1:], np.maximum(v[:-1], v[1:]), T_step,
                  np.minimum(fj[:, :-1], fj[:, 1:]), j_max))
    return replace(prob, **kw)


def _geometry(rho, ds, stop, j_max, top):
    """Speed caps (n,) mm²/s² from the samples' own jerk at constant speed, and the
    share (3, n) of each actuator's jerk limit left to the path acceleration's changes.

    At constant speed ``v`` the finite-difference jerk of step ``k`` is
    ``v³ D3_k`` (``D3`` the differences at unit speed, stencil ``k-1 .. k+2``):
    the cap keeps it within :data:`GEOMETRY_SHARE`, and actuator ``i`` keeps
    ``1 - |D3_ik| v³ / j_i`` at the capped speed.
    """
    q, n = rho.shape
    cap = np.full(n, np.inf)
    share = np.ones((q, n))
    if n < 4:
        return cap, share
    _, _, d3 = finite_differences(np.nan_to_num(rho), ds)  # (3, n-1), mm/mm³, at unit speed
    d3 = np.abs(d3[:, 1:-1]) / np.asarray(j_max)[:, None]  # steps 1 .. n-3, per unit of limit
    near = stop[:-3] | stop[1:-2] | stop[2:-1] | stop[3:]  # speed is not constant there
    d3[:, near] = 0.0
    with np.errstate(divide="ignore"):
        step_cap = (GEOMETRY_SHARE / d3.max(axis=0)) ** (2.0 / 3.0)
    for off in range(4):  # every sample of each stencil
        np.minimum(cap[off:off + n - 3], step_cap, out=cap[off:off + n - 3])
    x = np.minimum(top, cap)
    x_step = np.minimum(np.minimum(x[:-3], x[1:-2]), np.minimum(x[2:-1], x[3:]))
    with np.errstate(invalid="ignore"):
        used = np.nan_to_num(d3 * x_step ** 1.5, nan=0.0, posinf=GEOMETRY_SHARE)
    left = 1.0 - np.minimum(used, GEOMETRY_SHARE)
    for off in range(4):
        np.minimum(share[:, off:off + n - 3], left, out=share[:, off:off + n - 3])
    return cap, share


def _crawling_corners(jn, cap, ds, T):
    """Passed corners (samples) whose cap (mm²/s², the corner's own or the geometry's)
    would make the tool crawl: the erosion holds a cap over the steps next to it, and
    where crossing them at the cap takes longer than ``2 T`` an exact stop there (a hold
    of at most ``T``) is faster, and never less safe."""
    at = jn.at[~jn.stop]
    at = at[(at > 0) & (at < len(cap) - 1)]
    with np.errstate(divide="ignore"):
        crossing = (ds[at - 1] + ds[at]) / np.sqrt(cap[at])
    return at[crossing > 2.0 * T]


def _peaks(pc: Pieces, s, T_step, norm):
    """Caps (idx, x_cap) that give every speed peak a plateau of at least ``T``.

    A ramp up followed within ``T`` by a ramp down whose normalised sizes
    (``norm`` (n,) per sample: ``max_i |a_i| / (f j_i T)``) add up to more than
    one would make ``|u(t) - u(t-T)|`` too large: lower the speed there to
    ``v_c`` so that, at the two ramps' accelerations, it cruises for ``T``.
    """
    # pieces that change the speed (rounding leaves slivers at full bound: ignored, their
    # effect on the filtered jerk is their speed change, not their acceleration)
    dv = np.abs(pc.acc) * pc.dur
    nz = np.flatnonzero(dv > 1e-6 * (1.0 + pc.v0))
    if nz.size < 2:
        return None
    i, j = nz[:-1], nz[1:]
    ai, aj = pc.acc[i], pc.acc[j]
    gap = pc.t0[j] - (pc.t0[i] + pc.dur[i])
    T = T_step[np.minimum(j // 4, len(T_step) - 1)]
    size = ai * norm[i // 4] - aj * norm[j // 4]
    sel = (ai > 0) & (aj < 0) & (gap < T * (1.0 - 1e-9)) & (size > 1.0 + 1e-6)
    if not sel.any():
        return None
    i, j, ai, aj, g, T = i[sel], j[sel], ai[sel], -aj[sel], gap[sel], T[sel]
    vp = pc.v0[i] + ai * pc.dur[i]
    K = 0.5 / ai + 0.5 / aj
    Tm = T * (1.0 + PLATEAU_MARGIN)
    vc = (-Tm + np.sqrt(Tm * Tm + 4.0 * K * (K * vp * vp + g * vp))) / (2.0 * K)
    drop = vp * vp - vc * vc
    s_lo = pc.s0[i] + pc.dur[i] * (pc.v0[i] + 0.5 * ai * pc.dur[i]) - drop / (2.0 * ai)
    s_hi = pc.s0[j] + drop / (2.0 * aj)
    n = len(s)
    k_lo = np.clip(np.searchsorted(s, s_lo, side="left") - 1, 0, n - 1)
    k_hi = np.clip(np.searchsorted(s, s_hi, side="right"), 0, n - 1)
    length = k_hi - k_lo + 1
    start = np.repeat(k_lo - np.concatenate(([0], np.cumsum(length)[:-1])), length)
    idx = start + np.arange(int(length.sum()))
    return idx, np.repeat(vc * vc * (1.0 - 1e-9), length)


def _erode(s, top, stop, T):
    """Caps (n,) mm²/s² eroded: each cap ``x_j`` (not a stop) spread over
    ``|s - s_j| <= sqrt(x_j) T_j`` (and one sample beyond).

    Where the pre-filter runs at most ``c`` over ``[s_j - c T, s_j + c T]`` it
    spends at least ``T`` on either side of ``s_j``, so every speed the filter
    averages into the filtered speed at ``s_j`` is at most ``c``.
    """
    src = np.where(stop, np.inf, top)
    with np.errstate(invalid="ignore"):
        r = np.sqrt(src) * T
    r = np.where(np.isfinite(r), r, 0.0)
    lo = np.searchsorted(s, s - r, side="left") - 1
    hi = np.searchsorted(s, s + r, side="right")
    out = spread_min(src, lo, hi)
    out[stop] = 0.0
    return out


def _violations(rho, dt, limits):
    """Finite-difference utilisation of every step: velocity, acceleration, jerk
    (each (n-1,) or (n,), max over the actuators, 0 where unreachable)."""
    rates = finite_differences(rho, dt)
    out = []
    for rate, lim in zip(rates, limits):
        u = np.abs(rate) / np.asarray(lim)[:, None]
        out.append(np.nan_to_num(u, nan=0.0).max(axis=0))
    return out


def _repair(pc: Pieces, tau, x_f, util, T):
    """Per pre-filter sample: a cap (mm²/s²) and factors for the acceleration bounds and
    the jerk rows, from the finite-difference excesses ``util`` of the filtered plan.

    Each excess asks for its place's filtered speed ``x_f`` times a factor (velocity
    ``(target/r)²``, acceleration ``target/r``, jerk ``(target/r)^(2/3)`` for the
    ``v³`` terms) as a *flat* cap over the pre-filter window that feeds it (a cap
    shaped like the old profile would make new speed peaks), and the factor itself
    for the bounds there.
    """
    n = len(x_f)
    r_v, r_a, r_j = util
    lim = 1.0 + REPAIR_RTOL
    with np.errstate(divide="ignore"):
        fv = np.where(r_v > lim, (REPAIR_TARGET / r_v) ** 2, 1.0)
        fa = np.where(r_a > lim, REPAIR_TARGET / r_a, 1.0)
        fjk = np.where(r_j > lim, REPAIR_TARGET / r_j, 1.0)
    acc_f = fa.copy()  # per filtered sample
    jerk_f = np.ones(n)
    np.minimum(jerk_f[1:], fjk, out=jerk_f[1:])
    np.minimum(jerk_f[:-1], fjk, out=jerk_f[:-1])
    cap_f = np.minimum(acc_f, jerk_f ** (2.0 / 3.0))
    np.minimum(cap_f[1:], fv, out=cap_f[1:])
    np.minimum(cap_f[:-1], fv, out=cap_f[:-1])
    x_hi = np.maximum(x_f, np.concatenate((x_f[1:], x_f[-1:])))  # a step's faster end
    level = np.where(cap_f < 1.0, cap_f * x_hi, np.inf)
    # a filtered sample at time t is fed by the pre-filter over [t - T, t]: pre-filter
    # sample k (arriving at a_k) feeds the filtered samples with t in [a_k, a_k + T]
    # (one sample more on each side: the stencils)
    a = pc.arrive
    lo = np.searchsorted(tau, a, side="left") - 2
    hi = np.searchsorted(tau, a + T, side="right") + 1  # T (n,): each sample's window
    return range_min(level, lo, hi), range_min(acc_f, lo, hi), range_min(jerk_f, lo, hi)


def limit_jerk(prob, model, jn, axes, samples, joints, machine, mode: str) -> Profile:
    """The jerk-limited profile of one planning problem (see the module docstring).

    Parameters
    ----------
    prob : Problem, the acceleration-bounded problem of the law
    model : the law's model (``_Actuators`` or ``_Cartesian`` of timing/laws.py)
    jn : Junctions
    axes : Axes of the model
    samples, joints, machine : the law's inputs
    mode : "safe" (actuator jerk limits, repaired against finite differences)
        or "programmed" (a Cartesian jerk limit, ``motion.cartesian_jerk``)

    Returns
    -------
    Profile : ``x`` (n,) filtered squared speeds, ``dt`` (n-1,) motion time of
        each step, ``acc``/``dec``/``x_hat`` of the last pre-filter plan
    """
    n = len(prob.top_sqr)
    ds = prob.ds
    a = axes.a
    a_out, b_out = model.leaving(jn)
    b = getattr(model, "b_seen", None)
    b = axes.b if b is None else b  # rho'' as the plan sees it (laws._discrete_curvature)
    chord = None
    if getattr(prob, "step_terms", None) is not None:  # the step rows use the chord slopes
        with np.errstate(invalid="ignore"):
            chord = np.nan_to_num(np.diff(joints.rho.T, axis=1) / ds) if mode == "safe" \
                else np.ones((axes.q, len(ds)))
    if mode == "safe":
        j_max = np.asarray(machine.jerk_max, dtype=float)
    else:
        j_max = np.full(axes.q, float(machine.motion.cartesian_jerk))
    dwell = np.asarray(samples.dwell, dtype=float)
    stop = prob.top_sqr <= 0.0
    stop[0] = stop[-1] = True
    top = np.array(prob.top_sqr, dtype=float)
    T_max = filter_width(axes.a_max, j_max)
    rho = None
    if mode == "safe":
        rho = joints.rho.T
        crawl = _crawling_corners(jn, np.minimum(top, _geometry(rho, ds, stop, j_max, top)[0]),
                                  ds, T_max)
        stop[crawl] = True
        top[crawl] = 0.0
    W = Windows(samples.s, prob.free_sqr, a, j_max, T_max, stop)
    T = W.T
    jT = (j_max, W.T_row, W.T_step)
    hold = dwell + np.where(stop, T, 0.0)  # a stop ends its stretch: it holds for that window
    hold[0] = dwell[0]
    fj = np.ones((axes.q, n))  # share of each axis' jerk limit for the path acceleration
    fA = np.ones(n)
    if mode == "safe":
        cap, share = _geometry(rho, ds, stop, j_max, top)
        np.minimum(top, cap, out=top)
        fj = np.minimum(fj, share)
        limits = (np.asarray(machine.velocity_max), np.asarray(machine.acceleration_max), j_max)

    built = {}  # the bounds change only with fj, fA (repairs); plateau fixes change caps only
    coef = ((a, b), (a_out, b_out), chord)

    def plan_once(top, fj, fA, coef=coef):
        key = (fj.tobytes(), fA.tobytes(), id(coef))
        if built.get("key") != key:
            built.update(key=key, prob=_problem(prob, top, coef, jT, fj, fA, v_bound))
        p = solve(replace(built["prob"], top_sqr=top.copy()))
        return p, Pieces(samples.s, p.x, ds, p.acc, p.dec, prob.free_sqr, hold, W.T_step)

    # erode the caps (not the stops): a cap of speed c holds over +-c T around it, so that
    # the pre-filter runs at most c for at least T on either side of it
    top = _erode(samples.s, top, stop, T)
    # a first plan without the speed-dependent part of the jerk rows: every later plan has
    # more constraints and lower caps, so its speeds bound theirs (the rows' 3 |b| v term)
    v_bound = np.sqrt(top)
    zero = (a, np.zeros_like(b)), (a_out, np.zeros_like(b_out)), chord
    first, pc = plan_once(top, fj, fA, coef=zero)
    v_bound = np.sqrt(first.x) * (1.0 + 1e-3)
    np.maximum(v_bound[1:], v_bound[:-1], out=v_bound[1:])  # the faster neighbour, both sides
    np.maximum(v_bound[:-1], v_bound[1:], out=v_bound[:-1])
    if (fj < 1.0).any():  # the jerk shares hold over +-T of the first plan (a faster one)
        t0 = pc.arrive
        lo = np.searchsorted(t0, t0 - T, side="left")
        hi = np.searchsorted(t0, t0 + T, side="right") - 1
        fj = np.stack([range_min(row, lo, hi) for row in fj])

    rounds = 0
    for _ in range(REPAIRS):
        for _ in range(PEAK_ROUNDS):
            rounds += 1
            p, pc = plan_once(top, fj, fA)
            norm = np.max(np.abs(a) / (j_max[:, None] * (W.T_row * fj)), axis=0)
            fix = _peaks(pc, samples.s, W.T_step, norm)
            if fix is None:
                break
            np.minimum.at(top, fix[0], fix[1])
        tau, speed = filtered_times(pc, samples.s, W)
        dt = np.diff(tau) - dwell[:-1]
        if rho is None:
            break
        util = _violations(rho, dt, limits)
        if max(float(u.max(initial=0.0)) for u in util) <= 1.0 + REPAIR_RTOL:
            break
        cap_x, f_acc, f_jerk = _repair(pc, tau, speed * speed, util, T)
        np.minimum(top, cap_x, out=top)
        top[stop] = 0.0
        np.minimum(fA, f_acc, out=fA)
        np.minimum(fj, f_jerk, out=fj)
    x = speed * speed
    with np.errstate(divide="ignore", invalid="ignore"):
        axis = np.argmax(np.nan_to_num(np.abs(a) / j_max[:, None]), axis=0).astype(np.int8)
    return JerkProfile(x=x, x_hat=np.maximum(p.x_hat, x), acc=p.acc, dec=p.dec, dt=dt,
                       time=float(dt.sum()), iterations=rounds, x_pre=p.x, top=top, axis=axis)
