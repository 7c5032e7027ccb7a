"""Compare an orthopost Toolpath with rs274's moves (see tests/gcode/rs274.py).

Tolerances: rs274 prints ``%.4f`` in program units, and a machine position is
the sum of up to three printed numbers (position, work offset, tool offset),
so positions and centres agree within 2e-4 program units (2e-4 mm, or
5.08e-3 mm for inch programs); feeds within 1e-4 relative or 1e-4 program
units per minute.
"""

from __future__ import annotations

import math

from orthopost.diagnostics import Severity
from orthopost.gcode.toolpath import SegmentKind

from .rs274 import Move, Rs274Result, machine_moves

_KIND = {SegmentKind.RAPID: "rapid", SegmentKind.LINE: "line", SegmentKind.ARC: "arc",
         SegmentKind.DWELL: "dwell"}


def compare(tp, res: Rs274Result, *, inch: bool = False) -> list[str]:
    """Differences between ``tp`` and rs274's run ``res``; [] when they agree."""
    unit = 25.4 if inch else 1.0
    tol = 2e-4 * unit
    problems: list[str] = []
    moves = machine_moves(res.calls)
    errors = [d for d in tp.diagnostics if d.severity >= Severity.ERROR]
    if not res.ok and (res.message or "").startswith("File ended with no percent sign"):
        # rs274 refuses a file without M2/M30/%; orthopost warns (GC022) and keeps it
        if not any(d.code == "GC022" for d in tp.diagnostics):
            problems.append("rs274 wants a program end; orthopost did not warn GC022")
        res = Rs274Result(0, res.calls, res.stderr)
    if res.ok:
        if errors:
            problems.append(f"rs274 accepts the program, orthopost reports {errors[0].format()}")
            return problems
        n = len(tp)
        if n != len(moves):
            problems.append(f"{n} segments vs rs274's {len(moves)}")
    else:
        first = min((d.line for d in errors if d.line is not None), default=None)
        if first != res.error_line:
            problems.append(f"rs274 rejects line {res.error_line} ({res.message}); orthopost's "
                            f"first error is at line {first}: "
                            + (errors[0].format() if errors else "none"))
        # rs274 may have emitted part of the failing block; a rejected block emits nothing here
        while moves and moves[-1].n is not None and moves[-1].n == res.error_line:
            moves.pop()
        n = len(moves)
        if len(tp) < n:
            problems.append(f"{len(tp)} segments before the error vs rs274's {n}")
    for i in range(min(n, len(tp), len(moves))):
        m = moves[i]
        msg = _segment(tp, i, m, tol, unit)
        if msg:
            problems.append(f"segment {i} (line {int(tp.line[i])}): {msg}")
            if len(problems) > 8:
                break
    return problems


def _close(a, b, tol):
    return all(abs(x - y) <= tol for x, y in zip(a, b))


def _segment(tp, i, m: Move, tol, unit) -> str | None:
    kind = _KIND[SegmentKind(int(tp.kind[i]))]
    if kind != m.kind:
        return f"kind {kind} vs rs274 {m.kind} (N{m.n})"
    if m.n is not None and int(tp.line[i]) != m.n:
        return f"line {int(tp.line[i])} vs rs274 N{m.n}"
    if kind == "dwell":
        if abs(tp.dwell[i] - m.seconds) > 1e-4:
            return f"dwell {tp.dwell[i]} vs {m.seconds}"
        return None
    end = tuple(tp.end[i])
    if not _close(end, m.end, tol):
        return f"end {end} vs rs274 {m.end}"
    if kind == "arc":
        if not _close(tuple(tp.center[i]), m.center, tol):
            return f"centre {tuple(tp.center[i])} vs rs274 {m.center}"
        if not _close(tuple(tp.normal[i]), m.normal, 1e-9):
            return f"normal {tuple(tp.normal[i])} vs {m.normal}"
        sw = tp.sweep[i]
        turns = m.turns
        lo, hi = (abs(turns) - 1) * 2 * math.pi, abs(turns) * 2 * math.pi
        if math.copysign(1.0, sw) != math.copysign(1.0, turns) or not (lo - 1e-6 <= abs(sw) <= hi + 1e-6):
            return f"sweep {sw} incompatible with rs274 rotation {turns}"
    if kind != "rapid":
        f = tp.feed[i]
        if not (abs(f - m.feed) <= max(1e-4 * abs(m.feed), 1e-4 * unit)):
            return f"feed {f} vs rs274 {m.feed}"
    return None
