"""The workspace margin's numpy formulation, as orthopost/geometry/workspace.py had it
before its compiled passes (commit 27d1f2c): the oracle the compiled margins must equal
bit for bit (test_margin_kernels.py).  ``transmission_factors``, ``inverse`` and
``leg_directions`` are the kinematics stage's (tested against numpy's SVD and closed forms
in tests/kinematics)."""

from __future__ import annotations

import numpy as np

from orthopost.geometry.workspace import CONSTRAINTS, Margin, PRUNE_SLOPE, _CANDIDATES, _REACH
from orthopost.kinematics.conditioning import transmission_factors
from orthopost.kinematics.orthoglide import inverse, leg_directions

PRUNE_STEP = 2.0
_CHUNK = 262_144


def constraint_margins(points_k, machine, psi_bounds=None, kappa_max=None):
    """Every workspace constraint's margin at points, positive where it holds.

    Parameters
    ----------
    points_k : (n, 3) float, mm, in K
    machine : Machine
    psi_bounds : (float, float), optional, default the machine's limits
    kappa_max : float, optional, default the machine's limit

    Returns
    -------
    margins : (n, 9) float, columns :data:`CONSTRAINTS`: ``L - sqrt(L² - radicand_i)``
        (mm), ``min(rho_i - stroke_min_i, stroke_max_i - rho_i)`` (mm), and
        ``L log(psi_1 / psi_min)``, ``L log(psi_max / psi_3)``, ``L log(kappa_max / kappa)``.
        The stroke and conditioning columns are NaN where a leg cannot reach.
    psi : (n, 3) float, ascending; NaN where unreachable
    kappa : (n,) float; NaN where unreachable
    """
    lo_psi, hi_psi = psi_bounds or (machine.limits.psi_min, machine.limits.psi_max)
    kmax = machine.limits.kappa_max if kappa_max is None else kappa_max
    p = np.asarray(points_k, dtype=np.float64).reshape(-1, 3)
    L = machine.L
    stroke = machine.stroke
    out = np.full((len(p), len(CONSTRAINTS)), np.nan)
    rho, radicand = inverse(p, L)
    # radicand = L² - r² with r the distance of p from leg i's axis: margin in mm
    out[:, 0:3] = L - np.sqrt(np.maximum(L * L - radicand, 0.0))
    ok = (radicand >= 0).all(axis=1)
    out[:, 3:6] = np.minimum(rho - stroke[0], stroke[1] - rho)
    out[~ok, 3:6] = np.nan
    psi = np.full((len(p), 3), np.nan)
    kappa = np.full(len(p), np.nan)
    if ok.any():
        ps, ka = transmission_factors(leg_directions(p[ok], rho[ok], L))
        psi[ok], kappa[ok] = ps, ka
        with np.errstate(divide="ignore", invalid="ignore"):
            g = L * np.stack((np.log(ps[:, 0] / lo_psi), np.log(hi_psi / ps[:, 2]), np.log(kmax / ka)), axis=1)
        out[ok, 6:9] = np.clip(np.nan_to_num(g, nan=-L, neginf=-L, posinf=L), -L, L)
    return out, psi, kappa


def _combine(margins):
    """Reach and conditioned fields (n,) from :func:`constraint_margins` columns."""
    reach = np.fmin.reduce(margins[:, _REACH], axis=1)  # fmin: NaN strokes where a leg is out
    cond = np.where(reach >= 0, np.fmin(reach, np.fmin.reduce(margins[:, 6:], axis=1)), reach)
    return reach, cond


def boundary_margin(points_k, machine, psi_bounds=None, kappa_max=None, *,
                    step: float = 1e-3) -> np.ndarray:
    """Margin of points to the conditioned workspace's edge: (n, 3) mm in K -> (n,) mm.

    Positive inside the conditioned workspace (the distance to its boundary),
    negative outside (a lower bound of the distance to it).

    Every constraint ``c`` of :data:`CONSTRAINTS` gives the first-order
    (Newton) distance ``f_c / |grad f_c|`` to its own zero set.  Inside, the
    distance to the boundary of the intersection of the constraints is the
    smallest of these (a straight path to the edge leaves through one of
    them), so creases where two constraints meet need no special case; the
    first-order step is exact for a plane and off by about ``d² / (2 R)`` at
    distance ``d`` from a boundary of curvature radius ``R`` (R ~ 100 mm on
    the Orthoglide's psi_max surface: 0.02 mm at 2 mm, 0.5 mm at 10 mm, ~15 %
    at 40 mm): accurate where the margin is small.  :func:`refine_margin`
    measures a few points exactly.

    The gradient takes, per axis, the larger magnitude of the forward and
    backward differences (``step`` mm): where a constraint has a crease (two
    transmission factors crossing, e.g. on the diagonal x = y = z) this
    overestimates the slope, so the margin errs on the small (safe) side.
    """
    p = np.asarray(points_k, dtype=np.float64).reshape(-1, 3)
    out = np.empty(len(p))
    chunk = _CHUNK // 8
    for a in range(0, len(p), chunk):
        out[a:a + chunk] = _margin_chunk(p[a:a + chunk], machine, psi_bounds, kappa_max, step)
    return out


def _margin_chunk(p, machine, psi_bounds, kappa_max, step):
    n = len(p)
    offsets = np.concatenate((np.zeros((1, 3)), step * np.eye(3), -step * np.eye(3)))
    pts = (p[None, :, :] + offsets[:, None, :]).reshape(-1, 3)
    f = constraint_margins(pts, machine, psi_bounds, kappa_max)[0].reshape(7, n, len(CONSTRAINTS))
    f0 = f[0]
    fwd = (f[1:4] - f0) / step
    bwd = (f0 - f[4:7]) / step
    slope = np.sqrt(np.sum(np.fmax(np.abs(fwd), np.abs(bwd)) ** 2, axis=0))  # (n, C)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = f0 / slope
    d = np.where(np.isfinite(d), d, np.nan)
    reach, cond = _combine(f0)
    inside = cond > 0
    margin_in = np.fmin.reduce(d, axis=1)
    margin_out = -np.fmax.reduce(np.where(d < 0, -d, np.nan), axis=1)
    return np.where(inside, margin_in, np.where(np.isnan(margin_out), 0.0, margin_out))


def _sphere_directions(n: int) -> np.ndarray:
    """(n, 3) nearly uniform unit vectors (Fibonacci lattice on the sphere)."""
    i = np.arange(n) + 0.5
    phi = np.arccos(1.0 - 2.0 * i / n)
    theta = np.pi * (1.0 + 5.0 ** 0.5) * i
    return np.stack((np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)), axis=1)


def refine_margin(points_k, machine, psi_bounds=None, kappa_max=None, *, estimate=None,
                  directions: int = 400, steps: int = 20) -> np.ndarray:
    """Distance from inside points to the conditioned edge by casting rays: (k, 3) mm -> (k,) mm.

    From every point, ``directions`` rays (a Fibonacci lattice) are bisected
    ``steps`` times for the radius where they leave the conditioned workspace;
    the smallest radius is the margin.  It never undercuts the true distance
    by more than the bisection's resolution and exceeds it by about
    ``d (1 - cos(gap / 2))`` with the lattice's angular gap (0.2 % of ``d``
    for 400 rays).  About 10 000 field evaluations a point: for a few points
    (the candidates of :func:`program_margin`), not for whole programs.
    Points outside the conditioned workspace get 0.
    """
    p = np.asarray(points_k, dtype=np.float64).reshape(-1, 3)
    dirs = _sphere_directions(directions)
    est = boundary_margin(p, machine, psi_bounds, kappa_max) if estimate is None else np.asarray(estimate)
    out = np.zeros(len(p))
    for k in range(len(p)):  # one iteration per candidate point, each fully vectorized over its rays
        if not est[k] > 0:
            continue
        hi = np.full(len(dirs), 2.0 * est[k] + 10.0)
        lo = np.zeros(len(dirs))
        for _ in range(4):  # make sure every ray's upper end is outside
            inside = _combine(constraint_margins(p[k] + hi[:, None] * dirs, machine, psi_bounds, kappa_max)[0])[1] > 0
            if not inside.any():
                break
            hi = np.where(inside, 2.0 * hi, hi)
        for _ in range(steps):
            mid = 0.5 * (lo + hi)
            inside = _combine(constraint_margins(p[k] + mid[:, None] * dirs, machine, psi_bounds, kappa_max)[0])[1] > 0
            lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
        out[k] = float(hi.min())
    return out


def _pruned_margins(p_k, s, machine):
    """First-order margins (n,) of the samples that could be among the worst, NaN elsewhere.

    The distance to the edge changes by at most the distance moved, and a sample
    between two measured ones ``a``, ``b`` (path length ``Δs`` apart) is within
    ``s_i - s_a`` of one and ``s_b - s_i`` of the other, so its margin is at least
    ``(m_a + m_b - Δs) / 2``.  Samples every :data:`PRUNE_STEP` mm of path (and
    the path's ends) are measured first; a stretch between two of them is measured
    sample by sample only if that bound (with slope :data:`PRUNE_SLOPE`, for the
    first-order estimate's own error) reaches 30 % + 1 mm above the smallest
    measured (the candidates' window of :func:`program_margin`).  Where the
    path is long and away from the edge this measures a few percent of the samples.
    """
    n = len(p_k)
    if n <= 2:
        return boundary_margin(p_k, machine)
    cell = np.floor((s - s[0]) / PRUNE_STEP)
    first = np.flatnonzero(np.diff(cell) > 0) + 1
    keep = np.unique(np.concatenate(([0], first, [n - 1])))
    out = np.full(n, np.nan)
    out[keep] = boundary_margin(p_k[keep], machine)
    mk = np.where(np.isfinite(out[keep]), out[keep], -np.inf)  # unknown: measure around it
    low = np.min(mk)
    window = _window(low) if np.isfinite(low) else np.inf
    a, b = keep[:-1], keep[1:]
    lower = 0.5 * (mk[:-1] + mk[1:] - PRUNE_SLOPE * (s[b] - s[a]))
    todo = (b - a > 1) & ~(lower > window)
    if todo.any():
        lo, counts = a[todo] + 1, b[todo] - a[todo] - 1  # the samples strictly between
        offset = np.repeat(lo - np.concatenate(([0], np.cumsum(counts)[:-1])), counts)
        idx = offset + np.arange(int(counts.sum()))
        out[idx] = boundary_margin(p_k[idx], machine)
    return out


def _window(low: float) -> float:
    """The candidates' window above the smallest first-order margin ``low``: 30 % + 1 mm."""
    return low + 0.3 * abs(low) + 1.0


def program_margin(result, *, beat: float | None = None) -> Margin | None:
    """Smallest margin of a pipeline :class:`~orthopost.pipeline.Result` to the conditioned edge.

    Uses ``result.joints.p_k`` (the samples in K) and ``result.machine``;
    ``None`` when the program has no samples.  The samples get the
    first-order margin of :func:`boundary_margin` where they could be among the worst
    (:func:`_pruned_margins`: exact pruning by the path's length); the candidates for the worst
    (first-order margin within 30 % + 1 mm of the smallest, at most
    :data:`_CANDIDATES` distinct positions) are then measured by
    :func:`refine_margin`, and ``margins`` holds those refined values.

    ``beat`` (mm): the smallest margin already found in other parts of the same program
    (a streamed run's earlier chunks).  Where this part's first-order worst lies above the
    candidates' window of ``beat`` it cannot be the program's worst, and the ray casting
    (~0.1-0.5 s) is skipped: the first-order value is returned.
    """
    p_k = np.asarray(result.joints.p_k, dtype=np.float64)
    if not len(p_k):
        return None
    machine = result.machine
    margins = _pruned_margins(p_k, np.asarray(result.samples.s, dtype=np.float64), machine)
    finite = np.where(np.isfinite(margins), margins, np.inf)
    worst = int(np.argmin(finite))
    could_win = beat is None or finite[worst] <= _window(beat)
    if finite[worst] > 0 and could_win:
        # the first-order margins are ~exact when small but can be ~10 % off at 40 mm:
        # cast rays from the candidates that could be the worst, and take the best of those
        cand = np.nonzero(finite <= _window(finite[worst]))[0]
        _, first = np.unique(np.round(p_k[cand], 1), axis=0, return_index=True)
        cand = cand[np.sort(first)]
        cand = cand[np.argsort(finite[cand], kind="stable")[:_CANDIDATES]]
        exact = refine_margin(p_k[cand], machine, estimate=finite[cand])
        margins = margins.copy()
        margins[cand] = exact
        worst = int(cand[np.argmin(exact)])
    seg = int(result.samples.segment[worst])
    tp = result.toolpath
    margins.setflags(write=False)
    return Margin(float(margins[worst]), worst, seg, int(tp.line[seg]), int(tp.column[seg]),
                  tp.source.path, margins)
