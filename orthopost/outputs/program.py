"""The joint-space program: RS-274/NGC for a controller whose axes are the three actuators.

A controller with trivial kinematics interpolates **linearly in joint space**
between the points it is given.  On the Orthoglide a straight joint-space
line is a curve in Cartesian space, so the points are chosen
(:func:`select_points`) such that every joint-space block stays within a chord
tolerance (default 1 µm, ``machine.post.chord_tolerance``) of the programmed
Cartesian path, measured with direct kinematics against the analytic lines and
arcs (docs/joint-program.md gives the format and the error bound).

Point selection (:mod:`orthopost.outputs._selection`)
------------------------------------------------------
:func:`select_points` keeps the start, every segment end, and between them, greedily,
the longest blocks that hold the chord tolerance (less what
rounding the words to ``precision`` decimals can move the tool).

Program text
------------
:func:`joint_program_text` writes a provenance header, ``G21 G90 G93 G61``,
the machine file's preamble, a positioning ``G0`` to the start point, one
``G1`` per kept point with the inverse-time ``F`` of its planned duration
(``G0`` for rapids), the events and dwells at their points, the postamble and
``M2``.
"""

from __future__ import annotations

import itertools
import re
from dataclasses import dataclass, field

import numpy as np

from .._version import __version__
from ..diagnostics import Diagnostic, make
from ..gcode.toolpath import SegmentKind
from ._selection import Selection, select_points

__all__ = [
    "Selection",
    "JointProgram",
    "ProgramSummary",
    "select_points",
    "build_joint_program",
    "joint_program_text",
    "write_joint_program",
    "LINE_LIMIT",
]

#: rs274 (LinuxCNC) rejects lines longer than this (characters).
LINE_LIMIT = 252

# -- text --------------------------------------------------------------------------------
@dataclass(frozen=True)
class JointProgram:
    """A joint-space program and what went into it."""

    text: str
    selection: Selection
    n_blocks: int  # motion blocks (the positioning G0 included)
    cycle_time: float  # s, the plan's
    diagnostics: tuple[Diagnostic, ...]


@dataclass(frozen=True)
class ProgramSummary:
    """What :func:`write_joint_program` wrote (``written`` False when it refused).

    ``max_deviation`` (mm) is the larger of the selection's and the replay's measurement.
    """

    path: str
    written: bool
    n_blocks: int
    n_points: int
    n_samples: int
    cycle_time: float
    max_deviation: float
    chord_tolerance: float
    diagnostics: tuple[Diagnostic, ...] = field(default=())
    replay: object = None  # ReplayReport of the verification (None when not run)


def _comment(text: str, limit: int = LINE_LIMIT) -> str:
    """One comment line: parentheses inside become brackets, long text is cut."""
    body = text.replace("(", "[").replace(")", "]").replace("\n", " ").strip()
    if len(body) + 2 > limit:
        body = body[: limit - 5] + "..."
    return f"({body})"


_LENGTH_OFFSET = re.compile(r"\bG\s*4\s*[39](?:\.\d)?\b|\bH\s*[-+]?\d+(?:\.\d*)?", re.IGNORECASE)


#: the program's own end: the joint-space program ends with its own M2, after the postamble
_PROGRAM_END = re.compile(r"\bM\s*0*(?:2|30)\b(?!\.)", re.IGNORECASE)


def _event_lines(ev, comments: bool) -> list[str]:
    """G-code lines for one toolpath event (tool length offsets are dropped: the Cartesian
    stage already applied them, on the joint axes they would shift an actuator; program
    ends are dropped: the joint-space program writes its own M2 last)."""
    words = ev.words.strip()
    if ev.kind in ("comment", "message"):
        inner = words[1:-1] if words.startswith("(") and words.endswith(")") else words
        if ev.kind == "message":
            if not inner.upper().startswith("MSG"):
                inner = f"MSG, {inner}"
            return [_comment(inner)]
        return [_comment(inner)] if comments else []
    words = " ".join(_PROGRAM_END.sub(" ", _LENGTH_OFFSET.sub(" ", words)).split())
    return [words] if words else []


def _fmt_feed(f: np.ndarray) -> list[str]:
    """Inverse-time F words with 10 significant digits, never in exponent form.

    All values are formatted by one ``%`` operation (C speed); the rare value
    that ``%g`` writes with an exponent (F < 1e-4 or >= 1e10) is redone positionally.
    """
    if not len(f):
        return []
    out = (("%.10g\n" * len(f)) % tuple(f.tolist())).split("\n")[:-1]
    for i in [i for i, x in enumerate(out) if "e" in x]:
        out[i] = np.format_float_positional(f[i], precision=10, unique=False, fractional=False,
                                            trim="-")
    return out


def _fmt_blocks(cmd: np.ndarray, g0: np.ndarray, fwords: list[str], xyz: str) -> list[str]:
    """One motion line per row of ``cmd`` (k, 3), by one ``%`` operation over all of them."""
    k = len(cmd)
    if not k:
        return []
    rapid = g0.tolist()
    pre = [("G0" if r else "G1") for r in rapid]
    suf = [("" if r else " F" + f) for r, f in zip(rapid, fwords)]
    x, y, z = cmd[:, 0].tolist(), cmd[:, 1].tolist(), cmd[:, 2].tolist()
    flat = tuple(itertools.chain.from_iterable(zip(pre, x, y, z, suf)))
    return ((("%s " + xyz + "%s\n") * k) % flat).split("\n")[:-1]


def _utilisation(result) -> str:
    """Peak |rate| / limit per actuator (the plan's re-derived figures when it has them)
    and where in its stroke each actuator goes."""
    m, plan = result.machine, result.plan
    letters = m.post.axis_letters
    u = getattr(plan, "utilisation", None)
    if u is not None:
        rows = [("velocity", u.velocity), ("acceleration", u.acceleration)]
        rows.append(("jerk" if u.jerk_checked else "jerk [not planned]", u.jerk))
    else:
        with np.errstate(invalid="ignore", all="ignore"):
            rows = [(name, np.nanmax(np.abs(arr), axis=0) / lim) for name, arr, lim in (
                ("velocity", plan.rho_dot, m.velocity_max),
                ("acceleration", plan.rho_ddot, m.acceleration_max)) if len(arr)]
    parts = [name + " " + " ".join(f"{c} {100 * float(v):.1f}%" for c, v in zip(letters, peak))
             for name, peak in rows]
    rho = result.joints.rho
    if len(rho):
        lo, hi = m.stroke
        frac = (rho - lo) / (hi - lo)
        parts.append("stroke " + " ".join(
            f"{c} {100 * a:.1f}-{100 * b:.1f}%" for c, a, b in
            zip(letters, np.nanmin(frac, axis=0), np.nanmax(frac, axis=0))))
    return "; ".join(parts)


def _header(result, sel: Selection, tol: float, rapids: str) -> list[str]:
    m, src = result.machine, result.source
    letters = m.post.axis_letters
    off = m.joints.encoder_offset
    dev = float(sel.deviation.max()) if len(sel.deviation) else 0.0
    lines = [
        f"orthopost {__version__} joint-space program for {m.name}",
        f"source: {src.path}",
        f"source sha256: {src.sha256}",
        f"machine: {m.source}",
        f"machine sha256: {m.sha256 or 'n/a'}",
        "axes: " + ", ".join(f"{c} = rho_{i + 1} - {off[i]:g} mm" for i, c in enumerate(letters))
        + " [trivial kinematics]",
        f"points: {len(sel)} of {len(result.samples)} samples; chord tolerance {tol * 1e3:g} um, "
        f"largest checked deviation {dev * 1e3:.4f} um",
        f"estimated cycle time: {result.plan.cycle_time:.6g} s ({result.plan.mode} time law)",
        f"peak utilisation (plan): {_utilisation(result)}",
        "F words: inverse time [G93], 1/min, one per G1; "
        + ("rapids as G0 at the controller's speed" if rapids == "G0"
           else "rapids as timed G1 blocks"),
    ]
    return [_comment(x) for x in lines]


def _items(result, comments: bool):
    """Non-motion items keyed by the sample where they happen: (sample, order, lines)."""
    tp, smp = result.toolpath, result.samples
    n, m = len(smp), len(tp)
    first = np.concatenate((smp.seg_first, [n + 1]))

    def at(seg):
        return int(min(max(first[seg] - 1, 0), n - 1))

    items = []
    events = tp.events
    for k, ev in enumerate(events):
        nxt = events[k + 1] if k + 1 < len(events) else None
        if (nxt is not None and nxt.line == ev.line and nxt.segment == ev.segment
                and set(ev.words.split()) <= set(nxt.words.split())):
            continue  # e.g. "S1000" then "M3 S1000" from one block: the second says it all
        lines = _event_lines(ev, comments)
        if lines:
            items.append((at(min(ev.segment, m)), ev.segment, 0, lines))
    for k in np.flatnonzero(tp.kind == SegmentKind.DWELL).tolist():
        items.append((at(k), k, 1, [f"G4 P{tp.dwell[k]:.6f}".rstrip("0").rstrip(".")
                                    if tp.dwell[k] else "G4 P0"]))
    items.sort(key=lambda x: (x[0], x[1], x[2]))
    return items


def build_joint_program(result, *, chord_tolerance: float | None = None, comments: bool = False,
                        rapids: str = "G0", selection: Selection | None = None) -> JointProgram:
    """Select the points and write the program text (no I/O).

    Parameters
    ----------
    result : orthopost.pipeline.Result
    chord_tolerance : float, mm (default ``machine.post.chord_tolerance``)
    comments : bool, carry the source program's comments over
    rapids : ``"G0"`` (rapids at the controller's own speed) or ``"G1"`` (rapids as
        timed G1 blocks with their planned durations)
    selection : Selection, optional, reuse points selected before
    """
    if rapids not in ("G0", "G1"):
        raise ValueError(f"rapids must be 'G0' or 'G1', got {rapids!r}")
    m = result.machine
    post = m.post
    tol = post.chord_tolerance if chord_tolerance is None else float(chord_tolerance)
    sel = selection if selection is not None else select_points(result, tol, post.precision)
    p = int(post.precision)
    cmd = sel.rho - np.asarray(m.joints.encoder_offset, dtype=np.float64)
    a, b, c = post.axis_letters
    xyz = f"{a}%.{p}f {b}%.{p}f {c}%.{p}f"
    kind = result.toolpath.kind[sel.segment] if len(sel.segment) else np.zeros(0, np.int8)
    g0 = (kind == SegmentKind.RAPID) & (rapids == "G0")
    dur = np.maximum(sel.duration, 1e-9)
    fwords = _fmt_feed(60.0 / dur)
    body = _fmt_blocks(cmd[1:], g0, fwords, xyz)

    # interleave events and dwells at their points (sample index -> kept point index)
    kept_of_sample = np.full(len(result.samples), -1, np.int64)
    real = sel.sample >= 0
    kept_of_sample[sel.sample[real]] = np.flatnonzero(real)
    out: list[str] = _header(result, sel, tol, rapids)
    step = post.line_number_step
    nno = [post.line_number_start]

    def emit(lines, verbatim=False):
        """Append generated lines (N-numbered when asked, except comments) or verbatim ones."""
        if verbatim or not post.line_numbers:
            out.extend(lines)
            return
        if not any(x.startswith("(") for x in lines):  # motion chunks: one format operation
            k = len(lines)
            nums = range(nno[0], nno[0] + k * step, step)
            flat = tuple(itertools.chain.from_iterable(zip(nums, lines)))
            out.extend((("N%d %s\n" * k) % flat).split("\n")[:-1])
            nno[0] += k * step
            return
        for x in lines:
            if x.startswith("("):
                out.append(x)
            else:
                out.append(f"N{nno[0]} {x}")
                nno[0] += step

    emit(["G21 G90 G93 G61"])
    emit([x.rstrip() for x in post.preamble.splitlines() if x.strip()], verbatim=True)
    if len(cmd):  # a program without motion has no start point to go to
        emit(["G0 " + xyz % tuple(cmd[0])])
    done = 0
    for sample, _seg, _order, lines in _items(result, comments):
        j = int(kept_of_sample[sample])  # always kept: events and dwells sit at segment ends
        if j > done:
            emit(body[done:j])
            done = j
        emit(lines)
    emit(body[done:])
    emit([x.rstrip() for x in post.postamble.splitlines() if x.strip()], verbatim=True)
    emit(["M2"])
    diags = list(sel.diagnostics)
    too_long = ([i for i, x in enumerate(out, 1) if len(x) > LINE_LIMIT]
                if max(map(len, out)) > LINE_LIMIT else [])
    if too_long:
        diags.append(make("PT005", f"{len(too_long)} line(s) of the joint-space program are "
                          f"longer than {LINE_LIMIT} characters (first: line {too_long[0]}; "
                          "check the machine file's preamble/postamble)",
                          file=result.source.path))
    return JointProgram(text="\n".join(out) + "\n", selection=sel, n_blocks=len(body) + 1,
                        cycle_time=float(result.plan.cycle_time), diagnostics=tuple(diags))


def joint_program_text(result, **kwargs) -> str:
    """The joint-space program as text (see :func:`build_joint_program` for the options)."""
    return build_joint_program(result, **kwargs).text


def write_joint_program(path, result, *, chord_tolerance: float | None = None,
                        comments: bool = False, rapids: str = "G0", verify: bool = True,
                        inputs=()) -> ProgramSummary:
    """Write the joint-space program of ``result`` to ``path`` atomically.

    With ``verify`` (default) the text is read back and replayed
    (:func:`orthopost.outputs.replay.replay`) before it is written; its
    diagnostics join the summary's.  Nothing is written (``written`` False, an
    error diagnostic says why) when a sample is unreachable, a block cannot
    meet the chord tolerance, or the replay finds the program off the path.
    Raises :class:`~orthopost.outputs.atomic.OutputRefused` if ``path`` is one
    of ``inputs`` (the run's input files).
    """
    from .atomic import atomic_write
    from .replay import parse_joint_program, replay

    post = result.machine.post
    tol = post.chord_tolerance if chord_tolerance is None else float(chord_tolerance)
    n = len(result.samples)
    if not np.isfinite(result.joints.rho).all():
        bad = int(np.count_nonzero(~np.isfinite(result.joints.rho).all(axis=1)))
        d = make("PT005", f"joint-space program not written: {bad} sample(s) are unreachable",
                 file=result.source.path)
        return ProgramSummary(str(path), False, 0, 0, n, float(result.plan.cycle_time),
                              float("nan"), tol, (d,))
    prog = build_joint_program(result, chord_tolerance=tol, comments=comments, rapids=rapids)
    sel = prog.selection
    maxdev = float(sel.deviation.max()) if len(sel.deviation) else 0.0
    diags = list(prog.diagnostics)
    rep = None
    if verify and not any(d.code in ("PT003", "PT005") for d in diags):
        m = result.machine
        moves, problems = parse_joint_program(prog.text, m.post.axis_letters,
                                              m.joints.encoder_offset)
        if problems:  # pragma: no cover - the writer emitting what its reader rejects is a bug
            raise RuntimeError(f"joint-space program unreadable: {problems[:3]}")
        rep = replay(moves, result, chord_tolerance=tol, program_file=str(path))
        diags.extend(rep.diagnostics)
        maxdev = max(maxdev, rep.max_deviation)
    written = not any(d.code in ("PT003", "PT005") for d in diags)
    if written:
        atomic_write(path, prog.text.encode("utf-8"), inputs=inputs)
    return ProgramSummary(str(path), written, prog.n_blocks, len(sel), n, prog.cycle_time,
                          maxdev, tol, tuple(diags), rep)
