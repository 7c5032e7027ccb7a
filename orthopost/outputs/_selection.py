"""Point selection for the joint-space program (see :mod:`orthopost.outputs.program`).

A controller with trivial kinematics interpolates **linearly in joint space**
between the points it is given; :func:`select_points` chooses them so that every
joint-space block stays within the chord tolerance of the programmed Cartesian
path, measured with direct kinematics against the analytic lines and arcs.

Point selection
---------------
1. **Candidates** are the densified samples.  Every elementary step (sample
   to sample) that can fail is checked at its middle (and quarter points where
   the middle is not well inside its budget); a segment with a step whose
   joint chord already leaves the budget (small arcs: densify spends the
   whole chord tolerance on the Cartesian chord) is resampled uniformly, a
   little finer, with points computed on the analytic segment (inverse
   kinematics), their times interpolated (:func:`_refine`).  The refined
   segments' runs are kept apart (:class:`_Side`): the samples' candidate
   arrays are never rebuilt.
2. **Kept** always: the start, every segment end (so rapids' ends, dwell
   points, tool changes and every other event, which all happen at segment
   ends).
3. **Greedy search**, a compiled loop (``_program_kernels.greedy``): from the
   last kept point, the longest block that holds its budget is found by
   galloping and bisection (:func:`_greedy`); a block is checked at its
   interior candidates and at the midpoints between them.  Segments are cut
   into independent chunks of at most ``_CHUNK`` steps, shared out between
   two threads; the runs of the samples and those of the refined segments are
   searched apart and their blocks put in segment order.
4. **Budget** of a block: ``chord_tolerance - psi_max * sqrt(3) / 2 * 10**-precision``,
   the tolerance less what rounding the joint words to ``precision`` decimals
   can move the tool (``psi_max``, the largest velocity transmission factor
   on the block, bounds ``|dp| / |d rho|``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .. import tolerances
from ..diagnostics import Diagnostic, make
from ..kinematics.orthoglide import inverse
from .replay import PathGeometry, chord_distance, path_geometry, path_points

__all__ = ["Selection", "all_finite", "rounding_bound", "select_points", "unmet_diagnostic"]


def all_finite(a) -> bool:
    """``np.isfinite(a).all()``, by one sum in place of a boolean array: the sum is
    finite unless some value is not (NaN and infinities propagate) or it overflows,
    and then the exact test decides."""
    a = np.asarray(a)
    with np.errstate(over="ignore", invalid="ignore"):
        if np.isfinite(a.sum()):
            return True
    return bool(np.isfinite(a).all())

#: Refinement of elementary steps: at most this many rounds and this many
#: sub-steps per step per round (each round divides the error by ~factor²).
_REFINE_ROUNDS = 4
_REFINE_MAX = 32
#: ... and at most this many candidates per sample in all (a real program needs ~1.1)
_REFINE_GROWTH = 8


# -- candidates -----------------------------------------------------------------------
@dataclass(frozen=True)
class _Candidates:
    """Candidate points (``c`` of them): the samples plus refinement points.

    ``sample`` is the sample index (-1 for refinement points); ``rho`` (c, 3) mm
    their joint coordinates (stored column by column); ``seg`` the
    segment of the step *ending* at the point; ``u`` its parameter on that
    segment; ``t_arr`` / ``t_dep`` arrival and departure time (s, dwells in
    between); ``s`` path length (mm); ``psi`` the largest transmission factor;
    ``step_mid`` the deviation (mm) of the one-step chord ending at the point,
    at its middle (NaN: not measured yet), which the final check of one-step
    blocks reuses.
    """

    sample: np.ndarray
    rho: np.ndarray
    seg: np.ndarray
    u: np.ndarray
    s: np.ndarray
    t_arr: np.ndarray
    t_dep: np.ndarray
    psi: np.ndarray
    step_mid: np.ndarray

    @cached_property
    def R(self) -> np.ndarray:
        """(3, c) float64, mm, ``rho`` component-first (for the kernels; no copy when ``rho``
        is stored column by column, as the kinematics stage and this module store it)."""
        return np.ascontiguousarray(self.rho.T)

    def take(self, order):
        return _Candidates(*(getattr(self, f)[order] for f in self.__dataclass_fields__))

    def concat(self, other):
        return _Candidates(*(np.concatenate((getattr(self, f), getattr(other, f)))
                             for f in self.__dataclass_fields__))


def _u_from(c: _Candidates, a: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Parameter on ``seg`` of candidate ``a`` (0 when ``a`` ends the previous segment)."""
    return np.where(c.seg[a] == seg, c.u[a], 0.0)


def _chord_deviation(c: _Candidates, geom: PathGeometry, L: float, a, b, lam):
    """Deviation (mm) of the joint chord ``a -> b`` at parameters ``lam`` from the segment
    of ``b`` (its parameter hint from :func:`_u_from`, computed in the kernel's chunks)."""
    return chord_distance(geom, L, c.R, a, b, lam, cand_seg=c.seg, cand_u=c.u)


def _base_candidates(result) -> _Candidates:
    smp, jt, plan = result.samples, result.joints, result.plan
    n = len(smp)
    psi = jt.psi[:, -1] if jt.psi.ndim == 2 else np.ones(n)
    return _Candidates(
        sample=np.arange(n), rho=np.asarray(jt.rho, np.float64),
        seg=np.asarray(smp.segment, np.int64), u=np.asarray(smp.u, np.float64),
        s=np.asarray(smp.s, np.float64), t_arr=np.asarray(plan.t, np.float64),
        t_dep=np.asarray(plan.t, np.float64) + smp.dwell, psi=np.ascontiguousarray(psi, np.float64),
        step_mid=np.full(n, np.nan))


def _onto_path(c: _Candidates, result, geom: PathGeometry, length=None) -> _Candidates:
    """Put the start and every segment end exactly on the programmed path.

    Densify samples every segment with the formula of
    :func:`~orthopost.outputs.replay.path_points` (arcs whose end radius
    differs from the start radius -- rounded coordinates, ~1 µm -- as the same
    spiral, :func:`~orthopost.densify.spiral_arc_points`), so its interior
    samples are on the path already; a segment's end point is recomputed here
    (``p(1)`` of its own segment, the programmed end) so that the blocks'
    ends are exactly where the check assumes them.
    """
    tp, m = result.toolpath, result.machine
    pick = c.u == 1.0
    pick[0] = True
    idx = np.flatnonzero(pick)
    u = np.where(idx == 0, 0.0, c.u[idx])
    pk = path_points(tp, m, c.seg[idx], u, length=length, derivatives=False)[0]
    moved = np.linalg.norm(pk - np.asarray(result.joints.p_k, np.float64)[idx], axis=1) > 1e-12
    if not moved.any():
        return c
    idx, pk = idx[moved], pk[moved]
    rho, _ = inverse(pk, m.L)
    out = {f: getattr(c, f) for f in c.__dataclass_fields__}
    out["rho"] = c.rho.copy(order="F")  # (the Result's arrays stay as they are; by columns)
    out["rho"][idx] = rho
    out["step_mid"] = np.full(len(c.rho), np.nan)  # the steps moved: nothing measured stands
    return _Candidates(**out)


#: a step is measured unless its predicted deviation is below this fraction of its budget
_PREDICTED_MARGIN = 0.25


def _steps_that_can_fail(c: _Candidates, joints, tol: float, rb: float) -> np.ndarray:
    """The elementary steps (indices ``k`` of their end candidates) that need measuring.

    A one-step chord of length ``h`` deviates from the path by
    ``h² / 8 * |J rho''|`` to leading order (the joint chord misses the joint
    path by ``h² / 8 * rho''`` at its middle, and direct kinematics' Jacobian
    maps that onto the tool, at most ``psi_max`` times longer).  ``rho''``
    (``JointSamples.d2rho_ds2``) and ``psi`` come with the samples; a step
    whose bound, with both ends' larger figures, is below ``_PREDICTED_MARGIN``
    of its budget cannot fail and is not measured (on gen_hsm programs the
    measured deviation is at most 1.006 times the estimate; the margin is 4).
    A step left out still has its middle measured if it becomes a block of its own.
    One compiled pass (``_program_kernels.steps_to_measure``).
    """
    from . import _program_kernels as K

    n = len(c.rho)
    d2 = getattr(joints, "d2rho_ds2", None)
    if d2 is None or np.shape(d2) != (n, 3) or n < 2:
        return np.arange(1, n)
    out = np.empty(n, np.int64)
    m = K.steps_to_measure(c.s, c.psi, np.asarray(d2, np.float64).T, float(tol), float(rb),
                           _PREDICTED_MARGIN, out)
    return out[:m]


def _step_deviations(c: _Candidates, geom, L, steps, tol: float, rb: float):
    """Deviation (mm) of the one-step chords ending at ``steps`` and their budgets: the
    middle (kept in ``c.step_mid``), and the larger with the quarter points where the
    middle exceeds ``_QUARTERS_FROM`` of the budget (a one-step chord's deviation is
    parabolic to leading order: the quarters are 3/4 of the middle)."""
    from . import _program_kernels as K

    steps = np.asarray(steps, np.int64)
    dev = np.empty(len(steps))
    budget = np.empty(len(steps))
    K.step_deviations(geom.kind, geom.line_pack, geom.arc_pack, float(L), c.R, c.seg, c.u, c.psi,
                      float(tol), float(rb), _QUARTERS_FROM, steps, c.step_mid, dev, budget)
    return dev, budget


#: refine measures a step's quarter points where its middle exceeds this fraction of its budget
_QUARTERS_FROM = 0.5


@dataclass(frozen=True)
class _Side:
    """The runs of the refined segments, apart from the samples' candidates.

    ``c`` holds, per refined segment ``g`` (in segment order), its run: a copy of
    the candidate the run starts from (the end of the segment before, or the
    start), the new interior points, a copy of the segment's end sample; ``key``
    (len(c),) int64 is ``g`` for every point of its run.  The selection over
    these runs and over the samples' own runs (the segments not refined) is the
    selection over all the candidates in path order, without putting them
    together: the runs are independent.
    """

    c: _Candidates
    key: np.ndarray

    @property
    def starts(self) -> np.ndarray:
        """(len(c),) bool, True at each run's first point."""
        k = self.key
        return np.concatenate(([True], k[1:] != k[:-1])) if len(k) else np.zeros(0, bool)


def _runs(c: _Candidates):
    """The runs of candidates ``c``, one per moving segment: from the candidate ending
    the segment before (or the start) to the segment's own last candidate.
    Returns (ba, bb) (r,) int64 and each run's segment (r,)."""
    ends = np.flatnonzero(c.seg[1:] != c.seg[:-1])  # candidate ending a run
    ba = np.concatenate(([0], ends))
    bb = np.concatenate((ends, [len(c.seg) - 1]))
    return ba, bb, c.seg[bb]


def _side_runs(c: _Candidates, ba, bb, segs, new: _Candidates, k_new) -> _Side:
    """The runs of segments ``segs`` (sorted; candidate runs ``ba``, ``bb`` of ``c``)
    with the interior points ``new`` (``k_new - 1`` per segment, in order)."""
    size = k_new + 1  # the start, k_new - 1 interior points, the end
    total = int(size.sum())
    first = np.cumsum(size) - size
    at_start, at_end = first, first + size - 1
    inner = np.ones(total, bool)
    inner[at_start] = False
    inner[at_end] = False
    out = {}
    for f in c.__dataclass_fields__:
        a, b = getattr(c, f), getattr(new, f)
        arr = np.empty((total, *a.shape[1:]), np.result_type(a, b),
                       order="F" if a.ndim == 2 else "C")
        arr[at_start] = a[ba]
        arr[at_end] = a[bb]
        arr[inner] = b
        out[f] = arr
    out["step_mid"][:] = np.nan  # (their steps are new: nothing measured stands)
    return _Side(_Candidates(**out), np.repeat(np.asarray(segs, np.int64), size))


def _join_sides(old: _Side | None, new: _Side) -> _Side:
    """``old``'s runs but those ``new`` replaces, and ``new``'s, in segment order."""
    if old is None or not len(old.key):
        return new
    keep = ~np.isin(old.key, new.key)
    key = np.concatenate((old.key[keep], new.key))
    order = np.argsort(key, kind="stable")  # (runs stay whole: their points share a key)
    both = old.c.take(np.flatnonzero(keep)).concat(new.c).take(order)
    if both.rho.ndim == 2:
        both = dataclasses.replace(both, rho=np.asfortranarray(both.rho))
    return _Side(both, key[order])


def _refine(c: _Candidates, result, geom, L, tol: float, rb: float, length=None):
    """Resample segments whose elementary steps leave the budget (analytic points).

    Small arcs are the usual case: densify spends the whole chord tolerance on
    their Cartesian chords.  Such a segment's interior candidates are replaced
    by a uniform sampling ``sqrt(worst ratio)`` times finer (plus 3 %), so
    every step is just inside the budget and greedy selection keeps about one
    point per new step; its end sample is kept.  Times and path lengths of new
    points are interpolated between the samples around them.  Repeats (at most
    ``_REFINE_ROUNDS``) on the resampled segments until every step holds.

    The candidates ``c`` (the samples) are not rebuilt: the refined segments' runs
    are returned apart (:class:`_Side`, None when nothing is refined), with the
    number of candidates of the whole (the samples less the refined segments'
    interior ones, plus the new points).  ``c.step_mid`` is filled in place.
    """
    tp, machine = result.toolpath, result.machine
    s0, ta0, td0, psi0 = c.s, c.t_arr, c.t_dep, c.psi  # (never written in place)
    length = tp.length if length is None else length
    nsteps = np.asarray(result.samples.seg_count, np.int64).copy()
    ba, bb, run_seg = _runs(c)
    run_of = np.full(len(tp), -1, np.int64)
    run_of[run_seg] = np.arange(len(run_seg))
    steps = _steps_that_can_fail(c, result.joints, tol, rb)  # step k: candidate k-1 -> k
    limit = _REFINE_GROWTH * len(c.rho) + 10_000
    n_all = len(c.rho)
    side, where = None, c  # ``where``: the candidates the steps index
    for _ in range(_REFINE_ROUNDS):
        if not len(steps):
            break
        dev, budget = _step_deviations(where, geom, L, steps, tol, rb)
        bad = ~(dev <= budget)
        if not bad.any():
            break
        ratio = np.zeros(len(tp))
        r = np.where(budget[bad] > 0, dev[bad] / np.maximum(budget[bad], 1e-300), 4.0)
        np.maximum.at(ratio, where.seg[steps[bad]], np.where(np.isfinite(r), r, 4.0))
        segs = np.flatnonzero(ratio > 0)
        k_old = nsteps[segs]
        k_new = np.maximum(k_old + 1, np.ceil(k_old * np.sqrt(np.minimum(ratio[segs], 1e6))
                                              * 1.03)).astype(np.int64)
        k_new = np.minimum(k_new, k_old * _REFINE_MAX)
        if (k_new - k_old).sum() + n_all > limit:
            break  # beyond any real arc's needs: leave it to PT003 rather than run out of memory
        n_all += int((k_new - k_old).sum())
        nsteps[segs] = k_new
        # the new uniform interior points of those segments
        owner = np.repeat(segs, k_new - 1)
        j = np.arange(len(owner)) - np.repeat(np.cumsum(k_new - 1) - (k_new - 1), k_new - 1) + 1
        u = j / np.repeat(k_new, k_new - 1)
        runs = run_of[segs]
        s_end = np.zeros(len(tp))
        s_end[segs] = c.s[bb[runs]]  # (the end samples: never moved)
        s = s_end[owner] - (1.0 - u) * length[owner]
        hi = np.clip(np.searchsorted(s0, s), 1, len(s0) - 1)
        lo = hi - 1
        w = np.clip((s - s0[lo]) / np.maximum(s0[hi] - s0[lo], 1e-300), 0.0, 1.0)
        tt = td0[lo] + w * (ta0[hi] - td0[lo])
        pk = path_points(tp, machine, owner, u, length=length, derivatives=False)[0]
        rho, _ = inverse(pk, L)
        new = _Candidates(sample=np.full(len(owner), -1), rho=rho, seg=owner, u=u, s=s,
                          t_arr=tt, t_dep=tt, psi=np.maximum(psi0[lo], psi0[hi]),
                          step_mid=np.full(len(owner), np.nan))
        side = _join_sides(side, _side_runs(c, ba[runs], bb[runs], segs, new, k_new))
        where = side.c
        redo = np.zeros(len(tp), bool)
        redo[segs] = True
        steps = np.flatnonzero(redo[side.key] & ~side.starts)  # their steps, to measure
    return side, n_all


# -- selection ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Selection:
    """The kept points of a joint-space program (``k`` points, ``k - 1`` blocks).

    Attributes
    ----------
    sample : (k,) int64, sample index of each point (-1 for a refinement point
        computed on the analytic path between two samples)
    rho : (k, 3) float64, mm, actuator coordinates (before encoder offsets)
    t : (k,) float64, s, planned arrival time at each point
    duration : (k - 1,) float64, s, planned duration of each block (dwells excluded)
    segment : (k - 1,) int64, toolpath segment of each block
    deviation : (k - 1,) float64, mm, largest checked deviation of each block
    budget : (k - 1,) float64, mm, the deviation each block was allowed
    n_candidates : int, samples plus refinement points
    diagnostics : tuple of Diagnostic (PT001 short blocks, PT003 unmet tolerance)
    unmet : (blocks, worst deviation mm, its budget mm, source line) behind the PT003
        diagnostic, or None (a streamed program adds them up over its chunks)
    """

    sample: np.ndarray
    rho: np.ndarray
    t: np.ndarray
    duration: np.ndarray
    segment: np.ndarray
    deviation: np.ndarray
    budget: np.ndarray
    n_candidates: int
    diagnostics: tuple[Diagnostic, ...] = ()
    unmet: tuple | None = None

    def __len__(self) -> int:
        return len(self.sample)


def rounding_bound(precision: int) -> float:
    """Largest joint-space displacement (mm) from rounding three words to ``precision`` decimals."""
    return math.sqrt(3.0) * 0.5 * 10.0 ** -int(precision)


def _check_blocks(c: _Candidates, geom, L, ba, bb, budget_of):
    """Deviation of the joint chords ``ba -> bb`` (candidate indices, ``bb > ba``): the
    numpy formulation of ``_program_kernels.block_deviations`` (its tests' reference).

    Each block is checked at its interior candidates and at the midpoints
    between consecutive candidates (``2 (bb - ba) - 1`` points, parameter
    ``lam`` by path length).  Returns each block's worst deviation and budget,
    and per point its deviation, block, and index ``j`` (odd ``j``: on the
    candidate ``lo + 1``).
    """
    ln = bb - ba
    npts = 2 * ln - 1
    blk = np.repeat(np.arange(len(ba)), npts)
    offs = np.cumsum(npts) - npts
    j = np.arange(len(blk)) - offs[blk]  # 0 .. 2 ln - 2
    a, b = ba[blk], bb[blk]
    lo = a + j // 2  # point j lies between candidates lo and lo + 1 (odd j: on lo + 1)
    span = c.s[b] - c.s[a]
    span = np.where(span > 0, span, 1.0)
    lam_lo = (c.s[lo] - c.s[a]) / span
    lam_hi = (c.s[lo + 1] - c.s[a]) / span
    lam = np.where(j % 2 == 1, lam_hi, 0.5 * (lam_lo + lam_hi))
    dev = _chord_deviation(c, geom, L, a, b, lam)
    worst = np.maximum.reduceat(dev, offs) if len(offs) else np.zeros(0)
    # the block's budget: the largest psi over its candidates (both ends and inside)
    psi_pts = np.maximum(c.psi[lo], c.psi[lo + 1])
    budget = budget_of(np.maximum.reduceat(psi_pts, offs)) if len(offs) else np.zeros(0)
    return worst, budget, dev, blk, j, lo


#: Runs are cut into chunks of at most this many steps (each cut costs at most one
#: block); the chunks are independent, and their search is shared out between threads.
#: (The value is part of the output: another one would cut other blocks.)
_CHUNK = 512


#: chunks of at most this many steps are first tried as one block
_WHOLE_FIRST = 16


def _greedy(c: _Candidates, geom, L, ba, bb, tol: float, rb: float):
    """Greedy selection over all chunks ``[ba, bb]`` (candidate indices).

    From the current point of every chunk, the longest block that holds its
    budget (``tol - rb * psi_max``) is found by a galloping search: try the
    previous block's length (a chunk of at most ``_WHOLE_FIRST`` steps whole,
    first), grow by half while it holds, then bisect between the longest block
    that held (``lo``) and the shortest that failed (``hi``); a test is first
    made at the chord's middle against the looser budget of its two ends, and
    only a block that passes there is checked in full (:func:`_check_blocks`'s
    points, stopping at the first beyond the budget).  One-step blocks always
    hold (the candidates were refined so), so ``lo`` starts at 1.  A compiled
    loop (``_program_kernels.greedy``), the chunks shared out between threads
    (they are independent).

    Returns the kept candidate indices (sorted, chunk ends included) and, per
    candidate ``a`` (``(c,)`` arrays, NaN elsewhere), the worst deviation and
    budget of the kept block starting at ``a`` when it is longer than one step
    (measured by the search's last successful test, which checked that block).
    """
    from . import _program_kernels as K

    n = len(c.rho)
    rec_dev = np.full(n, np.nan)
    rec_bud = np.full(n, np.nan)
    mark = np.zeros(n, bool)
    args = (geom.kind, geom.line_pack, geom.arc_pack, float(L), c.R, c.seg, c.u, c.s, c.psi,
            float(tol), float(rb))
    ba = np.asarray(ba, np.int64)
    bb = np.asarray(bb, np.int64)

    def part(i, j):
        K.greedy(*args, ba[i:j], bb[i:j], _WHOLE_FIRST, mark, rec_dev, rec_bud)

    K.share_out(part, len(ba), weight=bb - ba)
    return np.flatnonzero(mark), rec_dev, rec_bud


def _kept_deviation(c: _Candidates, geom, L, a, b, rec_dev, rec_bud, tol: float, rb: float):
    """Worst deviation and budget of the kept blocks ``a -> b`` (candidate indices).

    The same figures as :func:`_check_blocks` on those blocks, without measuring
    again what was measured: a block longer than one step was checked by the
    greedy search's last successful test (``rec_dev``, ``rec_bud``); a one-step
    block is checked at its middle, which is ``step_mid``.  Anything else (a
    zero-length step, or a block no test recorded) is checked here, by the compiled
    form of :func:`_check_blocks` (``_program_kernels.block_deviations``).  Budgets
    are ``tol - rb * psi_max`` (mm).  The known figures are gathered by one compiled
    pass (``_program_kernels.kept_figures``).
    """
    from . import _program_kernels as K

    a = np.asarray(a, np.int64)
    b = np.asarray(b, np.int64)
    dev, bud = np.empty(len(a)), np.empty(len(a))
    redo = np.empty(len(a), np.int64)
    redo = redo[:K.kept_figures(a, b, rec_dev, rec_bud, c.s, c.step_mid, c.psi, float(tol),
                                float(rb), dev, bud, redo)]
    if len(redo):  # (one compiled pass: _check_blocks' points and figures)
        d, u = np.empty(len(redo)), np.empty(len(redo))
        K.block_deviations(geom.kind, geom.line_pack, geom.arc_pack, float(L), c.R, c.seg, c.u,
                           c.s, c.psi, float(tol), float(rb), a[redo], b[redo], d, u)
        dev[redo], bud[redo] = d, u
    return dev, bud


def _blocks(c: _Candidates, geom, L, ba, bb, tol: float, rb: float, same_run):
    """The kept blocks of the runs ``[ba, bb]`` of candidates ``c`` (greedy, per chunk):
    their start and end candidates (sorted) and worst deviation and budget (mm).
    ``same_run(x, y)``: whether consecutive kept candidates ``x``, ``y`` are in one
    run (the kept candidates of other runs of ``c`` may lie between the runs)."""
    keep, rec_dev, rec_bud = _greedy(c, geom, L, *_chunks(ba, bb), tol, rb)
    x, y = keep[:-1], keep[1:]
    inside = same_run(x, y)
    a, b = x[inside], y[inside]
    dev, bud = _kept_deviation(c, geom, L, a, b, rec_dev, rec_bud, tol, rb)
    return a, b, dev, bud


def _chunks(ba, bb):
    """Cut runs ``[ba, bb]`` into chunks of at most ``_CHUNK`` steps, as even as possible."""
    k = np.maximum(1, -(-(bb - ba) // _CHUNK))
    run = np.repeat(np.arange(len(ba)), k)
    i = np.arange(len(run)) - np.repeat(np.cumsum(k) - k, k)
    start = ba[run] + (i * (bb - ba)[run]) // k[run]
    stop = ba[run] + ((i + 1) * (bb - ba)[run]) // k[run]
    return start, stop


def unmet_diagnostic(unmet, tol: float, src: str) -> Diagnostic:
    """The PT003 diagnostic of ``unmet = (blocks, worst deviation, its budget, line)``."""
    n, dev, bud, line = unmet
    return make(
        "PT003", f"{n} joint-space block(s) cannot be brought within the chord "
        f"tolerance (worst {dev * 1e3:.3f} um against a budget of {bud * 1e3:.3f} um"
        f"{'; the precision is too coarse for the tolerance' if bud <= 0 else ''})",
        file=src, line=line, value=dev, limit=float(tol), unit="mm")


def select_points(result, chord_tolerance: float | None = None,
                  precision: int | None = None, *, start=None,
                  geometry: PathGeometry | None = None) -> Selection:
    """Choose the points of the joint-space program (see the module docstring).

    Parameters
    ----------
    result : orthopost.pipeline.Result, a whole program or a chunk of one
        (``result.span``: the diagnostics' sample indices are the program's)
    chord_tolerance : float, mm (default ``machine.post.chord_tolerance``)
    precision : int, decimals of the joint words (default ``machine.post.precision``)
    start : (3,) float, mm, optional
        Joint coordinates of the first point, for a chunk: the previous chunk's
        last point (``Selection.rho[-1]``), which the whole program's selection
        puts on the end of the segment before the chunk -- so that a program
        selected chunk by chunk has exactly the points of the whole one.
    geometry : PathGeometry, optional, ``replay.path_geometry(result.toolpath,
        result.machine)`` when the caller has it already (the writer hands the same
        one to the replay)

    Returns
    -------
    Selection.  Raises ValueError if some sample is unreachable (no joint
    coordinates exist there; :func:`write_joint_program` reports it instead).
    """
    machine = result.machine
    tol = machine.post.chord_tolerance if chord_tolerance is None else float(chord_tolerance)
    prec = machine.post.precision if precision is None else int(precision)
    if not tol > 0:
        raise ValueError(f"chord_tolerance must be > 0, got {tol}")
    if not all_finite(result.joints.rho):
        raise ValueError("some samples are unreachable: no joint-space program exists")
    L = machine.L
    rb = rounding_bound(prec)

    def budget_of(psi):
        return tol - rb * psi

    geom = path_geometry(result.toolpath, machine) if geometry is None else geometry
    cand = _base_candidates(result)
    diags: list[Diagnostic] = []
    length = result.toolpath.length  # (m,) mm (a property: computed on each access)
    if len(cand.rho) >= 2:
        cand = _onto_path(cand, result, geom, length)
    if start is not None and len(cand.rho):
        rho = cand.rho  # (_onto_path's copy, or a copy: not the Result's own; by columns)
        if np.shares_memory(rho, result.joints.rho):
            rho = rho.copy(order="F")
        rho[0] = start
        cand = _Candidates(**{**{f: getattr(cand, f) for f in cand.__dataclass_fields__},
                              "rho": rho})
    if len(cand.rho) < 2:
        return Selection(cand.sample, cand.rho, cand.t_arr, np.zeros(0), np.zeros(0, np.int64),
                         np.zeros(0), np.zeros(0), len(cand.rho), ())
    side, n_all = None, len(cand.rho)
    if budget_of(float(np.max(cand.psi))) > 0:  # else: precision too coarse, PT003 below
        side, n_all = _refine(cand, result, geom, L, tol, rb, length)
    # runs: one per moving segment, from the previous segment's end to its own end; the
    # refined segments' runs are apart (``side``), and the two sets are independent
    ba, bb, run_seg = _runs(cand)
    refined = np.zeros(len(result.toolpath), bool)
    if side is not None:
        refined[side.key] = True
        own = ~refined[run_seg]
        ba, bb = ba[own], bb[own]
    parts = [_blocks(cand, geom, L, ba, bb, tol, rb,
                     lambda x, y: ~refined[cand.seg[y]]) + (cand,)]
    if side is not None:
        sb, sk = _side_runs_bounds(side)
        parts.append(_blocks(side.c, geom, L, sb, sk, tol, rb,
                             lambda x, y: side.key[x] == side.key[y]) + (side.c,))
    # the blocks of both in segment (= path) order; the kept points: the start, then
    # every block's end
    if len(parts) == 1:
        a, b, dev, bud, _ = parts[0]
        seg = cand.seg[b]
        picks = [(slice(None), a, b)]
    else:
        seg = np.concatenate([pc.seg[pb] for _, pb, _, _, pc in parts])
        order = np.argsort(seg, kind="stable")  # (two sorted runs: one merge)
        seg = seg[order]
        src_of = np.repeat(np.arange(len(parts), dtype=np.int8),
                           [len(pb) for _, pb, *_ in parts])[order]
        a, b, dev, bud = (np.concatenate([p[i] for p in parts])[order] for i in range(4))
        picks = [(w, a[w], b[w]) for w in (np.flatnonzero(src_of == i) for i in range(len(parts)))]

    def gather(field, at_starts=False):
        """``field`` (1-D) of the start, then of every block's end (``at_starts``: of
        every block's start)."""
        arrays = [getattr(p[4], field) for p in parts]
        out = np.empty(len(b) + (0 if at_starts else 1), arrays[0].dtype)
        if not at_starts:
            out[0] = arrays[0][0]
        into = out if at_starts else out[1:]
        for arr, (w, pa, pb) in zip(arrays, picks):
            into[w] = arr[pa if at_starts else pb]
        return out

    rho = np.empty((len(b) + 1, 3), order="F")  # (by columns, as the stages store it)
    for j in range(3):
        col = rho[:, j]
        col[0] = cand.rho[0, j]
        for p, (w, _, pb) in zip(parts, picks):
            col[1:][w] = p[4].rho[pb, j]
    sample, t_arr = gather("sample"), gather("t_arr")
    t_dep = gather("t_dep", at_starts=True)
    dur = t_arr[1:] - t_dep
    sel_line = result.toolpath.line
    bad = np.flatnonzero(dev > bud)
    src = result.source.path
    unmet = None
    if len(bad):
        k = bad[np.argmax(dev[bad] - bud[bad])]
        unmet = (len(bad), float(dev[k]), float(bud[k]), int(sel_line[seg[k]]))
        diags.append(unmet_diagnostic(unmet, tol, src))
    diags.extend(_short_blocks(result, sample, t_arr, seg, dur))
    return Selection(sample=sample, rho=rho, t=t_arr, duration=dur, segment=seg, deviation=dev,
                     budget=bud, n_candidates=n_all, diagnostics=tuple(diags), unmet=unmet)


def _side_runs_bounds(side: _Side):
    """The runs of ``side``: (first, last) point of each (r,) int64."""
    first = np.flatnonzero(side.starts)
    last = np.concatenate((first[1:], [len(side.key)])) - 1
    return first, last


def _short_blocks(result, samp, t_kept, seg, dur):
    """PT001: blocks shorter than the servo period, one diagnostic per segment
    (``samp``, ``t_kept``: sample index and arrival time of the kept points)."""
    servo = result.machine.motion.servo_period
    short = np.flatnonzero(dur < servo * (1.0 - tolerances.LIMIT_RTOL))
    if not len(short):
        return []
    tp = result.toolpath
    out = []
    s = seg[short]
    starts = np.concatenate(([0], np.flatnonzero(np.diff(s)) + 1))
    counts = np.diff(np.concatenate((starts, [len(s)])))
    span = getattr(result, "span", None)
    off = span.first_sample if span is not None else 0  # the program's sample indices
    for st, cnt in zip(starts.tolist(), counts.tolist()):
        grp = short[st:st + cnt]
        w = grp[np.argmin(dur[grp])]
        sg = int(seg[w])
        first = samp[grp[0] + 1]
        worst = samp[w + 1]
        last = samp[grp[-1] + 1]
        out.append(make(
            "PT001", f"{cnt} joint-space block(s) shorter than the servo period "
            f"(shortest {dur[w] * 1e3:.4g} ms < {servo * 1e3:.4g} ms)",
            file=result.source.path, line=int(tp.line[sg]), column=int(tp.column[sg]),
            first_sample=int(first) + off if first >= 0 else None,
            worst_sample=int(worst) + off if worst >= 0 else None,
            last_sample=int(last) + off if last >= 0 else None,
            value=float(dur[w]), limit=float(servo), unit="s",
            time=float(t_kept[w + 1])))
    return out
