"""Generate HSM-style G-code programs (as CAM systems emit them) for benchmarks and tests.

The programs look like high-speed-machining finishing output: a header with
modal setup words, spindle and coolant on, then long runs of short G1 moves
written as modal coordinate-only lines (often only the axes that change),
G2/G3 arcs with IJK centres (mostly G17, some G18/G19 blocks, some helical),
R-word arcs (negative R beyond 180 degrees), occasional full circles,
occasional rapid retract / reposition / plunge, feed changes, comments and
N words.  Everything stays inside the fast path's subset (see
``orthopost/gcode/fast.py``) and inside rs274's accepted syntax, so the same
file feeds both interpreters and LinuxCNC's rs274.

With ``header=True`` (``--header``) the program starts as real CAM output
does: ``G64 P0.01`` blending, a tool change ``T1 M6``, ``S12000 M3``, a
``G4`` spindle-up dwell and the tool length offset on the first approach
(``G43 H1 Z..``), with a second tool change (``T2 M6``, ``G43 H2``) half way;
such a program needs a tool table with T1 and T2 (:func:`tool_table`).
Without it the output is unchanged (other benchmarks rely on it).

Usage::

    python bench/gen_hsm.py LINES OUT.ngc [--seed S] [--inch] [--no-line-numbers] [--header]
"""

from __future__ import annotations

import argparse
import math
import random

__all__ = ["generate", "tool_table", "write"]

_PLANES = {17: (0, 1, 2), 18: (2, 0, 1), 19: (1, 2, 0)}  # (first, second, normal axis)
_CENTRE_LETTERS = "IJK"
_AXES = "XYZ"


#: mm: the box the tool point's walk stays in.  Linear moves turn back at +-60 mm in X
#: and Y (as always); an arc, a helix's rise or a line's Z step that would leave this box
#: going outward is mirrored back in (the same shape, the same random draws), so that a
#: program of any length stays inside the default machine's error-free workspace: an
#: arc's points lie within 10 mm of its start, so every point is within |X|, |Y| <= 90,
#: |Z| <= 55 (Z <= 97.5 at the platform with the header's 42.5 mm tool offset), where
#: every point reaches and is well conditioned (measured on a 1 mm grid: stroke 158-381 of
#: 126.55-383.08 mm, psi 0.56-1.80 of 0.5-2, kappa <= 3.1 of 4).  The box is wide enough
#: that a program of a thousand lines rarely meets it (and keeps the text it had before)
ARC_XY = 80.0
Z_RANGE = (-45.0, 45.0)


def _leaves(a: float, b: float, bounds) -> bool:
    """Whether a move from coordinate ``a`` to ``b`` ends outside ``bounds`` (lo, hi)
    going outward."""
    lo, hi = bounds
    return (b > hi and b > a) or (b < lo and b < a)


def _arc_end(p, a1, a2, radius, phi0, sweep, ccw, full, nd):
    """(centre in a1, centre in a2, end point) of an arc from ``p`` starting at angle
    ``phi0`` on its circle (rad), sweeping ``sweep`` (rad) clockwise unless ``ccw``."""
    c1 = p[a1] - radius * math.cos(phi0)
    c2 = p[a2] - radius * math.sin(phi0)
    phi1 = phi0 + (sweep if ccw else -sweep)
    end = list(p)
    if not full:
        end[a1] = round(c1 + radius * math.cos(phi1), nd)
        end[a2] = round(c2 + radius * math.sin(phi1), nd)
    return c1, c2, end


def _fmt(v: float, nd: int) -> str:
    s = f"{v:.{nd}f}".rstrip("0")
    if s in ("-0.", "-"):
        s = "0."
    return s


class _Writer:
    """Collects the lines; with ``sink``, hands them over every ``FLUSH`` lines (so a
    10 M-line program never sits in memory whole)."""

    FLUSH = 65_536

    def __init__(self, rng: random.Random, nd: int, line_numbers: bool, sink=None):
        self.rng = rng
        self.nd = nd
        self.lines: list[str] = []
        self.count = 0  # lines so far, flushed ones included
        self.n = 0
        self.line_numbers = line_numbers
        self.sink = sink

    def add(self, text: str):
        self.lines.append(text)
        self.count += 1
        if self.sink is not None and len(self.lines) >= self.FLUSH:
            self.flush()

    def flush(self):
        if self.lines:
            self.sink("\n".join(self.lines) + "\n")
            self.lines = []

    def emit(self, text: str):
        if self.line_numbers and self.rng.random() < 0.9:
            self.n += 5
            text = f"N{self.n} {text}" if text else f"N{self.n}"
        self.add(text)


def tool_table(inch: bool = False) -> str:
    """Text of a LinuxCNC tool table with the tools of ``generate(..., header=True)``.

    Offsets are in inch when ``inch`` (rs274 reads tool tables as inch), else mm.
    """
    if inch:
        return "T1 P1 Z1.6732 D0.2362 ; 6 mm ball\nT2 P2 Z1.4665 D0.1181 ; 3 mm ball\n"
    return "T1 P1 Z42.5 D6 ; 6 mm ball\nT2 P2 Z37.25 D3 ; 3 mm ball\n"


def write(path, n_lines: int, **kwargs) -> None:
    """Write ``generate(n_lines, **kwargs)`` to ``path`` (ASCII) in pieces of
    ``_Writer.FLUSH`` lines: the same bytes, in memory that does not grow with ``n_lines``."""
    with open(path, "w", encoding="ascii") as fh:
        _generate(n_lines, sink=fh.write, **kwargs)


def generate(n_lines: int, seed: int = 0, inch: bool = False, line_numbers: bool = True,
             arcs: bool = True, other_planes: bool = True, header: bool = False) -> str:
    """Return an HSM-style program of about ``n_lines`` lines (str, ``\\n`` line ends).

    Parameters
    ----------
    n_lines : int
        Approximate number of lines (the header and footer come on top).
    seed : int
        Seed of the pseudo-random generator; the output is a pure function of the arguments.
    inch : bool
        Write a G20 program (coordinates in inch, 4 decimals) instead of G21 (mm, 3 decimals).
    line_numbers : bool
        Put N words on most lines.
    arcs, other_planes : bool
        Emit G2/G3 arcs; use the G18/G19 planes for some of them.
    header : bool
        Start with a tool change header (``G64 P0.01``, ``T1 M6``, ``S12000 M3``,
        ``G4 P1``, ``G43 H1 Z..``) and change to T2 half way (see :func:`tool_table`).
    """
    pieces: list[str] = []
    _generate(n_lines, seed, inch, line_numbers, arcs, other_planes, header, sink=pieces.append)
    return "".join(pieces)


def _generate(n_lines: int, seed: int = 0, inch: bool = False, line_numbers: bool = True,
              arcs: bool = True, other_planes: bool = True, header: bool = False, *, sink) -> None:
    """:func:`generate`'s body: hands the text to ``sink(str)`` in pieces of whole lines."""
    rng = random.Random(seed)
    nd = 4 if inch else 3
    unit = 1 / 25.4 if inch else 1.0
    w = _Writer(rng, nd, line_numbers, sink)
    f = lambda v: _fmt(v, nd)  # noqa: E731
    w.add("%")
    w.add(f"(HSM finishing, generated by bench/gen_hsm.py seed {seed})")
    w.add("(T1 D=6. CR=3. BALL END MILL)")
    w.emit(f"G90 G94 G17 {'G20' if inch else 'G21'}")
    p = [0.0, 0.0, 5.0 * unit]
    if header:
        w.emit(f"G64 P{f(0.01 * unit)}")
        w.emit("T1 M6")
        w.emit("S12000 M3")
        w.emit("G4 P1.")
        w.emit("M8")
        w.emit("G0 X0. Y0.")
        w.emit(f"G43 H1 Z{f(p[2])}")
    else:
        w.emit("S12000 M3")
        w.emit("M8")
        w.emit(f"G0 X0. Y0. Z{f(p[2])}")
    changed = not header
    plane = 17
    feed = 1500
    w.emit(f"G1 Z{f(-1 * unit)} F{feed}.")
    p[2] = round(-1 * unit, nd)
    heading = 0.0
    lim = 60.0 * unit
    box = ((-ARC_XY * unit, ARC_XY * unit),) * 2 + ((Z_RANGE[0] * unit, Z_RANGE[1] * unit),)
    motion = 1
    while w.count < n_lines:
        if not changed and w.count >= n_lines // 2:  # the second tool
            changed = True
            w.emit(f"G0 Z{f(5.0 * unit)}")
            w.emit("M5")
            w.emit("T2 M6")
            w.emit("S15000 M3")
            w.emit("G4 P1.")
            w.emit(f"G0 G43 H2 Z{f(5.0 * unit)}")
            w.emit(f"G1 Z{f(p[2])} F{feed}.")
            motion = 1
            continue
        r = rng.random()
        if r < 0.004:  # retract, reposition, plunge
            z_safe = 5.0 * unit
            w.emit(f"G0 Z{f(z_safe)}")
            p = [round(rng.uniform(-lim, lim), nd), round(rng.uniform(-lim, lim), nd), z_safe]
            w.emit(f"X{f(p[0])} Y{f(p[1])}")
            p[2] = round(rng.uniform(-5, 0) * unit, nd)
            w.emit(f"G1 Z{f(p[2])} F{rng.choice((300, 500, 800))}.")
            motion = 1
            continue
        if r < 0.008:
            w.add(f"(pass {w.count})")
            continue
        if r < 0.012:
            feed = rng.choice((800, 1200, 1500, 2000, 2500, 3000))
            w.emit(f"F{feed}.")
            continue
        if arcs and r < 0.09:
            new_plane = plane
            if other_planes and rng.random() < 0.05:
                new_plane = rng.choice((17, 18, 19))
            a1, a2, an = _PLANES[new_plane]
            radius = rng.uniform(0.5, 5.0) * unit
            phi0 = rng.uniform(-math.pi, math.pi)
            ccw = rng.random() < 0.5
            full = rng.random() < 0.02
            use_r = not full and rng.random() < 0.25
            if use_r:
                sweep = rng.choice((rng.uniform(0.2, 2.8), rng.uniform(3.5, 6.0)))
            else:
                sweep = 2 * math.pi if full else rng.uniform(0.05, 4.0)
            c1, c2, end = _arc_end(p, a1, a2, radius, phi0, sweep, ccw, full, nd)
            # keep the walk in the box: an arc whose end (a full circle's centre) leaves it
            # outward is mirrored across the axis it leaves by (same shape, turned back in)
            if _leaves(p[a1], c1 if full else end[a1], box[a1]):
                phi0, ccw = math.pi - phi0, not ccw
                c1, c2, end = _arc_end(p, a1, a2, radius, phi0, sweep, ccw, full, nd)
            if _leaves(p[a2], c2 if full else end[a2], box[a2]):
                phi0, ccw = -phi0, not ccw
                c1, c2, end = _arc_end(p, a1, a2, radius, phi0, sweep, ccw, full, nd)
            helix = rng.random() < 0.2
            if helix:
                rise = rng.uniform(-0.3, 0.3) * unit
                if _leaves(p[an], p[an] + rise, box[an]):
                    rise = -rise
                end[an] = round(p[an] + rise, nd)
            words = []
            if new_plane != plane:
                words.append(f"G{new_plane}")
                plane = new_plane
            words.append("G3" if ccw else "G2")
            for ax in range(3):
                if end[ax] != p[ax] or (full and ax == a1):
                    words.append(f"{_AXES[ax]}{f(end[ax])}")
            if use_r:
                rv = radius if sweep <= math.pi else -radius
                words.append(f"R{f(rv)}")
            else:
                words.append(f"{_CENTRE_LETTERS[a1]}{f(c1 - p[a1])}")
                words.append(f"{_CENTRE_LETTERS[a2]}{f(c2 - p[a2])}")
            w.emit(" ".join(words))
            p = end
            motion = 2
            continue
        # short linear move: 0.05 .. 0.5 mm, a slowly turning heading
        heading += rng.gauss(0.0, 0.3)
        step = rng.uniform(0.05, 0.5) * unit
        q = list(p)
        q[0] = round(p[0] + step * math.cos(heading), nd)
        q[1] = round(p[1] + step * math.sin(heading), nd)
        if rng.random() < 0.3:
            dz = rng.uniform(-0.05, 0.05) * unit
            q[2] = round(p[2] + (-dz if _leaves(p[2], p[2] + dz, box[2]) else dz), nd)
        if abs(q[0]) > lim or abs(q[1]) > lim:  # turn back at the edge of the +-lim square
            heading += math.pi
            continue
        if rng.random() < 0.15:  # a single-axis move
            ax = rng.randrange(2)
            q[ax] = p[ax]
        words = [] if motion == 1 else ["G1"]
        for ax in range(3):
            if q[ax] != p[ax]:
                words.append(f"{_AXES[ax]}{f(q[ax])}")
        if len(words) == (0 if motion == 1 else 1):
            continue
        w.emit(" ".join(words))
        motion = 1
        p = q
    w.emit(f"G0 Z{f(5.0 * unit)}")
    w.emit("M9")
    w.emit("M5")
    w.emit("M30")
    w.add("%")
    w.flush()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("lines", type=int)
    ap.add_argument("out")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--inch", action="store_true")
    ap.add_argument("--no-line-numbers", action="store_true")
    ap.add_argument("--header", action="store_true",
                    help="tool change header (T1 M6, G43 H1, S M3, G64 P0.01; needs tool_table())")
    a = ap.parse_args(argv)
    write(a.out, a.lines, seed=a.seed, inch=a.inch, line_numbers=not a.no_line_numbers,
          header=a.header)


if __name__ == "__main__":
    main()
