"""Interference of the moving bodies with a fixture or stock mesh, along the whole program.

Bodies (sizes from the machine file's ``[body]`` section), per sample, in K:

* **bars**: leg i's parallelogram has two bars, from ``rho_i e_i ± (d/2) u_i``
  on the carriage to ``p ± (d/2) u_i`` on the platform; each is a capsule of
  radius ``bar_radius`` (names ``bar 1a``, ``bar 1b``, ... ``bar 3b``);
* **carriages**: boxes centred on ``rho_i e_i`` with edges ``carriage_size``
  along ``e_i``, ``u_i`` and ``e_i x u_i`` (``carriage 1..3``);
* **tool**: a ball-end capsule of radius ``tool_radius`` hanging from the
  platform point ``p`` down to the tool tip ``p - tool_length t`` (``t`` the
  machine file's ``tool_direction``), its lowest point at the tip (``tool``).

The bodies follow the kinematic model, whose legs meet at the controlled
point: that is the platform, so a real tool sits ``tool_length`` below it, and
programs are expected to apply that tool length offset (G43), as they must for
the cut to land where programmed.  (Without an offset the legs would meet at
the tool tip and the lower bars would hang below it.)

Each body's **clearance** to the mesh is the smallest signed distance of its
points to the mesh surface (mm; negative = penetration, its magnitude the
penetration depth), evaluated on the fixture's :class:`~.sdf.DistanceGrid`:

1. broad phase: bounding spheres (of each carriage, of each piece of
   ``_PIECE`` sampling steps of a capsule); the distance is 1-Lipschitz, so
   ``d(centre) - radius > 0`` proves the body (piece) clear;
2. narrow phase, for the rest: capsule axes sampled every ``spacing`` (the
   clearance is ``min d(axis point) - r``), box surfaces sampled on a grid of
   step ``spacing``.

Accuracy: that of the distance grid (about a quarter spacing at sharp edges,
exact on flat faces) plus the sampling (at most half a step on a box face;
far less for capsules).  The samples themselves are the path's (densify's
``max_step``): contacts lasting less than a sample step may be missed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..diagnostics import Diagnostic, make
from .sdf import DistanceGrid

__all__ = ["BODY_NAMES", "DEFAULT_SPACING", "MAX_NODES", "BodyPoses", "body_poses", "grid_spacing",
           "fixture_distance",
           "clearance", "contacts", "interference"]

#: Bodies in column order of :func:`clearance`.
BODY_NAMES = ("bar 1a", "bar 1b", "bar 2a", "bar 2b", "bar 3a", "bar 3b",
              "carriage 1", "carriage 2", "carriage 3", "tool")
_BARS = slice(0, 6)
_CARRIAGES = slice(6, 9)
_TOOL = 9

#: Default spacing (mm) of the fixture's distance grid and of the body samples:
#: 2 mm keeps depths exact on flat faces and within ~0.5 mm at sharp edges,
#: and a 100 mm fixture's grid builds in about a second.
DEFAULT_SPACING = 2.0

#: Points evaluated per distance-grid query (memory).
_CHUNK_POINTS = 1_000_000


@dataclass(frozen=True)
class BodyPoses:
    """Where every body is at every sample (``n`` samples), in K, mm.

    Attributes
    ----------
    capsule_a, capsule_b : (n, 7, 3) float64, axis ends of the 6 bars then the tool
    capsule_r : (7,) float64, radii
    box_center : (n, 3, 3) float64, carriage centres
    box_axes : (3, 3, 3) float64, box ``i``'s unit edge directions as rows
    box_half : (3, 3) float64, half edge lengths along those rows
    """

    capsule_a: np.ndarray
    capsule_b: np.ndarray
    capsule_r: np.ndarray
    box_center: np.ndarray
    box_axes: np.ndarray
    box_half: np.ndarray

    def __len__(self) -> int:
        return len(self.capsule_a)


def body_poses(p_k, rho, machine) -> BodyPoses:
    """Body geometry at every sample.

    Parameters
    ----------
    p_k : (n, 3) float, mm, platform reference point (controlled point) in K
    rho : (n, 3) float, mm, actuator coordinates (from the kinematics stage)
    machine : Machine
    """
    p = np.asarray(p_k, dtype=np.float64).reshape(-1, 3)
    rho = np.asarray(rho, dtype=np.float64).reshape(-1, 3)
    if p.shape != rho.shape:
        raise ValueError(f"p_k and rho must have the same shape, got {p.shape} and {rho.shape}")
    n = len(p)
    e = np.eye(3)
    u = machine.revolute_axes
    half_d = 0.5 * machine.geometry.parallelogram_spacing
    body = machine.body
    carriage = rho[:, :, None] * e[None, :, :]  # (n, 3 legs, 3)
    a = np.empty((n, 7, 3))
    b = np.empty((n, 7, 3))
    for leg in range(3):
        for side, sign in enumerate((1.0, -1.0)):
            k = 2 * leg + side
            a[:, k] = carriage[:, leg] + sign * half_d * u[leg]
            b[:, k] = p + sign * half_d * u[leg]
    # the tool's direction in K: rows of the rotation are the machine axes in K
    t = np.asarray(machine.frame.tool_direction, dtype=np.float64) @ machine.rotation
    r_tool = body.tool_radius
    a[:, 6] = p - (body.tool_length - min(r_tool, body.tool_length)) * t  # centre of the ball end
    b[:, 6] = p
    radii = np.array([body.bar_radius] * 6 + [r_tool])
    axes = np.stack([np.stack((e[i], u[i], np.cross(e[i], u[i]))) for i in range(3)])
    half = np.tile(0.5 * np.asarray(body.carriage_size, dtype=np.float64), (3, 1))
    return BodyPoses(a, b, radii, carriage, axes, half)


#: Largest number of distance-grid nodes for a fixture (memory ~100 bytes a node
#: while building): a larger fixture gets a coarser grid (see :func:`grid_spacing`).
MAX_NODES = 4_000_000


def grid_spacing(fixture, machine, spacing: float = DEFAULT_SPACING) -> float:
    """The spacing actually used for ``fixture``: ``spacing``, or coarser to stay within :data:`MAX_NODES`."""
    body = machine.body
    h = float(spacing)
    while True:
        pad = max(body.bar_radius, body.tool_radius) + 3.0 * h
        size = np.ptp(fixture.triangles.reshape(-1, 3), axis=0) + 2 * pad + 6 * h
        if np.prod(size / h + 1) <= MAX_NODES:
            return h
        h *= 1.25


def fixture_distance(fixture, machine, spacing: float = DEFAULT_SPACING) -> DistanceGrid:
    """The fixture's signed distance grid in K, padded enough for every capsule radius.

    The spacing is ``spacing`` or coarser for a large fixture (:func:`grid_spacing`);
    distances are exact (to the triangles) up to the largest capsule radius
    plus three spacings from the surface.  A fixture that is not watertight
    is a thin shell: the unsigned distance to its triangles.
    """
    h = grid_spacing(fixture, machine, spacing)
    body = machine.body
    radius = max(body.bar_radius, body.tool_radius)
    pad = radius + 3.0 * h
    # capsule axes touch the surface at their radius: the exact band must reach that far
    # an open mesh has no inside: it is read as a thin shell (unsigned distance)
    return DistanceGrid.from_triangles(fixture.in_kinematic_frame(machine), h, pad, band=radius + 3.0 * h,
                                       signed=fixture.watertight)


def _min_distance(grid: DistanceGrid, base: np.ndarray, local) -> np.ndarray:
    """Smallest distance over body points, per body instance, chunked for memory.

    ``base`` (k, 3) positions; ``local(lo, hi)`` returns the (hi - lo, m, 3)
    points of instances lo..hi.  Returns (k,) mm.
    """
    k = len(base)
    out = np.empty(k)
    m = local(0, 1).shape[1]
    step = max(1, _CHUNK_POINTS // max(m, 1))
    for lo in range(0, k, step):
        hi = min(k, lo + step)
        out[lo:hi] = grid(local(lo, hi)).min(axis=1)
    return out


def _box_surface(half: np.ndarray, step: float) -> np.ndarray:
    """Points on a box surface (local frame, centred), no farther than ``step`` apart: (m, 3)."""
    axes = [np.linspace(-h, h, max(2, int(np.ceil(2 * h / step)) + 1)) for h in half]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    on = np.any(np.isclose(np.abs(g), half), axis=1)
    return g[on]


def clearance(poses: BodyPoses, grid: DistanceGrid, bodies=None, spacing: float | None = None,
              within: float = 0.0) -> np.ndarray:
    """Clearance of every body to the mesh at every sample.

    Parameters
    ----------
    poses : BodyPoses (n samples)
    grid : DistanceGrid of the mesh, in K
    bodies : iterable of int, columns of :data:`BODY_NAMES` to evaluate (default all)
    spacing : float, mm, body sampling step (default the grid's spacing)
    within : float, mm, bodies whose broad-phase lower bound exceeds this are
        not sampled (``inf`` samples every body: exact clearances everywhere)

    Returns
    -------
    (n, 10) float64, mm: clearance (negative = penetration depth); ``inf`` for
    bodies not evaluated.  Bodies the broad phase clears hold a lower bound of
    their clearance (above ``within``).
    """
    n = len(poses)
    step = float(spacing or grid.spacing)
    bodies = range(len(BODY_NAMES)) if bodies is None else list(bodies)
    out = np.full((n, len(BODY_NAMES)), np.inf)
    margin = within + grid.spacing  # slack for the grid's own error in the broad phase
    for j in bodies:
        if j < 6 or j == _TOOL:
            c = j if j < 6 else 6
            out[:, j] = _capsule_clearance(grid, poses.capsule_a[:, c], poses.capsule_b[:, c],
                                           float(poses.capsule_r[c]), step, margin)
        else:
            i = j - 6
            centre = poses.box_center[:, i]
            half = poses.box_half[i]
            bound = grid(centre) - float(np.linalg.norm(half))
            out[:, j] = bound
            near = np.nonzero(bound <= margin)[0]
            if len(near):
                local = _box_surface(half, step) @ poses.box_axes[i]  # (m, 3) in K
                cn = centre[near]
                out[near, j] = _min_distance(grid, cn, lambda lo, hi: cn[lo:hi, None, :] + local[None, :, :])
    return out


#: Capsules are tested piece by piece, pieces this many sampling steps long: a far
#: piece costs one query (its bounding sphere), a near one ``_PIECE + 1``.
_PIECE = 8


def _capsule_clearance(grid, a, b, r, step, margin):
    """Clearance (n,) of capsules a -> b (n, 3) of radius r: broad phase per piece, then sampled."""
    n = len(a)
    whole = grid(0.5 * (a + b)) - 0.5 * np.linalg.norm(b - a, axis=1) - r
    todo = np.nonzero(whole <= margin)[0]  # the whole capsule's sphere first, then its pieces
    if len(todo) < n:
        out = whole.copy()
        if len(todo):
            out[todo] = _capsule_clearance(grid, a[todo], b[todo], r, step, margin)
        return out
    length = float(np.max(np.linalg.norm(b - a, axis=1))) if n else 0.0
    k = max(1, int(np.ceil(length / (_PIECE * step))))
    f = np.arange(k + 1) / k
    ends = a[:, None, :] + f[None, :, None] * (b - a)[:, None, :]  # (n, k + 1, 3)
    mid = 0.5 * (ends[:, 1:] + ends[:, :-1])
    half = 0.5 * np.linalg.norm(ends[:, 1:] - ends[:, :-1], axis=2)
    clear = grid(mid) - half - r  # (n, k) lower bounds
    si, pi = np.nonzero(clear <= margin)
    if len(si):
        pa, pb = ends[si, pi], ends[si, pi + 1]
        m = int(np.ceil(length / k / step)) + 1
        t = np.linspace(0.0, 1.0, max(2, m))
        d = pb - pa
        clear[si, pi] = _min_distance(grid, pa, lambda lo, hi: pa[lo:hi, None, :] + t[None, :, None] * d[lo:hi, None, :]) - r
    return clear.min(axis=1)


@dataclass(frozen=True)
class Contact:
    """One run of consecutive samples where some body penetrates the mesh."""

    first: int
    last: int
    worst: int
    depth: float  # mm, largest penetration over the run
    bodies: tuple[str, ...]


def contacts(clear: np.ndarray, tolerance: float = 0.0) -> list[Contact]:
    """Runs of samples whose smallest clearance is below ``-tolerance`` (mm), in program order."""
    worst_body = np.min(clear, axis=1)
    hit = worst_body < -tolerance
    if not hit.any():
        return []
    edges = np.diff(np.concatenate(([0], hit.astype(np.int8), [0])))
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0] - 1
    out = []
    for s, e in zip(starts, ends):  # one iteration per contact run, not per sample
        w = s + int(np.argmin(worst_body[s:e + 1]))
        touching = np.any(clear[s:e + 1] < -tolerance, axis=0)
        out.append(Contact(int(s), int(e), int(w), float(-worst_body[w]),
                           tuple(BODY_NAMES[j] for j in np.nonzero(touching)[0])))
    return out


def interference(toolpath, samples, joints, machine, fixture, *,
                 spacing: float = DEFAULT_SPACING, tolerance: float = 0.0) -> list[Diagnostic]:
    """Check every body against a fixture (or stock) along the whole program.

    Parameters
    ----------
    toolpath, samples, joints : the pipeline's stages (``Toolpath``,
        ``PathSamples``, ``JointSamples``)
    machine : Machine
    fixture : Fixture (its ``role`` ``"stock"`` leaves the tool out)
    spacing : float, mm, distance grid and body sampling step
    tolerance : float, mm, penetration depth below which a contact is ignored

    Returns
    -------
    list of Diagnostic, one ``CL001`` per run of consecutive samples in contact,
    at the source line of the run's first sample, with the run's largest
    penetration depth as ``value`` (limit 0 mm).  Unreachable samples are
    skipped (the reach check reports them).
    """
    n = len(joints)
    if n == 0:
        return []
    ok = np.asarray(joints.reachable, dtype=bool)
    idx = np.nonzero(ok)[0]
    grid = fixture_distance(fixture, machine, spacing)
    spacing = grid.spacing
    bodies = [j for j in range(len(BODY_NAMES)) if not (fixture.role == "stock" and j == _TOOL)]
    clear = np.full((n, len(BODY_NAMES)), np.inf)
    if len(idx):
        poses = body_poses(joints.p_k[idx], joints.rho[idx], machine)
        clear[idx] = clearance(poses, grid, bodies, spacing)
    out = []
    what = "stock" if fixture.role == "stock" else "fixture"
    for c in contacts(clear, tolerance):
        seg_first = int(samples.segment[c.first])
        seg_worst = int(samples.segment[c.worst])
        line, col = int(toolpath.line[seg_first]), int(toolpath.column[seg_first])
        worst_line = int(toolpath.line[seg_worst])
        names = ", ".join(c.bodies)
        out.append(make(
            "CL001",
            f"{names} {'touches' if len(c.bodies) == 1 else 'touch'} the {what} {fixture.name}: "
            f"penetration {c.depth:.2f} mm (deepest at line {worst_line})",
            file=toolpath.source.path, line=line, column=col,
            first_sample=c.first, worst_sample=c.worst, last_sample=c.last,
            value=c.depth, limit=0.0, unit="mm"))
    return out
