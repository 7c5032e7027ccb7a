"""Run LinuxCNC's ``rs274`` on a program and read its trace as canonical moves.

rs274 is the *oracle* of orthopost's G-code tests (ORACLES.md §1): it runs as
an external program, never as a library, and nothing of its code is copied.

Use::

    res = run_rs274(text)                    # Rs274Result
    res.ok, res.error_line, res.message      # how it ended
    moves = machine_moves(res.calls)         # list of Move, machine mm

* ``run_rs274`` writes the program to a scratch folder (with a throw-away
  ``.var`` parameter file and an optional tool table), prefixes every line
  with ``N<line number>`` so every canonical call names its physical source
  line, runs ``rs274 -g`` with the trace written to a file, and parses it.
* ``parse_trace`` turns trace text into :class:`Call` records.
* ``machine_moves`` replays the calls into straight moves, arcs and dwells in
  **machine coordinates, mm**, applying the offsets rs274 reports separately:
  ``machine = Rz(xy_rotation) (p + g92) + g5x + tool_length_offset``, each
  offset converted from the program units in force when it was reported.
  Feeds are converted the same way (units at the SET_FEED_RATE call).

Trace conventions worth knowing (all handled here): numbers are ``%.4f`` in
the current program units; ``ARC_FEED(first_end, second_end, first_centre,
second_centre, rotation, axis_end, a, b, c)`` with (first, second, axis) =
(X, Y, Z) in G17, (Z, X, Y) in G18, (Y, Z, X) in G19; rotation = +turns for
G3, -turns for G2.  rs274 reads ``.var`` and ``.tbl`` values as inches.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import dataclass

__all__ = ["Call", "Move", "Rs274Result", "run_rs274", "parse_trace", "machine_moves",
           "number_lines", "RS274"]

RS274 = shutil.which("rs274") or "/usr/bin/rs274"

_CALL = re.compile(r"^\s*(\d+) N(\S+)\s+([A-Z_0-9]+)\((.*)\)\s*$")
_PLANES = {"CANON_PLANE_XY": (0, 1, 2), "CANON_PLANE_XZ": (2, 0, 1), "CANON_PLANE_YZ": (1, 2, 0)}


@dataclass(frozen=True)
class Call:
    """One canonical call of the trace: ``name(args)``; ``n`` is the block's N word."""

    index: int
    n: int | None
    name: str
    args: tuple[str, ...]

    def floats(self) -> list[float]:
        out = []
        for a in self.args:
            for part in a.split():
                out.append(float(part))
        return out


@dataclass(frozen=True)
class Move:
    """A motion (or dwell) in machine coordinates, mm.

    ``kind``: ``"rapid"``, ``"line"``, ``"arc"`` or ``"dwell"``; ``n``: N word of
    the block (the source line when :func:`number_lines` was used); ``center``
    (in the plane of the start), ``normal`` (unit, +axis of the plane) and
    ``turns`` (rs274's rotation: +n for G3, -n for G2) for arcs; ``feed`` in
    mm/min (None for rapids); ``seconds`` for dwells.
    """

    kind: str
    n: int | None
    start: tuple
    end: tuple
    center: tuple | None = None
    normal: tuple | None = None
    turns: int = 0
    feed: float | None = None
    seconds: float = 0.0


@dataclass
class Rs274Result:
    """What one rs274 run produced."""

    returncode: int
    calls: list[Call]
    stderr: str
    error_line: int | None = None  # physical line (from the N prefix) of the error
    message: str | None = None

    @property
    def ok(self) -> bool:
        return self.returncode == 0


def number_lines(text: str) -> str:
    """Prefix each line with ``N<line number>`` (after a block-delete ``/``).

    Lines holding only ``%`` are left alone; an existing leading N word is
    replaced, so the trace's N field is always the physical line number.
    """
    out = []
    for i, line in enumerate(text.split("\n"), 1):
        s = line.lstrip()
        if s.strip() == "%":
            out.append(line)
            continue
        slash = ""
        if s.startswith("/"):
            slash, s = "/", s[1:].lstrip()
        m = re.match(r"[nN]\s*\d+(\.\d*)?", s)
        if m:
            s = s[m.end():]
        out.append(f"{slash}N{i} {s}")
    return "\n".join(out)


def parse_trace(text: str) -> list[Call]:
    """Parse rs274's trace output into calls (lines that are not calls are skipped)."""
    calls = []
    for line in text.splitlines():
        m = _CALL.match(line)
        if not m:
            continue
        nf = m.group(2)
        n = int(nf) if nf.isdigit() else None
        args = tuple(a.strip() for a in _split_args(m.group(4)))
        calls.append(Call(int(m.group(1)), n, m.group(3), args))
    return calls


def _split_args(s: str) -> list[str]:
    if not s.strip():
        return []
    if s.startswith('"'):
        return [s]
    return s.split(",")


def run_rs274(text: str, *, tool_table: str | None = None, block_delete: bool = False,
              number: bool = True, workdir: str | None = None, extra_files: dict | None = None,
              timeout: float = 60.0) -> Rs274Result:
    """Run rs274 on program ``text``.

    Parameters
    ----------
    tool_table : str, optional
        Tool table text (rs274 reads its offsets as **inches**).
    block_delete : bool
        Run with block delete on (``-b``): lines starting with ``/`` are skipped.
    number : bool
        Prefix lines with ``N<line>`` (see :func:`number_lines`).
    workdir : str, optional
        Folder to run in (subroutine files are looked up there); default: a
        fresh temporary folder, removed afterwards.
    extra_files : dict, optional
        ``{file name: text}`` written into the run folder (subroutine files).
    """
    own = workdir is None
    wd = tempfile.mkdtemp(prefix="rs274-") if own else workdir
    try:
        prog = os.path.join(wd, "program.ngc")
        with open(prog, "w") as f:
            f.write(number_lines(text) if number else text)
            f.write("\n")
        var = os.path.join(wd, "scratch.var")
        open(var, "w").close()
        tbl = os.path.join(wd, "tools.tbl")
        with open(tbl, "w") as f:
            f.write(tool_table or "T1 P1 Z0 ;\n")
        for name, body in (extra_files or {}).items():
            with open(os.path.join(wd, name), "w") as f:
                f.write(body)
        out = os.path.join(wd, "trace.txt")
        cmd = [RS274, "-g", "-t", tbl, "-v", var]
        if block_delete:
            cmd.append("-b")
        cmd += [prog, out]
        for _attempt in range(3):
            # a run killed by a signal (SIGBUS was seen when runs shared .tool.mmap) says
            # nothing about the program: rerun it
            open(var, "w").close()
            # LinuxCNC 2.9 keeps the tool table in $HOME/.tool.mmap, shared by every rs274
            # running under that HOME: concurrent runs corrupt each other's tools (or die of
            # SIGBUS).  Each run gets its own HOME.
            env = dict(os.environ, HOME=wd)
            proc = subprocess.run(cmd, cwd=wd, stdin=subprocess.DEVNULL, capture_output=True,
                                  text=True, timeout=timeout, env=env)
            if os.path.exists(out) and proc.returncode >= 0:
                break
        else:
            raise RuntimeError(f"rs274 failed 3 times (exit {proc.returncode}): "
                               f"{proc.stderr[-500:]}")
        with open(out) as f:
            calls = parse_trace(f.read())
        res = Rs274Result(proc.returncode, calls, proc.stderr)
        if proc.returncode != 0:
            lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and ln.strip() != "executing"]
            if lines:
                res.message = lines[0].strip()
                m = re.match(r"\s*/?\s*N(\d+)", lines[-1])
                if m and number:
                    res.error_line = int(m.group(1))
        return res
    finally:
        if own:
            shutil.rmtree(wd, ignore_errors=True)


def machine_moves(calls: list[Call]) -> list[Move]:
    """Replay canonical calls into machine-coordinate moves (mm, mm/min).

    The start position is machine (0, 0, 0).  Offsets (G5x, G92, tool length,
    XY rotation) and feeds are converted from the program units in force at
    the call that reported them.
    """
    k = 1.0
    g5x = [0.0, 0.0, 0.0]
    g92 = [0.0, 0.0, 0.0]
    tlo = [0.0, 0.0, 0.0]
    rot = 0.0
    feed = 0.0
    plane = (0, 1, 2)
    pos = (0.0, 0.0, 0.0)
    moves: list[Move] = []

    def to_program(m):
        """Inverse of to_machine: program coordinates (program units) of machine point m."""
        c, s = math.cos(math.radians(rot)), math.sin(math.radians(rot))
        x, y, z = m[0] - g5x[0] - tlo[0], m[1] - g5x[1] - tlo[1], m[2] - g5x[2] - tlo[2]
        x, y = c * x + s * y, -s * x + c * y
        return ((x - g92[0]) / k, (y - g92[1]) / k, (z - g92[2]) / k)

    def to_machine(p):
        c, s = math.cos(math.radians(rot)), math.sin(math.radians(rot))
        x, y, z = (p[i] * k + g92[i] for i in range(3))
        x, y = c * x - s * y, s * x + c * y
        return (x + g5x[0], y + g5x[1], z + g5x[2])

    for call in calls:
        name = call.name
        if name == "USE_LENGTH_UNITS":
            k = 25.4 if "INCH" in call.args[0] else (10.0 if "CM" in call.args[0] else 1.0)
        elif name == "SET_G5X_OFFSET":
            v = call.floats()
            g5x = [v[1] * k, v[2] * k, v[3] * k]
        elif name == "SET_G92_OFFSET":
            v = call.floats()
            g92 = [v[0] * k, v[1] * k, v[2] * k]
        elif name == "SET_XY_ROTATION":
            rot = call.floats()[0]
        elif name == "USE_TOOL_LENGTH_OFFSET":
            v = call.floats()
            tlo = [v[0] * k, v[1] * k, v[2] * k]
        elif name == "SET_FEED_RATE":
            feed = call.floats()[0] * k
        elif name == "SELECT_PLANE":
            plane = _PLANES.get(call.args[0], plane)
        elif name in ("STRAIGHT_TRAVERSE", "STRAIGHT_FEED"):
            v = call.floats()
            end = _add(to_machine(v[:3]), tlo)
            kind = "rapid" if name == "STRAIGHT_TRAVERSE" else "line"
            moves.append(Move(kind, call.n, pos, end, feed=None if kind == "rapid" else feed))
            pos = end
        elif name == "ARC_FEED":
            v = call.floats()
            ia, ib, ic = plane
            e = [0.0, 0.0, 0.0]
            e[ia], e[ib], e[ic] = v[0], v[1], v[5]
            # centre in the plane of the start: take start's axis coordinate (program units)
            c = list(to_program(pos))  # the centre lies in the plane of the start
            c[ia], c[ib] = v[2], v[3]
            end = _add(to_machine(e), tlo)
            cm = _add(to_machine(c), tlo)
            axis = [0.0, 0.0, 0.0]
            axis[ic] = 1.0
            cr, sr = math.cos(math.radians(rot)), math.sin(math.radians(rot))
            normal = (cr * axis[0] - sr * axis[1], sr * axis[0] + cr * axis[1], axis[2])
            moves.append(Move("arc", call.n, pos, end, cm, normal, int(v[4]), feed))
            pos = end
        elif name == "DWELL":
            moves.append(Move("dwell", call.n, pos, pos, seconds=call.floats()[0]))
    return moves


def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])
