"""Replay: read a joint-space program back and measure it against the programmed path.

The joint-space program (:mod:`orthopost.outputs.program`) is verified, not
trusted.  :func:`replay` takes the program's moves alone -- parsed from its
text by :func:`parse_joint_program`, or read by any other RS-274 reader (the
tests use LinuxCNC's ``rs274`` trace) -- and

1. interpolates every move **linearly in joint space** over its own block
   time (G1: ``60 / F`` seconds in G93; G4: ``P`` seconds; G0: the fastest
   the controller may go, ``max_i |d rho_i| / v_i,max``);
2. maps points of every move through direct kinematics and measures their
   distance to the programmed Cartesian path -- the analytic lines and arcs of
   the :class:`~orthopost.gcode.toolpath.Toolpath`, not the kept points: every
   block's ends and a screening grid, with an estimate of the largest distance
   between the grid's points (its second differences), and the dense count of
   points where that estimate nears the tolerance (:func:`replay`, ``screen``);
3. differentiates rho(t) (each block's slope ``d rho / duration``) and
   compares it with every actuator velocity limit.

Array forms
-----------
A :class:`Moves` is structure-of-arrays over ``b`` blocks: ``kind`` (b,) int8
(:data:`RAPID`, :data:`FEED`, :data:`DWELL`), ``rho`` (b, 3) float64 mm, the
actuator coordinates at the block's end (the program's words plus the
encoder offsets), ``duration`` (b,) float64 s (NaN for rapids).

Path geometry is handled in the kinematic frame K (distances are the same as
in the machine frame: the work-frame transform is rigid).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from .. import tolerances
from ..densify import arc_spread, spiral_arc_points
from ..diagnostics import Diagnostic, make
from ..gcode.toolpath import SegmentKind

__all__ = [
    "DWELL",
    "FEED",
    "RAPID",
    "Moves",
    "PathGeometry",
    "ReplayPath",
    "ReplayReport",
    "chord_distance",
    "merge_reports",
    "parse_joint_program",
    "path_distance",
    "path_geometry",
    "path_points",
    "replay",
    "replay_path",
]

RAPID, FEED, DWELL = 0, 1, 2


@dataclass(frozen=True)
class Moves:
    """Blocks of a joint-space program (``b`` blocks, in program order).

    Attributes
    ----------
    kind : (b,) int8, RAPID / FEED / DWELL
    rho : (b, 3) float64, mm, actuator coordinates at the block's end
        (unchanged for dwells)
    duration : (b,) float64, s; NaN for rapids (the controller's choice)
    line : (b,) int32, 1-based line of the block in the program text (0 if unknown)
    """

    kind: np.ndarray
    rho: np.ndarray
    duration: np.ndarray
    line: np.ndarray

    def __len__(self) -> int:
        return len(self.kind)

    @classmethod
    def from_lists(cls, kind, rho, duration, line=None) -> Moves:
        kind = np.asarray(kind, dtype=np.int8).reshape(-1)
        b = len(kind)
        rho = np.asarray(rho, dtype=np.float64).reshape(b, 3)
        duration = np.asarray(duration, dtype=np.float64).reshape(b)
        line = np.zeros(b, np.int32) if line is None else np.asarray(line, np.int32).reshape(b)
        return cls(kind, rho, duration, line)


# -- path geometry ------------------------------------------------------------------------
@dataclass(frozen=True)
class PathGeometry:
    """Toolpath segments in the kinematic frame K (``m`` segments).

    Attributes
    ----------
    kind : (m,) int8, SegmentKind
    start, end, center : (m, 3) float64, mm, in K
    normal : (m, 3) float64, unit, in K (arcs)
    radial0 : (m, 3) float64, mm, ``start - center`` (arcs)
    binormal0 : (m, 3) float64, mm, ``normal x radial0`` (arcs)
    sweep : (m,) float64, rad, signed (arcs)
    rise : (m,) float64, mm, helix rise ``(end - start) . normal`` (arcs)
    spread : (m,) float64, relative change of the radius from start to end (arcs):
        ``|end - center|_plane / |start - center| - 1``
    line_pack : (m, 7) float64, start, end - start, 1 / |end - start|² (gathered at once)
    arc_pack : (m, 15) float64, center, radial0, binormal0, normal, sweep, rise, spread
    line_soa, arc_soa : (7, m), (15, m) float64, the same packs component-first, or None
        (not made: kept for callers of the component-first form)
    """

    kind: np.ndarray
    start: np.ndarray
    end: np.ndarray
    center: np.ndarray
    normal: np.ndarray
    radial0: np.ndarray
    binormal0: np.ndarray
    sweep: np.ndarray
    rise: np.ndarray
    spread: np.ndarray
    line_pack: np.ndarray
    arc_pack: np.ndarray
    line_soa: np.ndarray = None
    arc_soa: np.ndarray = None


def _spread(start, end, center, normal, kind):
    """Relative radius change of arcs (0 elsewhere): see :func:`path_points`.  Computed
    on the arcs' rows alone (row by row the same values)."""
    out = np.zeros(len(kind))
    arc = np.flatnonzero(kind == SegmentKind.ARC)
    if len(arc):
        out[arc] = arc_spread(start[arc], end[arc], center[arc], normal[arc])
    return out


def _to_k(v, rot):
    """``v @ rot`` for (m, 3) ``v``, the same bits.  With the identity (the default
    frame) ``v`` itself (not a copy; the callers only read it or add the origin):
    each product is one product by 1 plus products with 0, the same value but for
    the sign of a zero (which adding the origin, (-26.75, -26.75, -26.75) by default,
    makes the same too) -- numpy's matmul on a tall, 3-wide operand calls the BLAS,
    whose threads cost more than the product on a busy machine."""
    v = np.asarray(v, np.float64)
    if np.array_equal(rot, np.eye(3)):
        return v  # (v * 1 + 0 + 0: v, but for the sign of a zero, lost at + origin)
    return v @ rot


def path_geometry(toolpath, machine) -> PathGeometry:
    """The toolpath's segments mapped into K (``p_K = p @ rotation + origin``).

    The point selection and the replay of a program (or of one chunk) use the same
    geometry; :class:`~orthopost.outputs.program.JointProgramWriter` makes it once per
    chunk and hands it to both (``geometry=``).
    """
    rot = np.asarray(machine.rotation, np.float64)
    origin = np.asarray(machine.origin, np.float64)
    start = _to_k(toolpath.start, rot) + origin  # machine.machine_to_kinematic, bit for bit
    end = _to_k(toolpath.end, rot) + origin
    center = _to_k(toolpath.center, rot) + origin
    normal = _to_k(toolpath.normal, rot)
    radial0 = start - center
    # in the machine frame, then mapped: right-handed there even if the work-frame
    # rotation were a reflection
    binormal0 = _to_k(np.cross(np.asarray(toolpath.normal, np.float64),
                               np.asarray(toolpath.start - toolpath.center, np.float64)), rot)
    kind = np.asarray(toolpath.kind)
    sweep = np.asarray(toolpath.sweep, dtype=np.float64)
    delta = end - start
    rise = np.einsum("ij,ij->i", delta, normal)
    spread = _spread(start, end, center, normal, kind)
    dd = np.einsum("ij,ij->i", delta, delta)
    m = len(kind)
    line_pack = np.empty((m, 7))  # (filled in place: no stacked temporaries)
    line_pack[:, 0:3] = start
    line_pack[:, 3:6] = delta
    line_pack[:, 6] = 0.0  # 1 / |d|² (0 for a point)
    np.divide(1.0, dd, out=line_pack[:, 6], where=dd > 0)
    arc_pack = np.empty((m, 15))
    for j, a in enumerate((center, radial0, binormal0, normal)):
        arc_pack[:, 3 * j:3 * j + 3] = a
    arc_pack[:, 12] = sweep
    arc_pack[:, 13] = rise
    arc_pack[:, 14] = spread
    return PathGeometry(
        kind=kind, start=start, end=end, center=center, normal=normal, radial0=radial0,
        binormal0=binormal0, sweep=sweep, rise=rise, spread=spread,
        line_pack=line_pack, arc_pack=arc_pack)


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def path_distance(geom: PathGeometry, seg: np.ndarray, q: np.ndarray,
                  u_hint: np.ndarray | None = None) -> np.ndarray:
    """Distance of points ``q`` to their segments' analytic geometry.

    Parameters
    ----------
    geom : PathGeometry
    seg : (k,) int, segment of each point
    q : (k, 3) float, mm, points in K
    u_hint : (k,) float, optional
        Approximate segment parameter of each point (arcs with full turns or a
        helical rise need it to pick the right turn; 0.5 when not given).

    Returns
    -------
    (k,) float, mm.  Lines: distance to the finite segment (exact).  Planar
    arcs: distance to the arc, exact inside its angular range and to the
    nearer end beyond it.  Helical arcs (and arcs whose end radius differs a
    little from the start radius, see :func:`path_points`): distance to the
    path point at the same angle -- an upper bound of the true distance
    (conservative).
    """
    seg = np.asarray(seg, dtype=np.intp)
    q = np.asarray(q, dtype=np.float64)
    arc = geom.kind[seg] == SegmentKind.ARC
    if not arc.any():
        return _line_distance(geom, seg, q)
    out = np.empty(len(seg))
    li = np.flatnonzero(~arc)
    if len(li):
        out[li] = _line_distance(geom, seg[li], q[li])
    ai = np.flatnonzero(arc)
    hint = None if u_hint is None else np.asarray(u_hint, dtype=np.float64)[ai]
    out[ai] = _arc_distance(geom, seg[ai], q[ai], hint)
    return out


def _line_distance(geom, seg, q):
    g = geom.line_pack[seg]
    r = q - g[:, 0:3]
    d = g[:, 3:6]
    w = np.clip(_dot(r, d) * g[:, 6], 0.0, 1.0)
    e = r - w[:, None] * d
    return np.sqrt(_dot(e, e))


def _arc_distance(geom, seg, q, hint):
    g = geom.arc_pack[seg]
    v0, w0, nrm = g[:, 3:6], g[:, 6:9], g[:, 9:12]
    sweep, rise, spread = g[:, 12], g[:, 13], g[:, 14]
    r = q - g[:, 0:3]
    raw = np.arctan2(_dot(r, w0), _dot(r, v0))  # angle from radial0, counter-clockwise
    mid = (0.5 if hint is None else hint) * sweep
    theta = mid + (raw - mid + np.pi) % (2.0 * np.pi) - np.pi
    theta = np.clip(theta, np.minimum(sweep, 0.0), np.maximum(sweep, 0.0))
    frac = np.divide(theta, sweep, out=np.zeros_like(theta), where=sweep != 0)
    grow = 1.0 + frac * spread
    c, sn = (np.cos(theta) * grow)[:, None], (np.sin(theta) * grow)[:, None]
    e = r - v0 * c - w0 * sn - (frac * rise)[:, None] * nrm
    return np.sqrt(_dot(e, e))


def chord_distance(geom: PathGeometry, L: float, R: np.ndarray, a, b, lam, seg=None,
                   hint=None, *, cand_seg=None, cand_u=None) -> np.ndarray:
    """Distance from the path of points on joint-space chords, mapped by direct kinematics.

    Point ``k`` is ``rho = R[:, a_k] + lam_k (R[:, b_k] - R[:, a_k])``; its
    tool point (direct kinematics) is compared with segment ``seg_k`` as
    :func:`path_distance` does.  A compiled loop over the points
    (``_program_kernels.point_distance``; the numpy formulation it replaced is the tests'
    reference, tests/outputs/test_program_kernels.py).

    Parameters
    ----------
    geom : PathGeometry
    L : float, mm, leg length
    R : (3, c) float64, mm, joint coordinates, component-first
    a, b : (k,) int, columns of ``R`` at the chord's ends
    lam : (k,) float, chord parameters
    seg : (k,) int, segment of each point
    hint : (k,) float, optional, approximate segment parameter (arcs)
    cand_seg, cand_u : (c,) int and float, optional
        Instead of ``seg`` and ``hint``: the segment and parameter of each
        column of ``R`` (the segment of the step ending there); the point is
        then compared with ``cand_seg[b]``, its hint interpolated between the
        chord ends' parameters (``a``'s taken as 0 when ``a`` is on an earlier
        segment).

    Returns
    -------
    (k,) float64, mm; ``inf`` where direct kinematics has no working-mode pose.
    """
    from . import _program_kernels as K

    a = np.asarray(a, np.int64)
    b = np.asarray(b, np.int64)
    lam = np.asarray(lam, np.float64)
    R = np.ascontiguousarray(R, np.float64)
    if cand_seg is not None:
        return K.candidate_distances(geom.kind, geom.line_pack, geom.arc_pack, float(L), R, a,
                                     b, lam, np.asarray(cand_seg, np.int64),
                                     np.asarray(cand_u, np.float64))
    has = hint is not None
    return K.chord_distances(geom.kind, geom.line_pack, geom.arc_pack, float(L), R, a, b, lam,
                             np.asarray(seg, np.int64),
                             np.asarray(hint, np.float64) if has else lam, has)


def path_points(toolpath, machine, seg, u, *, length=None, derivatives=True):
    """Analytic points of segments at parameters ``u``, with their path derivatives.

    Arcs follow the toolpath's formula (``orthopost.gcode.toolpath``) with one
    refinement: their radius changes linearly in ``u`` from the start radius
    to the end radius, so ``p(1)`` is the programmed end point (the next
    segment's start) even when the two radii differ within the interpreter's
    tolerance (G-code coordinates are rounded; the difference is ~1 µm).

    Parameters
    ----------
    seg : (k,) int, segment indices (lines, rapids or arcs)
    u : (k,) float, parameters in [0, 1] (proportional to path length)
    length : (m,) float, mm, optional, ``toolpath.length`` when the caller has it
        (it is computed on every access)
    derivatives : bool, False: the points alone (``tangent`` and ``curvature`` None;
        the same points)

    Returns
    -------
    p : (k, 3) float, mm, in K
    tangent : (k, 3) float, unit dp/ds, in K
    curvature : (k, 3) float, 1/mm, d²p/ds², in K
    """
    seg = np.asarray(seg, dtype=np.intp)
    u = np.asarray(u, dtype=np.float64)
    k = len(seg)
    p = np.empty((k, 3))
    if derivatives:
        tangent = np.empty((k, 3))
        curvature = np.zeros((k, 3))
        length = (toolpath.length if length is None else length)[seg]
        inv_len = 1.0 / np.where(length > 0, length, 1.0)
    arc = toolpath.kind[seg] == SegmentKind.ARC
    li, ai = np.flatnonzero(~arc), np.flatnonzero(arc)
    if len(li):
        s = seg[li]
        st = toolpath.start[s]
        d = toolpath.end[s] - st
        p[li] = st + u[li, None] * d
        if derivatives:
            tangent[li] = d * inv_len[li, None]
    if len(ai):
        s = seg[ai]
        # radius from |start - center| to |end - center| linearly in u, so that the arc
        # ends on its programmed end point (the radii differ within the interpreter's
        # tolerance): the same curve densify samples
        pa, dp, d2p = spiral_arc_points(toolpath.start[s], toolpath.end[s], toolpath.center[s],
                                        toolpath.normal[s], toolpath.sweep[s], u[ai])
        p[ai] = pa
        if derivatives:
            tangent[ai] = dp * inv_len[ai, None]
            curvature[ai] = d2p * (inv_len[ai] ** 2)[:, None]
    rot, origin = machine.rotation, machine.origin
    if not derivatives:  # (the identity: p + origin, as _to_k says)
        return (p if np.array_equal(rot, np.eye(3)) else _rotate(p, rot)) + origin, None, None
    return _rotate(p, rot) + origin, _rotate(tangent, rot), _rotate(curvature, rot)


def _rotate(v, rot):
    """``v @ rot`` for (k, 3) ``v`` and a 3x3 ``rot``, as three fused multiply-adds
    (numpy's matmul is slow on tall, 3-wide operands)."""
    return v[:, 0:1] * rot[0] + v[:, 1:2] * rot[1] + v[:, 2:3] * rot[2]


# -- reading the program back -----------------------------------------------------------
_WORD = re.compile(r"([A-Za-z])\s*([-+]?(?:\d+\.?\d*|\.\d+))")
_COMMENT = re.compile(r"\([^)]*\)|;.*$")
_NUM = r"([-+]?(?:\d+\.?\d*|\.\d+))"
#: the line orthopost writes for almost every block, ``[N..] G1 <a>.. <b>.. <c>.. F..``:
#: read by one match instead of the general word loop (same result, ~6x faster)
_PLAIN_G1 = re.compile(rf"(?:[Nn]\d+ )?G1 ([A-Z]){_NUM} ([A-Z]){_NUM} ([A-Z]){_NUM} F{_NUM}")


def parse_joint_program(text: str | bytes, letters=("X", "Y", "Z"), offsets=(0.0, 0.0, 0.0), *,
                        state: dict | None = None, first_line: int = 1, start=None,
                        scratch: dict | None = None):
    """Read the moves of a joint-space program (only what orthopost emits).

    Understood: ``G0`` / ``G1`` with the three axis words and, in ``G93``, an
    ``F`` word on every ``G1``; ``G4 P``; ``N`` words and comments are skipped;
    other words (units, modes, M, S, T) do not move the actuators and are
    ignored.

    Parameters
    ----------
    text : str, the program, or bytes, its UTF-8 encoding (the writer's own: read
        without decoding the plain lines)
    letters : three axis letters (``machine.post.axis_letters``)
    offsets : (3,) mm, encoder offsets added to the words to give rho
    state : dict, optional
        The modal state a part of a program starts in, updated in place to the
        state it ends in (``pos``: the three words, ``motion``: 0, 1 or None,
        ``inverse_time``: bool), so that a program can be read chunk by chunk.
        An empty dict is the state of a program's start.
    first_line : int, the number of the text's first line in the program
    start : (3,) float, mm, optional
        Actuator coordinates (words plus offsets) the text's moves start from -- a
        chunk's: where the chunk before ended: a first, positioning move (RAPID,
        line 0) to them, so that the moves can be replayed on their own.
    scratch : dict, optional
        Where the reader keeps its work arrays for the next call (a streamed writer
        reading chunk after chunk: fresh arrays every chunk would cost their page
        faults); the returned moves never refer to them.

    Returns
    -------
    moves : Moves
    problems : list of (line, message), empty for a well-formed program
    """
    letters = tuple(c.upper() for c in letters)
    axis = {c: i for i, c in enumerate(letters)}
    st = {} if state is None else state
    pos = list(st.get("pos", (np.nan, np.nan, np.nan)))
    motion, inverse_time = st.get("motion"), st.get("inverse_time", False)
    kinds, rhos, durs, lines, problems = [], [], [], [], []
    pieces = []  # (kind, rho, duration, line) arrays, in program order

    def flush():
        if kinds:
            pieces.append((np.asarray(kinds, np.int8), np.asarray(rhos, np.float64).reshape(-1, 3),
                           np.asarray(durs, np.float64), np.asarray(lines, np.int64)))
            kinds.clear(), rhos.clear(), durs.clear(), lines.clear()

    def general(numbered_lines):
        nonlocal pos, motion, inverse_time
        for no, raw in numbered_lines:
            plain = _PLAIN_G1.fullmatch(raw) if inverse_time else None
            if plain is not None and (plain[1], plain[3], plain[5]) == letters and float(plain[7]) > 0:
                motion = 1
                pos = [float(plain[2]), float(plain[4]), float(plain[6])]  # a new list: the word
                kinds.append(FEED)                                           # loop edits pos in place
                rhos.append(tuple(pos))
                durs.append(60.0 / float(plain[7]))
                lines.append(no)
                continue
            words = _WORD.findall(_COMMENT.sub(" ", raw))
            if not words:
                continue
            gs, vals, dwell = [], {}, False
            for letter, num in words:
                letter = letter.upper()
                if letter == "G":
                    g = float(num)
                    gs.append(g)
                    if g == 4:
                        dwell = True
                    elif g in (0, 1):
                        motion = int(g)
                    elif g == 93:
                        inverse_time = True
                    elif g in (94, 95):
                        inverse_time = False
                elif letter in axis or letter in "FP":
                    vals[letter] = float(num)
            if dwell:
                kinds.append(DWELL)
                rhos.append(list(pos))
                durs.append(vals.get("P", np.nan))
                lines.append(no)
                if "P" not in vals:
                    problems.append((no, "G4 without P"))
                continue
            moved = [c for c in letters if c in vals]
            if not moved:
                continue
            if motion is None:
                problems.append((no, "axis words with no motion mode"))
                continue
            for c in moved:
                pos[axis[c]] = vals[c]
            if motion == 1:
                if not inverse_time or "F" not in vals or not vals["F"] > 0:
                    problems.append((no, "G1 without a positive F in G93"))
                dur = 60.0 / vals["F"] if vals.get("F", 0) > 0 else np.nan
            else:
                dur = np.nan
            kinds.append(FEED if motion == 1 else RAPID)
            rhos.append(list(pos))
            durs.append(dur)
            lines.append(no)

    found = _plain_rows(text, letters, scratch) if _VECTOR_READER else None
    if found is None and isinstance(text, (bytes, bytearray, memoryview)):
        text = str(text, "utf-8")
    if found is not None:  # the lines between the plain ones are cut out of the text
        rows, plain_vals, line_start = found
        all_lines = _Lines(text, line_start)
    else:
        all_lines = text.splitlines()
        rows, plain_vals = (_plain_lines(all_lines, letters) if _VECTOR_READER
                            else (np.zeros(0, np.int64), np.zeros((0, 4))))
    # runs of consecutive plain G1 lines; everything between them goes through the word loop
    if len(rows):
        brk = np.flatnonzero(np.diff(rows) != 1) + 1
        run_lo = np.concatenate(([0], brk))
        run_hi = np.concatenate((brk, [len(rows)]))
    else:
        run_lo = run_hi = np.zeros(0, np.int64)
    done = 0  # lines handled so far
    for r0, r1 in zip(run_lo.tolist(), run_hi.tolist()):
        first, last = int(rows[r0]), int(rows[r1 - 1]) + 1
        general(zip(range(done + first_line, first + first_line), all_lines[done:first]))
        if not inverse_time:  # not in G93: the word loop says what is wrong with them
            general(zip(range(first + first_line, last + first_line), all_lines[first:last]))
        else:
            flush()
            v = plain_vals[r0:r1]
            pieces.append((None, v, first + first_line))  # (written out below)
            motion = 1 if not np.isnan(v[-1, 3]) else 0
            pos = v[-1, :3].tolist()
        done = last
    general(zip(range(done + first_line, len(all_lines) + first_line), all_lines[done:]))
    flush()
    if start is not None:
        pieces.insert(0, (np.array([RAPID], np.int8), np.asarray(start, np.float64).reshape(1, 3),
                          np.array([np.nan]), np.zeros(1, np.int32), False))
    moves = _assemble(pieces, np.asarray(offsets, dtype=np.float64))
    st.update(pos=tuple(pos), motion=motion, inverse_time=inverse_time)
    return moves, problems


def _assemble(pieces, offsets) -> Moves:
    """The :class:`Moves` of the pieces in order, each array written once: a piece is
    (kind, words, duration, line) of the word loop (with a fifth item False: rho
    already, no offsets) or (None, values (k, 4), first line) of consecutive plain
    lines (three words and F, NaN for G0); ``rho`` is the words plus ``offsets``
    (3,) mm, stored column by column (``rho.T``, which the replay reads, is then no
    copy)."""
    total = sum(len(p[1]) for p in pieces)
    kind = np.empty(total, np.int8)
    rho = np.empty((total, 3), order="F")
    dur = np.empty(total)
    line = np.empty(total, np.int32)
    at = 0
    for p in pieces:
        k = len(p[1])
        sl = slice(at, at + k)
        if p[0] is None:
            _, v, first = p
            feed = ~np.isnan(v[:, 3])  # G1 (with its F) or G0
            kind[sl] = np.where(feed, FEED, RAPID)
            np.add(v[:, :3], offsets, out=rho[sl])
            dur[sl] = np.where(feed, 60.0 / np.where(feed, v[:, 3], 1.0), np.nan)
            line[sl] = np.arange(first, first + k)
        else:
            kind[sl], dur[sl], line[sl] = p[0], p[2], p[3]
            if len(p) > 4:  # already rho
                rho[sl] = p[1]
            else:
                np.add(p[1], offsets, out=rho[sl])
        at += k
    return Moves(kind, rho, dur, line)


#: read the plain G0 / G1 lines by the compiled scan (:func:`_plain_rows`; :func:`_plain_lines`
#: when the text is not plain ASCII); False: all by the word loop
_VECTOR_READER = True
_ALLOWED_BYTES = b"0123456789.- \n"
_ALLOWED = np.zeros(256, bool)
_ALLOWED[np.frombuffer(b"0123456789.- \n", np.uint8)] = True




class _Lines:
    """``text.splitlines()`` by slices, cut at the line starts ``line_start``
    ((lines + 1,) offsets; the text -- str or bytes -- is ASCII and its only line
    break is ``\\n``)."""

    def __init__(self, text: str, line_start: np.ndarray):
        self.text, self.start = text, line_start
        self.n = len(line_start) - 1

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, sl: slice) -> list[str]:
        a, b, _ = sl.indices(self.n)
        if b <= a:
            return []
        piece = self.text[int(self.start[a]):int(self.start[b])]
        return (piece if isinstance(piece, str) else str(piece, "ascii")).splitlines()


def _scratch_arrays(scratch: dict | None, specs):
    """Arrays of the sizes and dtypes ``specs`` ((name, size, dtype), ...): views of the
    buffers kept in ``scratch`` under those names (grown by a quarter beyond the size
    when too small), or new arrays when ``scratch`` is None.  Contents undefined."""
    out = []
    for name, size, dtype in specs:
        if scratch is None:
            out.append(np.empty(size, dtype))
            continue
        have = scratch.get(name)
        if have is None or len(have) < size:
            have = scratch[name] = np.empty(size + size // 4, dtype)
        out.append(have[:size])
    return out


def _plain_rows(text: str, letters, scratch: dict | None = None):
    """The plain motion lines of the whole text, by a compiled scan of its bytes
    (``_program_text.read_plain``): ``[N<digits> ]G1 <a><num> <b><num> <c><num> F<num>``
    (F > 0) and ``[N<digits> ]G0 <a><num> <b><num> <c><num>``, the numbers read as
    ``float`` reads them (or the line is left to the word loop).

    Returns (indices (k,), values (k, 4): the three words and F, NaN for G0, line
    starts (lines + 1,) offsets), or None when the text is not plain ASCII with
    ``\\n`` line ends (then :func:`_plain_lines` reads the G1 lines line by line and
    the word loop the rest).  ``text`` may be str or bytes (read as they are).
    ``scratch``: :func:`parse_joint_program`'s (the arrays returned are views of its
    buffers, written again by the next call).
    """
    from . import _program_text as T

    if not len(text) or not text.isascii() or len(letters) != 3:
        return None
    data = text.encode("ascii") if isinstance(text, str) else bytes(text)
    if not data.endswith(b"\n"):
        data += b"\n"
    buf = np.frombuffer(data, np.uint8)
    n_lines = T.count_newlines(buf)
    line_start, rows, flat = _scratch_arrays(scratch, (
        ("line_start", n_lines + 1, np.int64), ("rows", n_lines, np.int64),
        ("vals", 4 * n_lines, np.float64)))
    vals = flat.reshape(n_lines, 4)
    codes = np.frombuffer("".join(letters).encode("ascii"), np.uint8).copy()
    _, k, breaks = T.read_plain(buf, codes, line_start, rows, vals)
    if breaks:  # a line break other than \\n, where splitlines() would cut too
        return None
    return rows[:k], vals[:k], line_start


def _plain_lines(lines: list[str], letters) -> tuple[np.ndarray, np.ndarray]:
    """The lines that are exactly ``[N<digits> ]G1 <a><num> <b><num> <c><num> F<num>``
    (``num`` as the word loop reads it, without a ``+``; F > 0), read as arrays.

    Returns their indices (sorted) and their four values (k, 4): the three
    words and F.  The lines of each kind are checked together: separators at
    the right places, the letters at the tokens' starts and nowhere else,
    only digits, points and minus signs besides; the numbers are then read by
    ``float`` (a token ``float`` refuses sends the group to the word loop).
    """
    plain = "G1 " + letters[0]
    numbered = " " + plain
    groups = ([], [])
    for i, x in enumerate(lines):
        if x.startswith(plain):
            groups[0].append(i)
        elif x[:1] == "N" and numbered in x:
            groups[1].append(i)
    rows, vals = [], []
    for ntok, idx in zip((5, 6), groups):
        for _ in range(6):  # passes without the lines the one before found misfitting
            if not idx:
                break
            text = "\n".join([lines[i] for i in idx]) + "\n"
            if not text.isascii():
                break
            ok, v = _read_fixed(text, len(idx), ntok, letters)
            if ok is None:
                break
            if ok.all():
                rows.append(np.asarray(idx, np.int64))
                vals.append(v)
                break
            idx = [i for i, good in zip(idx, ok.tolist()) if good]
    if not rows:
        return np.zeros(0, np.int64), np.zeros((0, 4))
    r, v = np.concatenate(rows), np.concatenate(vals)
    order = np.argsort(r, kind="stable")
    return r[order], v[order]


def _read_fixed(text: str, k: int, ntok: int, letters):
    """``k`` newline-terminated ASCII lines of ``ntok`` tokens: which are plain G1 lines
    (bool (k,), or None when the numbers cannot be read at all) and their values (k, 4)."""
    buf = np.frombuffer(text.encode("ascii"), np.uint8)
    nothing = np.zeros((k, 4))
    is_nl = buf == 10
    sep = np.flatnonzero(is_nl | (buf == 32))
    nl = np.flatnonzero(is_nl)
    count = np.diff(np.concatenate(([0], np.searchsorted(sep, nl, side="right"))))
    if len(nl) != k:
        return None, nothing
    if not (count == ntok).all():
        return count == ntok, nothing
    S = sep.reshape(k, ntok)
    start = np.empty((k, ntok), np.int64)
    start[:, 0] = np.concatenate(([0], S[:-1, -1] + 1))
    start[:, 1:] = S[:, :-1] + 1
    length = S - start
    ok = (buf[S[:, :-1]] == 32).all(axis=1) & (length > 0).all(axis=1)
    g = ntok - 5  # the G1 token (after the N word of a numbered line)
    ok &= (length[:, g] == 2) & (buf[start[:, g]] == 71) & (buf[start[:, g] + 1] == 49)
    if g:
        ok &= (buf[start[:, 0]] == 78) & (length[:, 0] >= 2)
    for j, letter in enumerate((*letters, "F")):
        ok &= (buf[start[:, g + 1 + j]] == ord(letter)) & (length[:, g + 1 + j] >= 2)
    if not ok.all():
        return ok, nothing
    # blank the letters and the G1 (and N) tokens: what is left must be numbers alone
    out = buf.copy()
    out[start[:, g + 1:].ravel()] = 32
    out[start[:, g]] = 32
    out[start[:, g] + 1] = 32
    if g:
        out[start[:, 0]] = 32
        # the N digits: blank the whole token (it is not a coordinate)
        nlen = length[:, 0]
        first = np.repeat(start[:, 0], nlen) + (np.arange(int(nlen.sum()))
                                                - np.repeat(np.cumsum(nlen) - nlen, nlen))
        digits = out[first]
        ok &= np.logical_and.reduceat((digits >= 48) & (digits <= 57) | (digits == 32),
                                      np.cumsum(nlen) - nlen)
        out[first] = 32
    raw = out.tobytes()
    if raw.translate(None, _ALLOWED_BYTES):  # anything but numbers left: not plain (its lines)
        odd = np.flatnonzero(~_ALLOWED[out])
        ok[np.searchsorted(nl, odd)] = False
        return ok, nothing
    rest = raw.decode("ascii")
    try:
        v = np.array(rest.split(), dtype=np.float64)
    except ValueError:  # some token is no number ("1.2.3"): find its lines
        for i, line in enumerate(rest.splitlines()):
            try:
                [float(t) for t in line.split()]
            except ValueError:
                ok[i] = False
        return ok, nothing
    if len(v) != 4 * k:  # pragma: no cover - every token was read as one number
        return None, nothing
    v = v.reshape(k, 4)
    return ok & (v[:, 3] > 0), v


# -- the replay itself ------------------------------------------------------------------
@dataclass(frozen=True)
class ReplayReport:
    """What the replay measured.

    Attributes
    ----------
    max_deviation : float, mm, largest distance of the replayed motion from the path
    worst_block : int, index (into the moves) of the block where it occurs (-1 if none)
    deviation : (b,) float, mm, largest deviation of each block (0 for dwells and the
        first, positioning move)
    velocity_utilisation : (3,) float, peak |rho_dot_i| / v_i,max over the feed blocks
    cycle_time : float, s, sum of block times (rapids at the fastest the limits allow)
    n_checked : int, points compared with the path
    diagnostics : tuple of Diagnostic (PT003 deviation, PT004 velocity, PT005 structure)
    tallies : dict, ``{"PT003" | "PT004": (blocks, worst value, line)}`` behind the
        PT003 / PT004 diagnostics (:func:`merge_reports` adds them up over chunks)
    """

    max_deviation: float
    worst_block: int
    deviation: np.ndarray
    velocity_utilisation: np.ndarray
    cycle_time: float
    n_checked: int
    diagnostics: tuple[Diagnostic, ...]
    tallies: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return not self.diagnostics


#: the replay compares a point with the neighbours of its time-associated segment only
#: when its distance to that segment exceeds this fraction of the chord tolerance (the
#: distance to the time-associated segment is an upper bound of the point's deviation;
#: the neighbours can only lower it, which matters only where it would be reported)
_NEIGHBOUR_FRACTION = 1.0


def _replay_points(geom, L, R, mv, tb, te, mv_run, key_seg, big, run_lo, run_hi, R0, width,
                   seg_ids, tol, two_dense, two_screen):
    """Largest distance from the path of each block ``mv`` (move indices), and the points
    measured.

    Every block's ends (the tool points of its words), then either a screening grid
    (``2 k`` equal parameter steps, ``k = ceil(l / two_screen)`` for a block of
    Cartesian length ``l``, its ``2 k - 1`` interior points) with the estimate of the
    block's largest distance anywhere (the grid's largest distance plus an eighth of
    its largest second difference), or, when that grid would not be sparser (or
    ``two_screen`` is 0), the dense count: the midpoints of ``2 ceil(l / two_dense) + 1``
    equal steps (at least 3).  The blocks whose estimate is not within ``tol`` are
    measured again at the dense count, which then stands (with the ends).  Each point
    is compared with the segment of its run whose time window holds its time (and,
    when not well inside the tolerance, with that segment's neighbours; the nearest
    counts).  Compiled loops (``_program_kernels.replay_screen``, ``replay_blocks``),
    the blocks shared out between threads.
    """
    from . import _program_kernels as K

    k = len(mv)
    out = np.empty(k)
    est = np.empty(k)
    nd = np.empty(k, np.int64)
    redo = np.empty(k, bool)
    i64 = np.int64
    mv, mv_run = (np.asarray(x, i64) for x in (mv, mv_run))  # (no copies)
    run_lo, run_hi, seg_ids = (np.asarray(x, i64) for x in (run_lo, run_hi, seg_ids))
    near = float(_NEIGHBOUR_FRACTION * tol)
    counts = []

    def part(i, j):
        counts.append(K.replay_screen(
            geom.kind, geom.line_pack, geom.arc_pack, float(L), R, mv[i:j], tb[i:j], te[i:j],
            mv_run[i:j], key_seg, float(big), run_lo, run_hi, R0, width, seg_ids, near,
            float(two_dense), float(two_screen), float(tol), out[i:j], est[i:j], nd[i:j],
            redo[i:j]))

    K.share_out(part, k)
    n_checked = int(sum(counts))
    again = np.flatnonzero(redo)
    if len(again):  # measured again at the dense count
        dense = np.empty(len(again))
        nb = nd[again]

        def part2(i, j):
            K.replay_blocks(geom.kind, geom.line_pack, geom.arc_pack, float(L), R,
                            mv[again[i:j]], nb[i:j], tb[again[i:j]], te[again[i:j]],
                            mv_run[again[i:j]], key_seg, float(big), run_lo, run_hi, R0,
                            width, seg_ids, near, dense[i:j])

        K.share_out(part2, len(again), weight=nb)
        out[again] = np.maximum(dense, out[again])  # (the ends, measured by the screening)
        n_checked += int(nb.sum())
    return out, n_checked


#: screening (``replay(screen=True)``): a block of length ``l`` (mm) is measured first at
#: ``2 ceil(l / (2 _SCREEN_STEP)) + 1`` points, less than ``_SCREEN_STEP`` mm apart
_SCREEN_STEP = 0.25


def _rapid_times(drho, vmax):
    """(k,) s, the fastest the actuator limits allow for displacements ``drho`` (k, 3) mm."""
    return _row_max(np.abs(drho) / vmax)


def _row_max(a):
    """``a.max(axis=1)`` of a (k, 3) array, by columns (the same values, ~5x faster)."""
    return np.maximum(np.maximum(a[:, 0], a[:, 1]), a[:, 2])


@dataclass(frozen=True)
class ReplayPath:
    """What :func:`replay` needs of a run: its path and, per moving segment (``s`` of
    them), the time windows -- no per-sample array, so that a replay running on a
    thread of its own (the streamed writer's) keeps no chunk's sample buffers alive.

    Attributes
    ----------
    machine : Machine; toolpath : Toolpath; max_step : float, mm (``options.max_step``)
    n_samples : int, the run's samples
    moving : (s,) int64, the segments with samples
    rapid : (s,) bool, which of them are rapids
    T0, T1 : (s,) float64, s, planned departure (after any dwell) and arrival
    C0, C1 : (s,) float64, s, the same on the fastest clock the actuator limits allow
        (summed over the sample steps), or None when no moving segment is a rapid
    """

    machine: object
    toolpath: object
    max_step: float
    n_samples: int
    moving: np.ndarray
    rapid: np.ndarray
    T0: np.ndarray
    T1: np.ndarray
    C0: np.ndarray | None
    C1: np.ndarray | None


def replay_path(result) -> ReplayPath:
    """The :class:`ReplayPath` of ``result`` (a :class:`~orthopost.pipeline.Result`, a
    whole program or a chunk; a ReplayPath is returned as it is)."""
    if isinstance(result, ReplayPath):
        return result
    tp, smp, plan, machine = result.toolpath, result.samples, result.plan, result.machine
    moving = np.flatnonzero(smp.seg_count > 0)
    first = smp.seg_first[moving] - 1
    last = smp.seg_first[moving] + smp.seg_count[moving] - 1
    T0 = plan.t[first] + smp.dwell[first]
    T1 = plan.t[last]
    rapid = tp.kind[moving] == SegmentKind.RAPID
    C0 = C1 = None
    if rapid.any():
        from . import _program_kernels as K

        cum = np.empty(len(smp))  # the fastest clock, summed over the sample steps
        K.rapid_clock(np.ascontiguousarray(np.asarray(result.joints.rho, np.float64).T),
                      np.asarray(machine.velocity_max, np.float64), cum)
        C0, C1 = cum[first], cum[last]
    return ReplayPath(machine, tp, float(result.options.max_step), len(smp), moving, rapid,
                      T0, T1, C0, C1)


def _segment_windows(path: ReplayPath, rapids_timed: bool):
    """Per moving segment: its class (timed or not) and its time interval [T0, T1] (s).

    Timed segments take the plan's times (departure after any dwell, arrival);
    untimed ones (rapids written as G0) the fastest the actuator limits allow,
    summed over the segment's sample steps.
    """
    untimed = path.rapid & (not rapids_timed)
    T0, T1 = path.T0, path.T1
    if untimed.any():
        T0 = np.where(untimed, path.C0, T0)
        T1 = np.where(untimed, path.C1, T1)
    return path.moving, untimed, T0, T1


def _runs(classes: np.ndarray):
    """Run id of each element of a class sequence (a new run wherever the class changes)."""
    if not len(classes):
        return np.zeros(0, np.int64)
    return np.concatenate(([0], np.cumsum(classes[1:] != classes[:-1])))


def replay(moves: Moves, result, *, chord_tolerance: float | None = None,
           points_per_step: int = 4, precision: int | None = None,
           program_file: str = "<joint program>",
           geometry: PathGeometry | None = None, screen: bool = True) -> ReplayReport:
    """Replay a joint-space program against the path of ``result`` (see the module docstring).

    Parameters
    ----------
    moves : Moves, the program's blocks; the first must be the positioning G0
        to the start point (it is not compared with the path)
    result : orthopost.pipeline.Result, the run the program was written from, or its
        :class:`ReplayPath` (:func:`replay_path`: what the replay needs of it)
    chord_tolerance : float, mm (default ``machine.post.chord_tolerance``)
    points_per_step : int
        Points compared per ``max_step`` of Cartesian block length (at least 3 per block):
        the dense count.
    screen : bool
        Measure every block first at fewer points (``2 ceil(l / 0.5 mm) + 1`` for a
        block of length ``l``, never more than the dense count), with an
        estimate of its largest distance between them (the largest distance measured
        plus an eighth of the largest second difference of the distances along the
        block: exact for a distance quadratic along the block); a block whose estimate
        exceeds the tolerance is measured again at the dense count, which decides.
        False: every block at the dense count.
    precision : int, optional
        Decimals of the program's words: rate checks allow the words' rounding
        (``10**-precision`` on a block's displacement).  Default
        ``machine.post.precision``.
    program_file : str
        Name of the program, for the diagnostics (their lines are the program's).
    geometry : PathGeometry, optional
        ``path_geometry(result.toolpath, result.machine)`` when the caller has it
        already (it depends on the toolpath alone, not on the program).
    """
    path = replay_path(result)
    machine = path.machine
    tol = machine.post.chord_tolerance if chord_tolerance is None else float(chord_tolerance)
    prec = machine.post.precision if precision is None else int(precision)
    L, vmax = machine.L, machine.velocity_max
    b = len(moves)
    diags: list[Diagnostic] = []
    src = program_file
    deviation = np.zeros(b)
    tallies: dict = {}
    if b == 0 or path.n_samples < 2:
        return ReplayReport(0.0, -1, deviation, np.zeros(3), 0.0, 0, ())
    if moves.kind[0] != RAPID:
        diags.append(make("PT005", "joint-space program does not start with a positioning G0",
                          file=src))
    kind = moves.kind
    rho_end = moves.rho
    drho = np.empty((b, 3))  # each block's displacement (the first: from itself)
    np.subtract(rho_end[:1], rho_end[:1], out=drho[:1])
    np.subtract(rho_end[1:], rho_end[:-1], out=drho[1:])
    dur = moves.duration.copy()
    rap = kind == RAPID
    dur[rap] = _rapid_times(drho[rap], vmax)
    cycle = float(np.sum(dur[1:]))

    # velocity: each block's slope, less the words' rounding (both ends, 0.5 ulp each)
    feed = np.flatnonzero(kind == FEED)
    util = np.zeros(3)
    if len(feed):
        from . import _program_kernels as K

        slack = 10.0 ** -prec
        over = np.empty(len(feed), np.int64)
        n_over = K.feed_ratios(drho, dur, np.asarray(feed, np.int64), slack,
                               np.asarray(vmax, np.float64), 1.0 + tolerances.LIMIT_RTOL, util,
                               over)
        over = over[:n_over]
        if len(over):
            fo = feed[over]
            ratio = np.maximum(np.abs(drho[fo]) - slack, 0.0) / dur[fo, None] / vmax
            k = over[np.argmax(_row_max(ratio))]
            ratio = np.maximum(np.abs(drho[feed[k]]) - slack, 0.0) / dur[feed[k]] / vmax
            tallies["PT004"] = (len(over), float(ratio.max()), int(moves.line[feed[k]]) or None)
            diags.append(_tally_diagnostic("PT004", tallies["PT004"], tol, src))

    # association of blocks with segments: runs of timed / untimed moves on both sides
    motion = np.flatnonzero(kind != DWELL)[1:]  # the first move only positions
    rapids_timed = not np.any(kind[motion] == RAPID)
    seg_ids, untimed, T0, T1 = _segment_windows(path, rapids_timed)
    seg_run = _runs(untimed)
    mv_run = _runs(kind[motion] == RAPID)
    n_runs_seg = int(seg_run[-1]) + 1 if len(seg_run) else 0
    n_runs_mv = int(mv_run[-1]) + 1 if len(mv_run) else 0
    if n_runs_seg != n_runs_mv or (len(motion) and untimed[0] != (kind[motion[0]] == RAPID)):
        diags.append(make("PT005", f"joint-space program has {n_runs_mv} runs of G0/G1 moves, "
                          f"the toolpath {n_runs_seg} runs of rapid/feed segments", file=src))
        return ReplayReport(np.inf, -1, deviation, util, cycle, 0, tuple(diags), tallies)
    if not len(motion):
        return ReplayReport(0.0, -1, deviation, util, cycle, 0, tuple(diags), tallies)

    from . import _program_kernels as K

    run_first_seg = np.concatenate(([0], np.flatnonzero(np.diff(seg_run)) + 1))
    R0 = T0 - T0[run_first_seg][seg_run]
    R1 = T1 - T0[run_first_seg][seg_run]
    # block clocks, relative to the start of their run (dwells inside a run count),
    # normalised to the toolpath's: a program that runs uniformly faster or slower than
    # planned is still compared point for point (its speed is the velocity check's
    # business); one compiled pass
    run_len_seg = np.maximum.reduceat(R1, run_first_seg)
    motion = np.asarray(motion, np.int64)
    tb, te = np.empty(len(motion)), np.empty(len(motion))
    K.block_clocks(dur, motion, np.asarray(mv_run, np.int64), run_len_seg, tb, te)

    # points along every block: midpoints of an odd number of equal parameter steps, a
    # screening count first, the dense count where the screening cannot exclude more
    # than the tolerance (docs/joint-program.md, "The replay check")
    R = np.ascontiguousarray(rho_end.T)
    step = path.max_step / max(int(points_per_step), 1)
    two_screen = 2 * _SCREEN_STEP if screen else 0.0  # (0: every block at the dense count)
    # R1 is sorted within each run: shift the runs apart to search them all at once
    big = float(max(R1.max(initial=0.0), te.max(initial=0.0))) + 1.0
    key_seg = R1 + seg_run * big
    run_lo = np.concatenate(([0], np.flatnonzero(np.diff(seg_run)) + 1))
    run_hi = np.concatenate((run_lo[1:], [len(seg_run)])) - 1
    geom = path_geometry(path.toolpath, machine) if geometry is None else geometry
    width = np.where(R1 - R0 > 0, R1 - R0, 1.0)
    dev_blk, n_checked = _replay_points(geom, L, R, motion, tb, te, mv_run, key_seg, big,
                                        run_lo, run_hi, R0, width, seg_ids, tol, 2 * step,
                                        two_screen)
    deviation[motion] = dev_blk
    worst = int(motion[np.argmax(dev_blk)])
    max_dev = float(dev_blk.max())
    bad = np.flatnonzero(dev_blk > tol * (1.0 + tolerances.LIMIT_RTOL))
    if len(bad):
        k = motion[bad[np.argmax(dev_blk[bad])]]
        tallies["PT003"] = (len(bad), float(deviation[k]), int(moves.line[k]) or None)
        diags.append(_tally_diagnostic("PT003", tallies["PT003"], tol, src))
    return ReplayReport(max_dev, worst, deviation, util, cycle, n_checked, tuple(diags), tallies)


def _tally_diagnostic(code, tally, tol, src):
    """The PT003 / PT004 diagnostic of ``tally = (blocks, worst value, line)``."""
    n, worst, line = tally
    if code == "PT004":
        return make("PT004", f"{n} block(s) drive an actuator beyond its velocity limit "
                    f"(worst {worst * 100:.1f} % of the limit)", file=src, line=line,
                    value=worst, limit=1.0)
    return make("PT003", f"{n} block(s) of the joint-space program leave the path by more "
                f"than the chord tolerance (worst {worst * 1e3:.3f} um > {tol * 1e3:.3f} um)",
                file=src, line=line, value=worst, limit=tol, unit="mm")


def merge_reports(reports, *, chord_tolerance: float,
                  program_file: str = "<joint program>") -> ReplayReport:
    """One :class:`ReplayReport` for a program replayed chunk by chunk.

    One report is returned as it is.  Of several: the largest deviation, the
    peak velocity utilisation, the summed cycle time and points, the PT003 /
    PT004 diagnostics made again from the summed tallies (their worst block's
    line), the other diagnostics as the chunks had them.  ``deviation`` (per
    block) is not kept (empty) and ``worst_block`` is -1: a streamed program's
    blocks are not held in memory.
    """
    reports = list(reports)
    if len(reports) == 1:
        return reports[0]
    tallies: dict = {}
    other = []
    for r in reports:
        for code, (n, worst, line) in r.tallies.items():
            t = tallies.get(code)
            tallies[code] = (n, worst, line) if t is None else (
                t[0] + n, *((worst, line) if worst > t[1] else t[1:]))
        other.extend(d for d in r.diagnostics if d.code not in r.tallies)
    diags = other + [_tally_diagnostic(c, tallies[c], chord_tolerance, program_file)
                     for c in ("PT004", "PT003") if c in tallies]
    util = np.max([r.velocity_utilisation for r in reports], axis=0) if reports else np.zeros(3)
    return ReplayReport(max((r.max_deviation for r in reports), default=0.0), -1, np.zeros(0),
                        util, float(sum(r.cycle_time for r in reports)),
                        int(sum(r.n_checked for r in reports)), tuple(diags), tallies)
