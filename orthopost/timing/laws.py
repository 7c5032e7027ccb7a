"""The two real time laws, ``safe`` and ``programmed``, assembled from the layers.

constraints (what limits) -> corners (junctions) -> planner (passes) ->
verify (finite differences) -> :class:`~orthopost.timing.plan.Plan`.

* ``safe``: the axes are the three actuators (velocity, acceleration through
  ``rho'``, ``rho''``); the fastest law that keeps every actuator within its
  limits.  Where an actuator limit holds a feed move below its programmed F,
  an AV004 warning names the block.  A verification failure is PT002.
* ``programmed``: what a Cartesian controller following the programmed feeds
  does: the axes are two pseudo-axes of the tool's acceleration (tangential
  ``u`` plus centripetal ``|kappa| x``, ``|u| + |kappa| x <= a_c``, with
  ``a_c = motion.cartesian_acceleration``); actuators are not consulted.
  Its actuator rates (``Plan.rho_dot``, ``Plan.rho_ddot``) are what the
  actuator checks (AV001, AV002) read; jerk (AV003) is reported here.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..diagnostics import make
from ..gcode.toolpath import SegmentKind
from ..kinematics.orthoglide import leg_directions, path_derivatives
from .constraints import (AffineBounds, Axes, LazyTerms, evaluate_bounds, feed_sqr_at,
                          readonly, sample_bounds, segment_feed_sqr)
from .corners import BLEND_POINTS, Junctions, blend_arc, corner_caps, find_junctions
from .plan import Constraint, Plan, ToolTime
from .planner import PLAN_MARGIN, Problem, solve
from .._runs import MAX_RUNS
from ._memory import empty
from .verify import verify

__all__ = ["plan_safe", "plan_programmed"]


# -- the two models of "what is limited" ------------------------------------------
class _Actuators:
    """The three actuators: q_i = rho_i."""

    def __init__(self, joints, machine):
        self.joints, self.machine = joints, machine
        ok = joints.reachable
        if ok.all():  # component-first views of the kinematics' storage, no copy
            self.a, self.b = joints.drho_ds.T, joints.d2rho_ds2.T  # (3, n)
        else:  # unreachable samples (NaN) limit nothing here: the reach check reports them
            self.a = np.where(ok, joints.drho_ds.T, 0.0)
            self.b = np.where(ok, joints.d2rho_ds2.T, 0.0)

    def axes(self) -> Axes:
        m = self.machine
        return Axes(a=self.a, b=self.b, v_max=np.array(m.velocity_max),
                    a_max=np.array(m.acceleration_max) * (1.0 - PLAN_MARGIN),
                    velocity_code=Constraint.VELOCITY_1 + np.arange(3),
                    acceleration_code=Constraint.ACCELERATION_1 + np.arange(3))

    def _derivatives(self, at, tangent, curvature):
        """rho', rho'' (3, k) at samples ``at`` for machine-frame tangents/curvatures (k, 3)."""
        j, m = self.joints, self.machine
        # gather from the component-first storage (rows contiguous), not the (n, 3) views
        N = leg_directions(j.p_k.T[:, at].T, j.rho.T[:, at].T, m.L)
        R = np.asarray(m.rotation, dtype=np.float64)
        d1, d2 = path_derivatives(N, _rows_times(tangent, R), _rows_times(curvature, R), m.L)
        d1, d2 = d1.T, d2.T  # (3, k)
        ok = j.reachable[at] & np.isfinite(d1).all(axis=0)
        return np.where(ok, d1, 0.0), np.where(ok, d2, 0.0)

    def rho(self):
        """rho (3, n): finite differences of rho(t) see its chords, so they are checked."""
        return self.joints.rho.T

    def leaving(self, jn: Junctions):
        cached = getattr(self, "_leaving", None)
        if cached is None or cached[0] is not jn:
            self._leaving = (jn, self._derivatives(jn.at, jn.t_out, jn.c_out))
        return self._leaving[1]

    def jump(self, jn: Junctions, a_out):
        """|a_out - a_in| (3, J) of rho'.

        (Commit c4769d9 meant to take the chords' turn where it is larger, but its
        ``np.maximum(..., out=d[:, inner])`` wrote into a copy, so the law has always used
        rho' alone; the plans stay bit-identical to that law, and the verification by
        finite differences still checks what the chords do.)"""
        return np.abs(a_out - self.a[:, jn.at])

    def blend(self, jn: Junctions):
        """Largest |rho''| (3, J) on each junction's blend arc (0 where none)."""
        out = np.zeros((3, len(jn)))
        use = np.flatnonzero(~jn.stop & np.isfinite(jn.radius) & (jn.radius > 0))
        if use.size:
            tan, cur = blend_arc(jn.t_in[use], jn.t_out[use], jn.phi[use], jn.radius[use])
            k = BLEND_POINTS
            at = np.repeat(jn.at[use], k)
            _, d2 = self._derivatives(at, tan.reshape(-1, 3), cur.reshape(-1, 3))
            peak = np.abs(d2).reshape(3, use.size, k).max(axis=2)
            out[:, use] = peak / np.cos(jn.phi[use] / (2 * (k - 1)))
        return out


class _Cartesian:
    """A Cartesian controller: two pseudo-axes bound |u| + |kappa| x <= a_c."""

    def __init__(self, samples, machine):
        self.samples, self.machine = samples, machine
        kappa = np.linalg.norm(samples.curvature, axis=1)
        n = len(kappa)
        self.a = np.ones((2, n))
        self.b = np.stack((kappa, -kappa))

    def axes(self) -> Axes:
        a_c = self.machine.motion.cartesian_acceleration * (1.0 - PLAN_MARGIN)
        code = np.full(2, Constraint.CARTESIAN_ACCELERATION)
        return Axes(a=self.a, b=self.b, v_max=np.full(2, np.inf), a_max=np.full(2, a_c),
                    velocity_code=np.full(2, Constraint.FEED), acceleration_code=code)

    def leaving(self, jn: Junctions):
        kappa = np.linalg.norm(jn.c_out, axis=1)
        return np.ones((2, len(jn))), np.stack((kappa, -kappa))

    def rho(self):
        return None  # a Cartesian controller's limits are not checked on the samples

    def jump(self, jn: Junctions, a_out):
        d = np.linalg.norm(jn.t_out - jn.t_in, axis=1)
        return np.stack((d, d))

    def blend(self, jn: Junctions):
        with np.errstate(divide="ignore"):
            inv_r = np.where(~jn.stop & np.isfinite(jn.radius) & (jn.radius > 0),
                             1.0 / jn.radius, 0.0)
        return np.stack((inv_r, inv_r))


#: Rows per BLAS call in :func:`_rows_times`: below OpenBLAS's threading threshold
#: (M N K <= 4 * 65536), so each call runs on the calling thread.
_BLAS_ROWS = 16384


def _rows_times(v, R):
    """``v @ R`` ((k, 3) @ (3, 3)) in pieces of :data:`_BLAS_ROWS` rows: the same BLAS
    arithmetic for every row (the same bits), but never on OpenBLAS's own threads, whose
    start and spinning cost more than the product here (on a busy 2-core machine one
    (198 k, 3) product took 170 ms on them against 1.5 ms on one thread)."""
    v = np.asarray(v, dtype=np.float64)
    out = np.empty((len(v), R.shape[1]))
    for lo in range(0, len(v), _BLAS_ROWS):
        np.matmul(v[lo:lo + _BLAS_ROWS], R, out=out[lo:lo + _BLAS_ROWS])
    return out


# -- building the problem ---------------------------------------------------------
class _Sparse:
    """A length-n array that is ``fill`` except at a few sorted samples ``at``:
    ``self[idx]`` reads it at indices ``idx``."""

    def __init__(self, at, value, fill):
        self.at, self.value, self.fill = at, value, fill

    def __getitem__(self, idx):
        idx = np.asarray(idx)
        out = np.full(idx.shape, self.fill)
        if len(self.at):
            pos = np.minimum(np.searchsorted(self.at, idx), len(self.at) - 1)
            hit = self.at[pos] == idx
            out[hit] = self.value[pos[hit]]
        return out


@dataclass(frozen=True)
class _Caps:
    """Every per-sample cap (n,) mm²/s², kept apart so that codes are found only where needed."""

    feed: tuple  # (f2 (m,) mm²/s², code (m,) int8, segment (n,)): feed_sqr_at reads them
    vel: np.ndarray
    vel_axis: np.ndarray  # (n,) int8
    curv: np.ndarray
    curv_axis: np.ndarray  # (n,) int8
    corner: _Sparse  # inf except at junctions and the end


def _f64(a, dtype=np.float64):
    return np.ascontiguousarray(a, dtype=dtype)


def _problem(toolpath, samples, machine, model, jn: Junctions):
    """The :class:`Problem` of one model, and its caps.

    The per-junction work is compiled passes over the junctions (``timing._kernels``:
    ``corner_caps``, ``junction_caps``, ``corner_steps``, ``terms_of``)
    with the arithmetic of the numpy forms they replaced, in their order.
    """
    from . import _kernels as K

    n = len(samples)
    axes = model.axes()
    ds = np.subtract(samples.s[1:], samples.s[:-1], out=empty(n - 1))  # np.diff's arithmetic
    rho = model.rho()  # (3, n) where chords are checked, else None
    at = _f64(jn.at, np.int64)
    a_out, b_out = model.leaving(jn)
    a_out, b_out = _f64(a_out), _f64(b_out)
    jump = model.jump(jn, a_out)  # the direction change at every junction
    # the safe law plans the sampled path the joint program follows (§3 of time-law.md);
    # the programmed law models a blending Cartesian controller, which does neither.
    # On the sampled path a corner passed at speed v holds the two steps meeting there
    # at v (see below); where that is slower than stopping there and ramping out at the
    # full path acceleration a the axes allow (ds / v - v / a > 0, i.e. v² < a ds, with
    # both sides' ramps beyond alike), it stops there instead (corners.corner_caps)
    sampled = isinstance(model, _Actuators)
    corner_sqr, a_left, passed = corner_caps(
        jn, jump, axes.a_max, model.blend(jn),
        slopes=(axes.a, a_out) if sampled and len(at) else None)

    f2, fcode = segment_feed_sqr(toolpath, machine.motion.rapid_feed, machine.motion.max_feed)

    # velocity and curvature caps and the curvature the samples show (one compiled pass);
    # the mean speed of a step runs along its chord: where the chord is steeper
    # than rho' at both ends (samples a hair off the smooth path), it caps both
    # ends; elsewhere the chord lies between the ends' slopes to O(ds²)
    # and (one pass) free = min(feed, vel), top = min(free, curv), fixed at the junctions below
    sb = sample_bounds(axes.a, axes.b, axes.v_max, axes.a_max, ds, rho=rho, at=at,
                       feed=(f2, samples.segment))
    vel, vel_axis, b, curv, curv_axis = sb.vel, sb.vel_axis, sb.b, sb.curv, sb.curv_axis
    if rho is not None:
        model.b_seen = b  # the plan's reported rho_ddot uses what it planned with
        model.b_seen_owned = b is not axes.b and b.flags.writeable  # (rates may overwrite it)
    corner = _Sparse(np.append(at, n - 1), np.append(corner_sqr, 0.0), np.inf)  # the end: at rest
    free, top = sb.free, sb.top
    # junction samples: both sides, with what the corner leaves; free and top again there,
    # the corners' caps and the end at rest; on the sampled path the corner model bounds
    # the vertex's finite-difference acceleration by the speed of the two steps meeting
    # there: both of their far ends keep the corner's cap too, or a step could leave (or
    # reach) the vertex at its own, higher, speed (an exact stop's steps ramp as usual)
    K.junction_caps(at, a_out, b_out, readonly(_f64(b)), a_left, corner_sqr, passed,
                    sampled and len(at) > 0, _f64(axes.v_max), _f64(f2),
                    np.ascontiguousarray(samples.segment), vel, vel_axis, curv, curv_axis,
                    free, top)

    # the acceleration terms are derived where they are used (constraints.LazyTerms):
    # the corner's steps keep a_left (arriving side at the junction)
    terms = sb.terms
    none = np.zeros(0, dtype=np.int64)
    steps, a_step = none, np.zeros((axes.q, 0))
    leave = AffineBounds(alpha=np.empty(a_out.shape), beta=np.empty(a_out.shape))
    K.terms_of(a_out, b_out, a_left, leave.alpha, leave.beta)
    if terms.rho is not None and len(at):
        # the steps on both sides of a passed corner keep what it leaves
        steps, a_step = K.corner_steps(at, a_left, _f64(axes.a_max))
    terms = replace(terms, at=at, a_at=a_left, steps=steps, a_steps=a_step)
    prob = Problem(ds=ds, top_sqr=top, free_sqr=free, terms=terms,
                   leave_at=at, leave_terms=leave, step_terms=None)
    caps = _Caps(feed=(f2, fcode, samples.segment), vel=vel, vel_axis=vel_axis, curv=curv,
                 curv_axis=curv_axis, corner=corner)
    return prob, axes, caps


def _codes_at(idx, prob: Problem, prof, axes, caps: _Caps, x, stops):
    """Constraint code at samples ``idx`` (k,) and whether a cap (not a ramp) holds them.

    At its cap: the cap's code.  Held by the estimate ``x_hat`` (the
    speed-dependent term leaves no more): the acceleration code of the axis
    whose term is largest.  Below both (on a ramp into or out of a stop or a
    lower cap): the acceleration code of the axis that bounds the ramp.
    ``stops`` (s,) int, sorted: the exact stops (CORNER there).

    With lazy terms (every law but the jerk law's stored ones) one compiled pass over
    ``idx`` (``timing._kernels.codes_at``) with this arithmetic.
    """
    t = prob.terms
    if isinstance(t, LazyTerms):
        return _codes_at_lazy(idx, prob, prof, axes, caps, x, stops)
    feed_sqr, feed_code = feed_sqr_at(*caps.feed, idx)
    cand = np.stack((feed_sqr, caps.vel[idx], caps.curv[idx], caps.corner[idx]))
    which = np.argmin(cand, axis=0)
    code = np.choose(which, (feed_code, axes.velocity_code[caps.vel_axis[idx]],
                             axes.acceleration_code[caps.curv_axis[idx]],
                             np.full(len(idx), Constraint.CORNER))).astype(np.int8)
    if len(stops):
        pos = np.minimum(np.searchsorted(stops, idx), len(stops) - 1)
        code[stops[pos] == idx] = Constraint.CORNER
    xi = x[idx]
    at_top = xi >= prob.top_sqr[idx] * (1.0 - 1e-6)
    at_hat = ~at_top & (xi >= prof.x_hat[idx] * (1.0 - 1e-6))
    ramp = ~at_top & ~at_hat
    if at_hat.any():
        j = idx[at_hat]
        beta = np.abs(t.take(j).beta)  # the larger of acc_beta and dec_beta
        code[at_hat] = axes.acceleration_code[np.argmax(beta, axis=0)]
    if ramp.any():
        j = idx[ramp]
        sub = t.take(j)  # AffineBounds of those samples (stored or lazy terms)
        _, _, acc_ax, dec_ax = evaluate_bounds(sub, prof.x_hat[j], with_axes=True)
        rising = (j > 0) & (x[j] > x[np.maximum(j - 1, 0)])  # reached by speeding up
        code[ramp] = axes.acceleration_code[np.where(rising, acc_ax, dec_ax)]
    return code, at_top | at_hat


def _codes_at_lazy(idx, prob: Problem, prof, axes, caps: _Caps, x, stops):
    """:func:`_codes_at` in one compiled pass (``prob.terms`` a LazyTerms)."""
    from . import _kernels as K

    c = np.ascontiguousarray
    t = prob.terms
    f2, fcode, seg = caps.feed
    k = len(idx)
    code, held = np.empty(k, dtype=np.int8), np.empty(k, dtype=bool)
    q = t.a.shape[0]
    a_at = t.a_at if len(t.at) else np.zeros((q, 1))
    K.codes_at(c(idx, dtype=np.int64), c(f2, dtype=np.float64), c(fcode, dtype=np.int8),
               c(seg), c(caps.vel), c(caps.vel_axis), c(caps.curv), c(caps.curv_axis),
               c(caps.corner.at, dtype=np.int64), c(caps.corner.value, dtype=np.float64),
               c(axes.velocity_code, dtype=np.int8), c(axes.acceleration_code, dtype=np.int8),
               int(Constraint.CORNER), c(stops, dtype=np.int64), c(x, dtype=np.float64),
               c(prob.top_sqr, dtype=np.float64), c(prof.x_hat, dtype=np.float64),
               readonly(c(t.a, dtype=np.float64)), readonly(c(t.b, dtype=np.float64)),
               c(t.a_max, dtype=np.float64), c(t.at, dtype=np.int64),
               c(a_at, dtype=np.float64), code, held)
    return code, held


# -- per block and per tool -------------------------------------------------------
def _per_segment(toolpath, samples, x, prof, free_sqr, ds=None):
    """Per segment: peak planned speed (mm/s), the sample where it is reached
    (-1 if none), and whether it is a one-step move between stops (the speeds are
    sqrt(x); ``ds`` (n-1,) mm if the caller has it).  One compiled pass
    (``timing._kernels.per_segment``)."""
    from . import _kernels as K

    m = len(toolpath)
    n = len(x)
    peak = np.full(m, np.nan)
    where = np.full(m, -1, dtype=np.int64)
    one_step = np.zeros(m, dtype=bool)
    if n > 1:
        c = np.ascontiguousarray
        ds = np.diff(samples.s) if ds is None else ds
        K.per_segment(c(x, dtype=np.float64), c(samples.segment[1:]), c(prof.acc), c(prof.dec),
                      c(ds, dtype=np.float64), c(free_sqr, dtype=np.float64), peak, where, one_step)
    return peak, where, one_step


def _steady_low(samples, caps: _Caps, axes):
    """Lowest steady axis cap (velocity or curvature, mm²/s²) of each segment's
    samples, and its constraint code (one compiled pass, ``timing._kernels.steady_low``)."""
    from . import _kernels as K

    m = len(samples.seg_count)
    low = np.full(m, np.inf)
    code = np.full(m, Constraint.NONE, dtype=np.int8)
    if len(samples.segment):
        c = np.ascontiguousarray
        K.steady_low(c(samples.segment), c(caps.vel), c(caps.vel_axis), c(caps.curv),
                     c(caps.curv_axis), c(axes.velocity_code, dtype=np.int8),
                     c(axes.acceleration_code, dtype=np.int8), low, code)
    return low, code


def _tool_times(toolpath, seg_time):
    m = len(toolpath)
    if m == 0:
        return ()
    tool = toolpath.tool
    brk = np.flatnonzero(np.concatenate(([True], tool[1:] != tool[:-1])))
    ends = np.append(brk[1:], m)
    starts = np.concatenate(([0.0], np.cumsum(seg_time)))
    return tuple(ToolTime(tool=int(tool[b]), line=int(toolpath.line[b]), start=float(starts[b]),
                          duration=float(starts[e] - starts[b])) for b, e in zip(brk, ends))


def _feed_warnings(toolpath, low):
    """AV004: feed moves whose actuators' steady limits (velocity, curvature) are below F.

    Ramps into corners and stops slow every machine; this names only the
    blocks where the actuators themselves cannot run the programmed feed.
    """
    prog = toolpath.feed
    low_sqr, limiting = low
    with np.errstate(invalid="ignore"):
        allowed = np.sqrt(low_sqr) * 60.0  # mm/min, the actuators' steady limit
        reduced = (toolpath.kind != SegmentKind.RAPID) & (allowed < prog * (1.0 - 1e-3))
        ratio = np.where(reduced, allowed / prog, 1.0)
    idx = np.flatnonzero(reduced)
    if idx.size == 0:
        return []
    # one warning per run of consecutive reduced segments with the same constraint
    new = np.ones(idx.size, dtype=bool)
    new[1:] = (idx[1:] != idx[:-1] + 1) | (limiting[idx[1:]] != limiting[idx[:-1]])
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], idx.size)
    out = []
    for r, (b, e) in enumerate(zip(starts, ends)):
        if r == MAX_RUNS:
            out[-1] = out[-1].with_(message=out[-1].message
                                    + f" ({len(starts) - r} more such places not listed)")
            break
        run = idx[b:e]
        w = int(run[np.argmin(ratio[run])])
        what = Constraint(int(limiting[w]))
        axis = (int(what) - Constraint.VELOCITY_1) % 3 + 1
        kind = "velocity" if what <= Constraint.VELOCITY_3 else "acceleration"
        lines = (f"lines {int(toolpath.line[run[0]])}-{int(toolpath.line[run[-1]])}"
                 if len(run) > 1 else f"line {int(toolpath.line[w])}")
        out.append(make(
            "AV004", f"feed reduced to F{allowed[w]:.0f} ({ratio[w] * 100:.0f} % of the "
            f"programmed F{prog[w]:g}) by actuator {axis} {kind} limit ({lines})",
            file=toolpath.source.path, line=int(toolpath.line[w]), column=int(toolpath.column[w]),
            value=float(allowed[w]), limit=float(prog[w]), unit="mm/min"))
    return out


# -- actuator rates of a solved profile -------------------------------------------
def _actuator_rates(act: _Actuators, jn: Junctions, x, dt, v=None, out=None):
    """rho_dot (n, 3) mm/s and rho_ddot (n, 3) mm/s² of the plan, sample by sample.

    ``rho_ddot`` is the larger in magnitude of the two one-sided values
    ``a u + b x`` of the steps meeting at a sample; at a blended junction the
    direction change ``(a_out - a_in) x / ds_mean`` is added to their mean
    (the junction model of :mod:`orthopost.timing.corners`).  ``v`` (n,) is
    ``sqrt(x)`` if the caller has it.  One compiled pass over the samples (both
    cores, ``timing._kernels.rates3_range``), the junctions and the unreachable samples
    (NaN) included.
    ``out``: two (3, n) float64 buffers to write rho_dot and rho_ddot into.
    """
    v = np.sqrt(x) if v is None else v
    n = len(x)
    a_out, b_out = act.leaving(jn)
    rd, rdd = (np.empty((3, n)), np.empty((3, n))) if out is None else out
    b_all = getattr(act, "b_seen", None)
    b_all = act.b if b_all is None else b_all
    from . import _kernels as K

    f64 = np.ascontiguousarray
    rates = K.rates3_range if act.a.shape[0] == 3 else K.rates_range  # (the axes written out)
    K.split(rates, n, readonly(f64(act.a, dtype=np.float64)),
            readonly(f64(b_all, dtype=np.float64)),
            f64(x, dtype=np.float64), f64(v, dtype=np.float64), f64(dt, dtype=np.float64),
            f64(jn.at, dtype=np.int64), f64(a_out, dtype=np.float64),
            f64(b_out, dtype=np.float64), f64(jn.ds_mean, dtype=np.float64),
            readonly(f64(act.joints.reachable, dtype=bool)), rd, rdd)
    return rd.T, rdd.T


# -- the laws ----------------------------------------------------------------------
def _still(toolpath, samples, mode) -> Plan:
    """A program without motion: dwells only."""
    n, m = len(samples), len(toolpath)
    return Plan(mode=mode, t=np.zeros(n), speed=np.zeros(n), rho_dot=np.zeros((n, 3)),
                rho_ddot=np.zeros((n, 3)), seg_time=np.asarray(toolpath.dwell, dtype=float).copy(),
                limiting=np.full(m, Constraint.NONE, dtype=np.int8),
                cycle_time=float(np.sum(toolpath.dwell)), feed_planned=np.full(m, np.nan),
                tool_times=_tool_times(toolpath, np.asarray(toolpath.dwell, dtype=float)))


def _law(toolpath, samples, joints, machine, mode: str, jerk: bool = False) -> Plan:
    if len(samples) < 2:
        return _still(toolpath, samples, mode)
    jn = find_junctions(toolpath, samples)
    act = _Actuators(joints, machine)
    model = act if mode == "safe" else _Cartesian(samples, machine)
    prob, axes, caps = _problem(toolpath, samples, machine, model, jn)
    if jerk:  # opt-in: the jerk-limited law (timing/jerk.py)
        from .jerk import jerk_limiting, limit_jerk
        prob = prob.materialized()
        prof = limit_jerk(prob, model, jn, axes, samples, joints, machine, mode)
    else:
        prof = solve(prob)
    x, dt = prof.x, prof.dt
    n = len(x)
    peak, where, one_step = _per_segment(toolpath, samples, x, prof, prob.free_sqr, prob.ds)
    limiting = np.full(len(toolpath), Constraint.NONE, dtype=np.int8)
    has = where >= 0
    if has.any():
        stops = jn.at[jn.stop]  # sorted
        code, _ = _codes_at(where[has], prob, prof, axes, caps, x, stops)
        limiting[has] = np.where(one_step[has], axes.acceleration_code[0], code)
    feed_planned = peak * 60.0
    rapid = toolpath.kind == SegmentKind.RAPID
    with np.errstate(invalid="ignore"):
        programmed = np.where(rapid, machine.motion.rapid_feed,
                              np.minimum(toolpath.feed, machine.motion.max_feed))
        at_feed = feed_planned >= programmed * (1.0 - 1e-6)
    limiting = np.where(at_feed, np.where(rapid, Constraint.RAPID, Constraint.FEED),
                        limiting).astype(np.int8)
    if jerk:  # blocks the jerk law holds below their feed: JERK_i (timing/jerk.py)
        limiting = jerk_limiting(prof, prob, where, limiting, mode)
    # the plan's full-length results go into buffers that are dead by now (their
    # pages are already mapped: at 10 M samples fresh pages cost more than the work):
    # t over x_hat (only _codes_at read it), the speeds over the feed caps (only
    # _per_segment read them); the clock and the segments' times in one compiled pass
    from . import _kernels as K

    t = prof.x_hat if not jerk else np.empty(n)
    free = prob.free_sqr
    speed = (free if isinstance(free, np.ndarray) and free.shape == (n,)
             and free.dtype == np.float64 and free.flags.writeable and free.flags.c_contiguous
             else empty(n))
    seg_time = np.zeros(len(toolpath))
    c = np.ascontiguousarray
    cycle = float(K.times(c(x, dtype=np.float64), c(dt, dtype=np.float64),
                          c(samples.dwell, dtype=np.float64), c(samples.segment[1:]), speed, t,
                          seg_time))
    seg_time += toolpath.dwell
    del free
    # rho_dot into the pages of an iterate that is dead by now; rho_ddot over the curvature
    # the safe law planned with (each sample's b is read before its rate is written)
    spare = getattr(prof, "spare", None)
    b_seen = getattr(act, "b_seen", None)
    out = (spare if spare is not None and spare.shape == (3, n) else empty((3, n)),
           b_seen if isinstance(b_seen, np.ndarray) and b_seen.shape == (3, n)
           and getattr(act, "b_seen_owned", False) and b_seen is not act.b
           and b_seen.flags.writeable and b_seen.flags.c_contiguous and not jerk
           else empty((3, n)))
    rho_dot, rho_ddot = _actuator_rates(act, jn, x, dt, speed, out=out)
    del out, spare, b_seen

    m = machine
    util, found = verify(joints.rho.T, dt, samples.segment, toolpath, np.array(m.velocity_max),
                         np.array(m.acceleration_max), np.array(m.jerk_max), check_jerk=jerk,
                         **({} if mode == "safe" else dict(code="AV003", what="at the programmed feeds",
                                              quantities=("jerk",))))
    if mode == "safe":
        diags = _feed_warnings(toolpath, _steady_low(samples, caps, axes)) + found
    else:  # AV001/AV002 come from the actuator checks on rho_dot / rho_ddot; AV003 from verify
        diags = [d for d in found if d.unit == "mm/s^3"]
    return Plan(mode=mode, t=t, speed=speed, rho_dot=rho_dot, rho_ddot=rho_ddot,
                seg_time=seg_time, limiting=limiting, cycle_time=cycle,
                diagnostics=tuple(diags), feed_planned=feed_planned,
                tool_times=_tool_times(toolpath, seg_time), utilisation=util)


def plan_safe(toolpath, samples, joints, machine, jerk: bool = False) -> Plan:
    """The ``safe`` law: fastest motion within every actuator limit (see the module docstring);
    ``jerk``: also within every actuator jerk limit (timing/jerk.py)."""
    return _law(toolpath, samples, joints, machine, "safe", jerk)


def plan_programmed(toolpath, samples, joints, machine, jerk: bool = False) -> Plan:
    """The ``programmed`` law: a Cartesian controller at the programmed feeds; ``jerk``: with
    the Cartesian jerk limit ``motion.cartesian_jerk`` (AV003 where an actuator exceeds its own)."""
    return _law(toolpath, samples, joints, machine, "programmed", jerk)
