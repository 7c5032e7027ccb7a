"""The moving-average filter of the jerk law (timing/jerk.py; docs/time-law.md §9).

The pre-filter motion ``s(t)`` as pieces of constant acceleration
(:class:`Pieces`), the exact integral of ``s`` over a window, the filtered
arrival time of every sample (:func:`filtered_times`), the window of every
stretch between exact stops (:class:`Windows`) and running minima over
variable windows (:func:`range_min`).  Arrays: ``(n,)`` per sample, ``(n-1,)``
per step, ``(P,) = (4n,)`` per piece; mm, s.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Pieces", "Windows", "filtered_times", "range_min", "spread_min", "PLATEAU_MARGIN"]

#: Plateaus are made this much longer than T (samples are discrete).
PLATEAU_MARGIN = 0.02


def range_min(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``min(values[lo[k] : hi[k] + 1])`` for every ``k`` (``lo <= hi``), O(n log w).

    Levels of doubling windows, each answering the queries of its length range
    (``w`` the longest window), in O(n) memory.
    """
    from . import _kernels as K

    values = np.ascontiguousarray(values, dtype=np.float64)
    n = len(values)
    lo = np.clip(lo, 0, n - 1)
    hi = np.clip(np.maximum(hi, lo), 0, n - 1)
    out = np.empty(len(lo))
    if len(lo):  # one compiled loop per level (timing._kernels.range_min)
        K.range_min(values, np.ascontiguousarray(lo, dtype=np.int64),
                    np.ascontiguousarray(hi, dtype=np.int64), out)
    return out


def spread_min(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``out[k] = min(values[j] for j with lo[j] <= k <= hi[j])`` (each ``values[j]`` spread
    over its own range ``lo[j] .. hi[j]``, which holds ``j``), O(n log w).

    Each range is covered by two power-of-two blocks of its level; the levels are
    then pushed down, halving the blocks, to single samples.
    """
    values = np.asarray(values, dtype=float)
    n = len(values)
    lo = np.clip(lo, 0, n - 1)
    hi = np.clip(np.maximum(hi, lo), 0, n - 1)
    level = np.floor(np.log2(hi - lo + 1)).astype(np.int64)
    top = int(level.max(initial=0))
    out = None
    for p in range(top, -1, -1):
        cur = np.full(n, np.inf)  # cur[i]: the minimum over blocks [i, i + 2^p - 1]
        sel = np.flatnonzero(level == p)
        if sel.size:
            np.minimum.at(cur, lo[sel], values[sel])
            np.minimum.at(cur, hi[sel] - (1 << p) + 1, values[sel])
        if out is not None:  # the level above, halved: [i, i + 2w - 1] = [i, ..] + [i + w, ..]
            w = 1 << p
            np.minimum(cur, out, out=cur)
            np.minimum(cur[w:], out[:n - w], out=cur[w:])
        out = cur
    return out


# -- the pre-filter profile as pieces of constant acceleration ------------------------
class Pieces:
    """Pre-filter motion ``s(t)`` as ``P = 4n`` pieces: per sample ``k`` a hold
    (standing at ``s_k``), then step ``k``'s ramp up, cruise and ramp down.

    ``t0, dur, s0, v0, acc`` (P,) float64; ``S0`` (P,) longdouble, the integral
    of ``s`` from 0 to each piece's start (mm s); ``arrive`` (n,) s.
    """

    def __init__(self, s, x, ds, acc, dec, free_sqr, hold, T_step):
        from . import _kernels as K

        c = np.ascontiguousarray
        n = len(x)
        self.dur, self.v0, self.acc, self.s0, self.t0 = (np.empty(4 * n) for _ in range(5))
        # one compiled pass (timing._kernels.fir_pieces) with the arithmetic of the numpy
        # form it replaced (tests/timing/test_junction_kernels.py keeps that as its oracle)
        K.fir_pieces(c(s, dtype=np.float64), c(x, dtype=np.float64), c(ds, dtype=np.float64),
                     c(acc, dtype=np.float64), c(dec, dtype=np.float64),
                     c(free_sqr, dtype=np.float64), c(hold, dtype=np.float64),
                     c(T_step, dtype=np.float64), float(PLATEAU_MARGIN), self.dur, self.v0,
                     self.acc, self.s0, self.t0)
        self.arrive = self.t0[::4].copy()
        self._S0 = None

    @property
    def S0(self):
        """(P,) longdouble: the running sum is what must not round (a window's integral is
        the difference of two of them); each piece's own integral is small and float64."""
        if self._S0 is None:
            d = self.dur
            piece = d * (self.s0 + d * (0.5 * self.v0 + d * self.acc / 6.0))
            self._S0 = np.zeros(len(d), dtype=np.longdouble)
            np.cumsum(piece[:-1], dtype=np.longdouble, out=self._S0[1:])
        return self._S0

    def at(self, t):
        """Integral of s (longdouble), position and speed at times ``t`` (any, also < 0)."""
        p = np.searchsorted(self.t0, t, side="right") - 1
        np.clip(p, 0, len(self.t0) - 1, out=p)
        tau = t - self.t0[p]
        s0, v0, a = self.s0[p], self.v0[p], self.acc[p]
        pos = s0 + tau * (v0 + 0.5 * a * tau)
        vel = v0 + a * tau
        S = self.S0[p] + tau * (s0 + tau * (0.5 * v0 + tau * a / 6.0))
        return S, pos, vel


def _window_integral(pc: Pieces, t, T, d, s_start):
    """Mean of ``s`` over ``[t - T, t]`` (longdouble) and its derivative, the mean speed
    (float64), with ``s`` held at ``s_start`` before ``d`` (each stretch is filtered on its own:
    before its start it stands at the stop it leaves)."""
    lo = np.maximum(t - T, d)
    S1, p1, _ = pc.at(t)
    S0, p0, _ = pc.at(lo)
    Tl = T.astype(np.longdouble)
    mean = (S1 - S0 + s_start.astype(np.longdouble) * (lo - (t - T)).astype(np.longdouble)) / Tl
    return mean, (p1 - p0) / T


def filtered_times(pc: Pieces, s, W):
    """Filtered arrival time ``t_k`` (n,) s of every sample and the filtered speed (n,) mm/s.

    ``s_f(t)`` is non-decreasing and ``s_f(arrive_k) <= s_k <= s_f(arrive_k + T_k)``:
    safeguarded Newton in that bracket, on the samples not yet converged.  At a
    stop (after its hold of ``T``) the arrival is exactly ``arrive + T``.
    """
    T = W.T
    d = pc.arrive[W.start] + pc.dur[4 * W.start]  # departure from each stretch's first stop
    s_start = s[W.start]
    lo = pc.arrive.copy()
    hi = lo + T
    tau = lo + 0.5 * T
    exact = W.stop.copy()
    tau[exact] = hi[exact]
    tau[0] = 0.0
    exact[0] = True
    sl = s.astype(np.longdouble)
    active = np.flatnonzero(~exact)
    for _ in range(200):
        if not active.size:
            break
        t = tau[active]
        mean, vf = _window_integral(pc, t, T[active], d[active], s_start[active])
        r = (mean - sl[active]).astype(np.float64)
        below = r < 0
        lo[active[below]] = t[below]
        hi[active[~below]] = t[~below]
        with np.errstate(divide="ignore", invalid="ignore"):
            new = t - r / vf
        la, ha = lo[active], hi[active]
        out = ~((new > la) & (new < ha))
        new[out] = 0.5 * (la[out] + ha[out])
        tol = 1e-13 * (1.0 + np.abs(t))
        done = (np.abs(new - t) <= tol) | (ha - la <= tol) | (r == 0)
        tau[active] = np.where(r == 0, t, new)
        active = active[~done]
    _, speed = _window_integral(pc, tau, T, d, s_start)
    speed = np.maximum(speed, 0.0)
    speed[W.stop] = 0.0
    speed[0] = 0.0
    return tau, speed


class Windows:
    """The filter window of every stretch between exact stops.

    ``stop`` (n,) bool; ``start`` (n,) the stop each sample's stretch leaves (a
    stop ends the stretch that arrives at it; sample 0 starts the first);
    ``T`` (n,) s, the window of each sample's stretch; ``T_step`` (n-1,) of
    each step's; ``T_row`` (n,) the smaller of the two stretches at a stop.

    ``T = min(T_max, (L / 2 J)^(1/3), sqrt(V / J))`` with ``L`` the stretch's
    length, ``V`` its highest speed cap and ``J = min_i j_i / |a_i|`` its path
    jerk: the time-optimal S-curve's window for a rest-to-rest move that never
    reaches ``a_max`` (and ``v_max``) -- a shorter window, and a lower
    acceleration ``J T``, is faster there; any ``T`` keeps the jerk bounded.
    """

    def __init__(self, s, free_sqr, a, j_max, T_max, stop):
        n = len(s)
        self.stop = stop
        count = np.cumsum(stop)  # stops among samples 0..k
        g = np.empty(n, dtype=np.int64)  # stretch of each sample
        g[0] = 1
        g[1:] = count[:-1]
        stops = np.flatnonzero(stop)
        self.start = stops[g - 1]
        end = stops[np.minimum(g, len(stops) - 1)]
        length = s[end] - s[self.start]
        with np.errstate(divide="ignore"):
            jp = np.min(np.asarray(j_max)[:, None] / np.abs(a), axis=0)  # path jerk, mm/s³
        m = int(g.max()) + 1
        lowest = np.full(m, np.inf)
        np.minimum.at(lowest, g, jp)
        highest = np.zeros(m)
        np.maximum.at(highest, g, np.where(np.isfinite(free_sqr), free_sqr, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            t_len = np.cbrt(length / (2.0 * lowest[g]))
            t_v = np.sqrt(np.sqrt(highest[g]) / lowest[g])
        T = np.fmin(np.fmin(T_max, t_len), t_v)
        T = np.where(np.isfinite(T) & (T > 0), T, T_max)
        self.T = T
        self.T_step = T[1:]
        self.T_row = T.copy()
        self.T_row[:-1] = np.where(stop[:-1], np.minimum(T[:-1], T[1:]), T[:-1])
