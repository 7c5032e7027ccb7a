"""The machine's workspace on a grid, its envelope meshes, and a program's margin to the edge.

Two regions of the kinematic frame K (mm):

* **reachable**: every leg's inverse-kinematics radicand is >= 0 and every
  actuator coordinate lies within its stroke;
* **conditioned**: reachable, every velocity transmission factor within the
  psi bounds and the condition number within the kappa limit.

Each region is the positive set of a continuous field sampled on a regular
grid (:class:`WorkspaceField`), positive inside, zero on the boundary:

* reach = min over legs of ``L - sqrt(L² - radicand_i)`` (the IK domain margin,
  mm) and, where that is >= 0, of ``rho_i - stroke_min_i`` and
  ``stroke_max_i - rho_i`` (mm);
* conditioned = min(reach, ``L * log(psi_1 / psi_min)``,
  ``L * log(psi_max / psi_3)``, ``L * log(kappa_max / kappa)``) — the log
  ratios are scaled by L only so that both kinds of margin have comparable
  slopes (about 1 per mm) where the minimum switches between them.

Marching cubes (scikit-image) turns a field into a watertight triangle mesh
(trimesh): the grid spans the whole reachable range plus two cells, so the
field is negative on its border and every surface closes.

:func:`boundary_margin` gives the signed distance of points to the edge of the
conditioned workspace (mm, positive inside), pointwise from the constraints
themselves (no grid: exact where the margin is small, see its docstring);
:func:`program_margin` applies it to a pipeline result and names the worst
sample and its source line.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from .sdf import grid_nodes

__all__ = [
    "DEFAULT_RESOLUTION",
    "WorkspaceField",
    "Envelopes",
    "Margin",
    "grid_bounds",
    "workspace_field",
    "CONSTRAINTS",
    "constraint_margins",
    "field_at",
    "envelope",
    "workspace_meshes",
    "kinematic_to_machine_matrix",
    "boundary_margin",
    "refine_margin",
    "program_margin",
]

#: Default grid spacing (mm): 4 mm resolves the Orthoglide's 200 mm cube to
#: about 0.1 % in volume (docs/workspace.md has the convergence figures) in a
#: few seconds.
DEFAULT_RESOLUTION = 4.0

#: Samples whose margin :func:`program_margin` refines by ray casting (the
#: smallest first-order margins, one per distinct 0.1 mm position).
_CANDIDATES = 24

#: Points evaluated per kinematics call (memory: ~40 floats a point).
_CHUNK = 262_144


@dataclass(frozen=True)
class WorkspaceField:
    """Workspace fields sampled at the nodes of a regular grid in K.

    Node ``(i, j, k)`` is at ``origin + spacing * (i, j, k)``.

    Attributes
    ----------
    origin : (3,) float64, mm, in K
    spacing : float, mm
    reach : (nx, ny, nz) float64, mm, > 0 inside the reachable workspace
    conditioned : (nx, ny, nz) float64, mm-scaled, > 0 inside the conditioned workspace
    psi : (nx, ny, nz, 3) float64, transmission factors, ascending (NaN where unreachable)
    kappa : (nx, ny, nz) float64, condition number (NaN where unreachable)
    psi_bounds : (float, float), the psi bounds used
    kappa_max : float, the kappa limit used
    """

    origin: np.ndarray
    spacing: float
    reach: np.ndarray
    conditioned: np.ndarray
    psi: np.ndarray
    kappa: np.ndarray
    psi_bounds: tuple[float, float]
    kappa_max: float

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.reach.shape

    def axis(self, a: int) -> np.ndarray:
        """Node coordinates along axis ``a`` (mm, K)."""
        return self.origin[a] + self.spacing * np.arange(self.shape[a])


#: Columns of :func:`constraint_margins`: three IK-domain margins, three stroke
#: margins (mm), then psi_min, psi_max and kappa (L-scaled log ratios).
CONSTRAINTS = ("domain_1", "domain_2", "domain_3", "stroke_1", "stroke_2", "stroke_3",
               "psi_min", "psi_max", "kappa")
_REACH = slice(0, 6)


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
        ``L log(psi_1 / psi_min)``, ``L log(psi_max / psi_3)``, ``L log(kappa_max / kappa)``
        (each clipped to [-L, L], -L where not a number).
        The stroke and conditioning columns are NaN where a leg cannot reach.
    psi : (n, 3) float, ascending; NaN where unreachable
    kappa : (n,) float; NaN where unreachable

    Compiled passes (:func:`_fields`): the operations of :func:`~orthopost.kinematics.inverse`,
    :func:`~orthopost.kinematics.leg_directions` and
    :func:`~orthopost.kinematics.transmission_factors`, the same bits.
    """
    from ._margin_kernels import field_columns

    p = np.ascontiguousarray(np.asarray(points_k, dtype=np.float64).reshape(-1, 3))
    n = len(p)
    out = np.empty((n, len(CONSTRAINTS)))
    psi = np.empty((n, 3))
    kappa = np.empty(n)
    terms = _FieldTerms(machine, psi_bounds, kappa_max)
    for a in range(0, n, _FIELD_CHUNK):
        b = min(a + _FIELD_CHUNK, n)
        F, R, ok = _fields(p[a:b], terms, psi[a:b].T, kappa[a:b])
        field_columns(F, R, ok, terms.L, out[a:b])
    return out, psi, kappa


#: points per call of the field kernels (their scratch, ~23 floats a point, stays in cache)
_FIELD_CHUNK = 8192

_LOCAL = threading.local()


def _scratch(name: str, shape, dtype=np.float64) -> np.ndarray:
    """The calling thread's work buffer ``name`` of at least ``shape``, reused call after
    call (fresh pages cost more than the margin's arithmetic on this kind of VM)."""
    size = 1
    for d in shape:
        size *= int(d)
    buf = getattr(_LOCAL, name, None)
    if buf is None or buf.size < size or buf.dtype != dtype:
        buf = np.empty(size, dtype=dtype)
        setattr(_LOCAL, name, buf)
    return buf[:size].reshape(shape)


class _FieldTerms:
    """The machine's scalars of the field kernels."""

    def __init__(self, machine, psi_bounds=None, kappa_max=None):
        lo_psi, hi_psi = psi_bounds or (machine.limits.psi_min, machine.limits.psi_max)
        self.lo_psi, self.hi_psi = float(lo_psi), float(hi_psi)
        self.kmax = float(machine.limits.kappa_max if kappa_max is None else kappa_max)
        self.L = float(machine.L)
        lo, hi = machine.stroke
        self.lo = np.ascontiguousarray(lo, dtype=np.float64)
        self.hi = np.ascontiguousarray(hi, dtype=np.float64)


_NO_PSI = np.empty((3, 0))


def _fields(P, terms: _FieldTerms, psi=_NO_PSI, kappa=_NO_PSI[0]):
    """The workspace fields at points P (m, 3) (m <= a few times _FIELD_CHUNK), in the
    thread's scratch: ``F`` (6, m) the reach columns, ``R`` (3, m) the logarithms of the
    conditioning ratios (NaN where not ``ok``), ``ok`` (m,) bool; psi (3, m) and kappa
    (m,) filled when given.  Valid until the next call in this thread."""
    from ..kinematics._stage_kernels import field_finish, field_prepare

    m = len(P)
    F = _scratch("F", (6, m))
    E = _scratch("E", (11, m))
    R = _scratch("R", (3, m))
    ok = _scratch("ok", (m,), np.bool_)
    field_prepare(P, terms.L, terms.lo, terms.hi, F, ok, E)
    with np.errstate(invalid="ignore", divide="ignore"):
        np.arccos(E[9], out=E[10])
        field_finish(E, ok, terms.lo_psi, terms.hi_psi, terms.kmax, psi.shape[1] == m,
                     psi, kappa, R)
        np.log(R, out=R)
    return F, R, ok


def _combine(margins):
    """Reach and conditioned fields (n,) from :func:`constraint_margins` columns."""
    reach = np.fmin.reduce(margins[:, _REACH], axis=1)  # fmin: NaN strokes where a leg is out
    cond = np.where(reach >= 0, np.fmin(reach, np.fmin.reduce(margins[:, 6:], axis=1)), reach)
    return reach, cond


def field_at(points_k, machine, psi_bounds=None, kappa_max=None):
    """Reach and conditioning fields at points (the pointwise form of :func:`workspace_field`).

    Parameters as :func:`constraint_margins`.

    Returns
    -------
    reach : (n,) float, mm, > 0 inside the reachable workspace
    conditioned : (n,) float, > 0 inside the conditioned workspace
    psi : (n, 3) float, ascending; NaN where unreachable
    kappa : (n,) float; NaN where unreachable
    """
    margins, psi, kappa = constraint_margins(points_k, machine, psi_bounds, kappa_max)
    reach, cond = _combine(margins)
    return reach, cond, psi, kappa


def grid_bounds(machine, spacing: float) -> tuple[np.ndarray, tuple[int, int, int]]:
    """Grid origin and shape covering every reachable point plus two cells."""
    L = machine.L
    stroke = machine.stroke
    # p_i = rho_i - sqrt(radicand_i), sqrt in [0, L]; |p_i| <= L from the other legs' domains
    lo = np.maximum(stroke[0] - L, -L) - 2 * spacing
    hi = np.minimum(stroke[1], L) + 2 * spacing
    shape = tuple(int(n) for n in np.ceil((hi - lo) / spacing).astype(np.int64) + 1)
    return lo, shape


def workspace_field(machine, resolution: float = DEFAULT_RESOLUTION, psi_bounds=None,
                    kappa_max=None) -> WorkspaceField:
    """Sample the workspace fields on a grid of spacing ``resolution`` (mm) covering the reachable range."""
    if not resolution > 0:
        raise ValueError(f"resolution must be > 0 mm, got {resolution}")
    lo_psi, hi_psi = psi_bounds or (machine.limits.psi_min, machine.limits.psi_max)
    kmax = machine.limits.kappa_max if kappa_max is None else kappa_max
    origin, shape = grid_bounds(machine, float(resolution))
    nodes = grid_nodes(origin, float(resolution), shape)
    n = len(nodes)
    reach, cond, kappa = np.empty(n), np.empty(n), np.empty(n)
    psi = np.empty((n, 3))
    for a in range(0, n, _CHUNK):
        b = a + _CHUNK
        reach[a:b], cond[a:b], psi[a:b], kappa[a:b] = field_at(nodes[a:b], machine, (lo_psi, hi_psi), kmax)
    arrays = [reach.reshape(shape), cond.reshape(shape), psi.reshape(*shape, 3), kappa.reshape(shape)]
    for x in (origin, *arrays):
        x.setflags(write=False)
    return WorkspaceField(origin, float(resolution), *arrays, (float(lo_psi), float(hi_psi)), float(kmax))


def envelope(values: np.ndarray, origin, spacing: float):
    """Watertight mesh of ``{values > 0}`` (marching cubes, scikit-image), in the grid's frame, mm.

    The volume is padded with one layer of negative values, so the surface
    closes even where the region touches the grid's border.  Normals point
    outwards (positive volume).  Returns ``trimesh.Trimesh`` (empty when the
    region is empty).
    """
    import trimesh
    from skimage import measure

    values = np.asarray(values, dtype=np.float64)
    if not (values > 0).any():
        return trimesh.Trimesh()
    floor = -max(float(np.abs(values).max()), 1.0)
    padded = np.pad(np.nan_to_num(values, nan=floor), 1, constant_values=floor)
    verts, faces, _, _ = measure.marching_cubes(padded, level=0.0, spacing=(spacing,) * 3,
                                                gradient_direction="ascent")
    verts += np.asarray(origin, dtype=np.float64) - spacing
    mesh = trimesh.Trimesh(verts, faces, process=True)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


@dataclass(frozen=True)
class Envelopes:
    """The workspace meshes (in K, mm) and the field they came from."""

    reachable: object  # trimesh.Trimesh
    conditioned: object  # trimesh.Trimesh
    field: WorkspaceField


def workspace_meshes(machine, resolution: float = DEFAULT_RESOLUTION, psi_bounds=None,
                     kappa_max=None) -> Envelopes:
    """Reachable and conditioned workspace meshes of ``machine``, in K (mm)."""
    f = workspace_field(machine, resolution, psi_bounds, kappa_max)
    return Envelopes(envelope(f.reach, f.origin, f.spacing),
                     envelope(f.conditioned, f.origin, f.spacing), f)


def kinematic_to_machine_matrix(machine) -> np.ndarray:
    """(4, 4) homogeneous transform taking points of K to machine coordinates (mm).

    ``p_machine = R (p_K - origin)`` with R the machine's rotation (rows: machine
    axes in K), the inverse of :meth:`Machine.machine_to_kinematic`.
    """
    R = machine.rotation
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ machine.origin
    return T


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

    Compiled passes: the seven points of each sample (``_margin_kernels.offset_points``),
    their fields (:func:`_fields`) and the distance from them (``margin_combine``),
    :data:`_MARGIN_CHUNK` samples at a time in reused buffers.
    """
    p = np.asarray(points_k, dtype=np.float64).reshape(-1, 3)
    out = np.empty(len(p))
    _margins_into(p, np.arange(len(p)), machine, psi_bounds, kappa_max, step, out)
    return out


#: samples per call of boundary_margin's kernels (7 field points each)
_MARGIN_CHUNK = 1024


def _margins_into(p_k, idx, machine, psi_bounds, kappa_max, step, out):
    """``out[j] = boundary_margin(p_k[idx[j]])`` for idx (k,) int64 into p_k (n, 3)."""
    from ._margin_kernels import margin_combine, offset_points

    terms = _FieldTerms(machine, psi_bounds, kappa_max)
    step = float(step)
    offsets = np.concatenate((np.zeros((1, 3)), step * np.eye(3), -step * np.eye(3)))
    c = _MARGIN_CHUNK
    for a in range(0, len(idx), c):
        sel = np.ascontiguousarray(p_k[idx[a:a + c]], dtype=np.float64)
        k = len(sel)
        P7 = _scratch("P7", (7 * k, 3))
        offset_points(sel, 0, k, offsets, P7)
        F, R, ok = _fields(P7, terms)
        margin_combine(F, R, ok, k, terms.L, step, out[a:a + k], _scratch("W", (7, 9)))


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
    todo = np.flatnonzero(est > 0)
    if not todo.size:
        return out
    # every candidate's rays at once (each ray's bisection is its own: the same radii as
    # one candidate at a time)
    terms = _FieldTerms(machine, psi_bounds, kappa_max)
    q = p[todo]
    hi = np.repeat((2.0 * est[todo] + 10.0)[:, None], len(dirs), axis=1)  # (c, rays) mm
    lo = np.zeros(hi.shape)
    for _ in range(4):  # make sure every ray's upper end is outside
        inside = _inside(q, hi, dirs, terms)
        if not inside.any():
            break
        hi = np.where(inside, 2.0 * hi, hi)
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        inside = _inside(q, mid, dirs, terms)
        lo, hi = np.where(inside, mid, lo), np.where(inside, hi, mid)
    out[todo] = hi.min(axis=1)
    return out


def _inside(q, radius, dirs, terms) -> np.ndarray:
    """(c, r) bool: ``q[c] + radius[c, r] dirs[r]`` lies inside the conditioned workspace
    (its field, ``_combine(constraint_margins(...))[1]``, is > 0)."""
    from ._margin_kernels import conditioned_inside

    pts = (q[:, None, :] + radius[:, :, None] * dirs[None, :, :]).reshape(-1, 3)
    F, R, ok = _fields(pts, terms)
    out = np.empty(len(pts), dtype=bool)
    conditioned_inside(F, R, ok, terms.L, out)
    return out.reshape(radius.shape)


@dataclass(frozen=True)
class Margin:
    """A program's smallest margin to the conditioned workspace's edge.

    Attributes
    ----------
    value : float, mm, positive inside (negative: the program leaves the
        conditioned workspace, which the conditioning check reports too)
    sample : int, index of the worst sample (into ``PathSamples``)
    segment : int, its toolpath segment
    line, column : int, its source position (1-based)
    file : str, the program's path
    margins : (n,) float64, mm, the margin of every sample measured (NaN where
        the path's length bounds it well above the worst: see :func:`program_margin`);
        None from the WS001 check, which needs only the worst
    """

    value: float
    sample: int
    segment: int
    line: int
    column: int
    file: str
    margins: np.ndarray

    def message(self) -> str:
        where = "inside" if self.value >= 0 else "outside"
        return (f"smallest margin to the conditioned workspace edge: {abs(self.value):.2f} mm "
                f"{where} (sample {self.sample}, line {self.line})")


#: path length (mm) between the samples measured first by :func:`_pruned_margins`
PRUNE_STEP = 2.0
#: how much faster than the path the first-order margin is allowed to change there
#: (the true distance to the edge changes at most as fast: 1 mm per mm)
PRUNE_SLOPE = 1.5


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
    idx, vals = _measured(p_k, s, machine)
    out = np.full(len(p_k), np.nan)
    out[idx] = vals
    return out


def _measured(p_k, s, machine):
    """:func:`_pruned_margins` as the samples measured, ascending (k,) int64, and their
    first-order margins (k,) mm, without the (n,) array."""
    from ._margin_kernels import prune_keep

    n = len(p_k)
    if n <= 2:
        idx = np.arange(n)
        return idx, boundary_margin(p_k, machine)
    s = np.ascontiguousarray(s, dtype=np.float64)
    keep = _scratch("keep", (n,), np.int64)
    keep = np.array(keep[:prune_keep(s, float(PRUNE_STEP), keep)])
    mk = np.empty(len(keep))
    _margins_into(p_k, keep, machine, None, None, 1e-3, mk)
    vals_keep = mk.copy()
    mk[~np.isfinite(mk)] = -np.inf  # unknown: measure around it
    low = np.min(mk)
    window = _window(low) if np.isfinite(low) else np.inf
    a, b = keep[:-1], keep[1:]
    lower = 0.5 * (mk[:-1] + mk[1:] - PRUNE_SLOPE * (s[b] - s[a]))
    todo = (b - a > 1) & ~(lower > window)
    if not todo.any():
        return keep, vals_keep
    lo, counts = a[todo] + 1, b[todo] - a[todo] - 1  # the samples strictly between
    offset = np.repeat(lo - np.concatenate(([0], np.cumsum(counts)[:-1])), counts)
    more = offset + np.arange(int(counts.sum()))
    vals_more = np.empty(len(more))
    _margins_into(p_k, more, machine, None, None, 1e-3, vals_more)
    idx = np.concatenate((keep, more))
    order = np.argsort(idx, kind="stable")
    return idx[order], np.concatenate((vals_keep, vals_more))[order]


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
    return _program_margin(result, beat, True)


def _program_margin(result, beat, with_margins: bool) -> Margin | None:
    """:func:`program_margin`; without ``with_margins`` its ``margins`` is None (the check
    needs only the worst: no (n,) array)."""
    p_k = np.asarray(result.joints.p_k, dtype=np.float64)
    n = len(p_k)
    if not n:
        return None
    machine = result.machine
    idx, vals = _measured(p_k, np.asarray(result.samples.s, dtype=np.float64), machine)
    finite = np.where(np.isfinite(vals), vals, np.inf)
    j = int(np.argmin(finite))
    if not np.isfinite(finite[j]):
        # no margin is a number (nothing measurable): as over all n samples, every
        # sample is a candidate and np.argmin's first is sample 0
        idx, vals = np.arange(n), _pruned_margins(p_k, result.samples.s, machine)
        finite = np.where(np.isfinite(vals), vals, np.inf)
        j = 0
    # the first of the smallest over all n samples (unmeasured ones count as inf)
    worst, value, best = int(idx[j]), float(vals[j]), float(finite[j])
    could_win = beat is None or best <= _window(beat)
    exact = cand = None
    if best > 0 and could_win:
        # the first-order margins are ~exact when small but can be ~10 % off at 40 mm:
        # cast rays from the candidates that could be the worst, and take the best of those
        cj = np.nonzero(finite <= _window(best))[0]
        cand = idx[cj]
        _, first = np.unique(np.round(p_k[cand], 1), axis=0, return_index=True)
        order = np.sort(first)
        cand, cv = cand[order], finite[cj][order]
        pick = np.argsort(cv, kind="stable")[:_CANDIDATES]
        cand, cv = cand[pick], cv[pick]
        exact = refine_margin(p_k[cand], machine, estimate=cv)
        k = int(np.argmin(exact))
        worst, value = int(cand[k]), float(exact[k])
    margins = None
    if with_margins:
        margins = np.full(n, np.nan)
        margins[idx] = vals
        if cand is not None:
            margins[cand] = exact
        margins.setflags(write=False)
    seg = int(result.samples.segment[worst])
    tp = result.toolpath
    return Margin(value, worst, seg, int(tp.line[seg]), int(tp.column[seg]),
                  tp.source.path, margins)
