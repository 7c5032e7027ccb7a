"""The vectorized fast path (orthopost/gcode/fast.py) against the general interpreter.

Differential tests: two independent implementations of the same semantics -
the general interpreter (per-block Python, itself differential-tested against
LinuxCNC's rs274) and the fast path (numpy, no per-line loop) - must build
identical Toolpaths on every program the fast path accepts: same arrays, same
dtypes, floats equal or within 1e-12 mm, same events, source and diagnostics.
The general interpreter is called with ``fast=False``.

Programs: the project's samples, bench/gen_hsm.py output, hypothesis-generated
programs of the subset, LinuxCNC's sample programs; and, for every reason the
fast path gives up, a program that triggers it (the general interpreter then
reads the file, so those programs must still interpret correctly).
"""

from __future__ import annotations

import atexit
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orthopost.gcode import GcodeOptions, interpret
from orthopost.gcode.fast import explain, try_fast
from tests.conftest import gen_hsm as load_gen_hsm

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = sorted((ROOT / "samples" / "programs").glob("*.ngc"))
NCFILES = Path("/usr/share/linuxcnc/ncfiles")

gen_hsm = load_gen_hsm()

@pytest.fixture(autouse=True)
def strict_fast_path(monkeypatch):
    """A bug in the fast path raises here instead of silently falling back."""
    import orthopost.gcode.fast as fast
    monkeypatch.setattr(fast, "STRICT", True)


FIELDS = ("kind", "start", "end", "center", "normal", "sweep", "feed", "inverse_time", "dwell",
          "line", "column", "path_mode", "blend_tolerance", "tool")


def differences(a, b) -> list[str]:
    """Every way Toolpath ``a`` differs from ``b`` (floats: beyond 1e-12)."""
    out = []
    if len(a) != len(b):
        return [f"{len(a)} segments vs {len(b)}"]
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        if x.dtype != y.dtype or x.shape != y.shape:
            out.append(f"{f}: {x.dtype}{x.shape} vs {y.dtype}{y.shape}")
            continue
        if x.dtype.kind == "f":
            same = (np.abs(x - y) <= 1e-12) | (np.isnan(x) & np.isnan(y))
        else:
            same = x == y
        if not same.all():
            i = int(np.flatnonzero(~same.reshape(len(x), -1).all(axis=1))[0])
            out.append(f"{f}[{i}] (line {int(b.line[i])}): {x[i]} vs {y[i]}")
    if a.events != b.events:
        out.append(f"events differ: {a.events[:4]} vs {b.events[:4]}")
    if a.diagnostics != b.diagnostics:
        out.append(f"diagnostics differ: {a.diagnostics[:2]} vs {b.diagnostics[:2]}")
    if a.source != b.source:
        out.append(f"source differs: {a.source} vs {b.source}")
    return out


def assert_same(text: str, name: str = "prog.ngc", options: GcodeOptions = GcodeOptions(),
                must_accept: bool = True):
    fast = try_fast(text, name, options)
    if fast is None:
        assert not must_accept, f"fast path refused: {explain(text, options)}"
        return None
    general = interpret(text, name, options, fast=False)
    assert all(d.code == "GC022" for d in general.diagnostics), general.diagnostics[:3]
    problems = differences(fast, general)
    assert not problems, problems
    # and interpret() itself now goes through the fast path, with the same result
    assert not differences(interpret(text, name, options), general)
    return fast


# -- programs on disk -----------------------------------------------------------

@pytest.mark.parametrize("path", SAMPLES, ids=[p.name for p in SAMPLES])
def test_samples(path):
    assert_same(path.read_text(), str(path), must_accept=False)


def test_samples_mostly_fast():
    accepted = [p.name for p in SAMPLES if try_fast(p.read_text(), str(p)) is not None]
    assert len(SAMPLES) == 0 or len(accepted) >= len(SAMPLES) // 2, accepted


@pytest.mark.parametrize("seed,inch,numbers", [(0, False, True), (1, True, True),
                                                (2, False, False), (3, True, False),
                                                (4, False, True)])
def test_generated_hsm(seed, inch, numbers):
    text = gen_hsm.generate(4000, seed=seed, inch=inch, line_numbers=numbers)
    tp = assert_same(text)
    kinds = set(np.unique(tp.kind).tolist())
    assert kinds == {0, 1, 2}, kinds  # rapids, lines and arcs all exercised
    assert (tp.normal[tp.kind == 2] != 0).sum(axis=0).min() > 0  # arcs in all three planes


@pytest.mark.rs274
def test_linuxcnc_samples():
    """LinuxCNC's sample programs that fall within the subset give identical toolpaths."""
    accepted = []
    for path in sorted(NCFILES.glob("*.ngc")):
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        if assert_same(text, str(path), must_accept=False) is not None:
            accepted.append(path.name)
    assert {"3dtest.ngc", "arcspiral.ngc"} <= set(accepted), accepted


@pytest.mark.rs274
def test_generated_against_rs274(tmp_path):
    """The fast path's toolpath of an HSM program matches rs274's moves (an outside oracle)."""
    from .diff import compare
    from .rs274 import run_rs274
    for inch in (False, True):
        text = gen_hsm.generate(1500, seed=7, inch=inch, line_numbers=False)
        tp = try_fast(text, "hsm.ngc")
        assert tp is not None
        assert compare(tp, run_rs274(text), inch=inch) == []


# -- exact semantics, each against a closed form written here ----------------------

def test_feed_before_units_on_the_same_line():
    # F on a G20 line is read in the units in force before it (mm): 100 mm/min
    tp = assert_same("G21 G1 X1 F10\nG20 F100 X1\nX2\nF100 Y1\nM2\n")
    assert tp.feed.tolist() == [10.0, 100.0, 100.0, 2540.0]
    assert tp.end[:, 0].tolist() == [1.0, 25.4, 50.8, 50.8]


def test_incremental_and_modal_lines():
    tp = assert_same("G91 G1 F100 X1 Y2\nX1\nZ-0.5\nG90 X0\nY7\n")
    assert tp.end.tolist() == [[1, 2, 0], [2, 2, 0], [2, 2, -0.5], [0, 2, -0.5], [0, 7, -0.5]]
    assert tp.column.tolist() == [5, 1, 1, 5, 1]


def test_arcs_ijk_r_full_circle():
    tp = assert_same("G17 G1 X10 Y0 F100\nG3 X0 Y10 I-10 J0\nG2 X10 Y0 R-10\n"
                     "G3 X10 Y0 I-10\nG18 G2 Z10 X0 K0 I-10 Y3\nM30\n")
    assert tp.sweep[1] == pytest.approx(math.pi / 2, abs=1e-12)
    # R < 0: the long way round (clockwise 270 degrees about (10, 10))
    assert tp.center[2].tolist() == pytest.approx([10.0, 10.0, 0.0], abs=1e-12)
    assert tp.sweep[2] == pytest.approx(-1.5 * math.pi, abs=1e-12)
    assert tp.sweep[3] == pytest.approx(2 * math.pi, abs=1e-12)  # start = end: a full turn
    assert tp.normal[4].tolist() == [0.0, 1.0, 0.0]
    assert tp.end[4].tolist() == [0.0, 3.0, 10.0]  # helix along Y


def test_absolute_arc_centres_and_events():
    tp = assert_same("%\n(header)\nN10 G21 G90 G90.1 G17\nS8000 M3 M8\nG0 X5 Y0\n"
                     "G2 X-5 Y0 I0 J0 F300 ; half\nM5 M9\nM2\n%\n")
    assert tp.center[1].tolist() == [0.0, 0.0, 0.0]
    ev = [(e.segment, e.line, e.kind, e.words) for e in tp.events]
    assert ev == [(0, 4, "spindle", "S8000"), (0, 4, "spindle", "M3 S8000"),
                  (0, 4, "coolant", "M8"), (2, 7, "spindle", "M5"), (2, 7, "coolant", "M9"),
                  (2, 8, "stop", "M2")]


def test_syntax_variants():
    tp = assert_same("g0x1y2 (c)z3\n  n5 G1 x-.5 F+2.5 ; tail (x)\n\tX1.\n(a;b) Y2\n")
    assert tp.end.tolist() == [[1, 2, 3], [-0.5, 2, 3], [1, 2, 3], [1, 2, 3]]
    assert tp.feed[1] == 2.5


# -- bail-outs: each reason, and the general interpreter still reads the file ------

BAIL = [
    ("G1 X#1 F10\n", "a character outside the subset", False),
    ("G1 X[1+2] F10\n", "a character outside the subset", False),
    ("o100 sub\no100 endsub\nG0 X1\n", "a blank inside a word, a letter without", False),
    ("O100 G0 X1\n", "a word letter outside", True),
    ("G0 X1 A5\n", "a word letter outside", True),
    ("G0 X1 X2\n", "a letter twice in a block", True),
    ("G0 G1 X1 F10\n", "two G codes of one modal group", True),
    ("G20 G21 G0 X1\n", "two G codes of one modal group", True),
    ("M3 M5 G0 X1\n", "two M codes of one modal group", True),
    ("G1.5 X1\n", "a G code outside the subset", True),
    ("G0 X1 L2\n", "a word letter outside", True),
    ("G4 P1 G0 X1\n", "a G4 dwell and a move in one block", False),
    ("G1 F10 X1\nG4 P1 X2\n", "a G4 dwell and a move in one block", False),
    ("G4\nG0 X1\n", "a G4 without a P word", True),
    ("G4 P-1\nG0 X1\n", "a negative P word", True),
    ("G0 X1 P2\n", "a P word with no code, or two codes, using it", True),
    ("G64 P0.1 G1 F10 X1\nG64 P0.1 G2 X3 R1\n", "a P word with no code, or two codes", False),
    ("G0 X1 Q1\n", "a Q word without G64", True),
    ("G61 Q1\nG0 X1\n", "a Q word without G64", True),
    ("T1.5 M6\nG0 X1\n", "a T or H word that is not a whole number", True),
    ("T1 M6\nG43 H-1\nG0 X1\n", "a T or H word that is not a whole number", True),
    ("G49 H1\nG0 X1\n", "an H word without G43", True),
    ("G0 X1 H1\n", "an H word without G43", True),
    ("T1 M6\nG43\nG0 X1\n", "a G43 for a tool not in the tool table", True),
    ("G43 H2 G0 X1\n", "a G43 for a tool not in the tool table", True),
    ("G1 F10 X1\nG2 X3 R1 P1.5\n", "an arc P word that is not a whole number", True),
    ("G1 F10 X1\nG2 X3 R1 P0\n", "an arc P word that is not a whole number", True),
    ("G43.1 Z1\nG0 X1\n", "a G code outside the subset", False),
    ("G30\nG0 X1\n", "a G code outside the subset", False),
    ("G28 G0 X1\n", "a G28 with a motion code in its block", True),
    ("G28 G80\nG0 X1\n", "a G28 with a motion code in its block", False),
    ("G53\nG0 X1\n", "a G53 without a move", True),
    ("G1 F10 X1\nG53 G2 X2 R1\n", "a G53 without G0/G1 or in G91", True),
    ("G91 G53 G0 X1\n", "a G53 without G0/G1 or in G91", True),
    ("M61 Q1\nG0 X1\n", "an M code outside the subset", True),
    ("G93 G1 X1 F1\n", "a G code outside the subset", False),
    ("G0 X1.2.3\n", "a number with two points", True),
    ("G0 X-\n", "a number with no digits", True),
    ("G0 X1-2\n", "a sign inside a number", True),
    ("G0 X 1\n", "a blank inside a word", False),
    ("G0 X1 (unclosed\n", "unbalanced or nested parentheses", True),
    ("G0 X1 (a (b) c)\n", "unbalanced or nested parentheses", True),
    ("G1 X1\n", "a feed move with no feed rate", True),
    ("G0 X1\nG80 X2\n", "axis words with G80", True),
    ("X1\n", "axis words without a motion mode", True),
    ("G1 F10 X1\nM2\nG0 X3\n", "words after the program end", True),
    ("(MSG, hello)\nG0 X1\n", "an active comment", True),
    ("(only a comment)\n", "no motion", True),
    ("G1 F10 X1\nG2 X4 Y0 I1 J0\n", "an arc end radius off the start radius", True),
    ("G1 F10 X1\nG2 X2 Y1 I1 J1\n", "a (nearly) zero-radius arc", True),
    ("G1 F10 X1\nG2 X3 R0.5\n", "an R arc too small for its chord", True),
    ("G1 F10 X1\nG2 X1 R1\n", "an R arc ending at its start", True),
    ("G1 F10 X1\nG2 X2 Y2 K1 I1\n", "an arc centre word off the plane", True),
    ("G1 F10 X1\nG2 X2 R1 I1\n", "an arc with both R and I/J/K", True),
    ("G1 F10 X1\nG2 X2\n", "an arc without R or centre words", True),
    ("G1 F-10 X1\n", "a negative F or S", True),
    ("G1 F10 X1 I5\n", "an I, J, K or R word on a block that is no arc", True),
    ("R2\nG0 X1\n", "an I, J, K or R word on a block that is no arc", True),
    ("N-5 G0 X1\n", "a signed N word", True),
    ("N.5 G0 X1\nM2\n", "an N word not followed by a digit", True),
    ("G0 X1 N5\n", "an N word that is not the first word", False),
    ("G0 X1\n%\nG0 X2\n", "words after the program end", True),
    ("G0 X1 %\n", "a '%' marker on a line with words", True),
    ("G0 X1\nX2\r\n", "a carriage return", True),
    ("(é)\nG0 X1\n", "non-ASCII text", False),
    ("G0 X" + "1" * 17 + "\n", "a number with no digits or more than 16", False),
]


@pytest.mark.parametrize("text,reason,general_complains", BAIL, ids=[b[1][:30] for b in BAIL])
def test_bail_out(text, reason, general_complains):
    assert try_fast(text) is None
    why = explain(text)
    assert why is not None and why.startswith(reason), why
    # interpret() falls back to the general interpreter: same result as forcing it
    general = interpret(text, fast=False)
    assert not differences(interpret(text), general)
    if general_complains:  # the program really has a problem: the general reports it
        assert any(d.code != "GC022" for d in general.diagnostics), text


def test_line_too_long_bails():
    text = "G0 X1 (" + "c" * 260 + ")\n"
    assert explain(text) == "a line longer than max_line_length"
    assert any(d.code == "GC010" for d in interpret(text, fast=False).diagnostics)


def test_bad_tool_table_bails(tmp_path):
    bad = tmp_path / "bad.tbl"
    bad.write_text("T1 P1 Zoops\n")
    opts = GcodeOptions(tool_table=str(bad))
    text = "G0 X1\nM2\n"
    assert any(d.code == "GC018" for d in interpret(text, options=opts).diagnostics)
    assert try_fast(text, options=opts) is None
    assert explain(text, opts) == "a tool table error"
    good = tmp_path / "good.tbl"
    good.write_text("T1 P1 Z0.5 D0.25 ;\n")
    assert_same(text, options=GcodeOptions(tool_table=str(good)))  # a table alone is no reason


# -- numbers: the SWAR parser against Python's float --------------------------------

number_text = st.builds(
    lambda sign, a, point, b: sign + a + point + b,
    st.sampled_from(["", "-", "+"]), st.text("0123456789", max_size=8),
    st.sampled_from(["", "."]), st.text("0123456789", max_size=8),
).filter(lambda s: any(c.isdigit() for c in s) and ("." in s or not s.endswith(tuple("+-"))))


@settings(max_examples=300, deadline=None)
@given(st.lists(number_text, min_size=1, max_size=40))
def test_numbers_parse_like_float(nums):
    from orthopost.gcode._fast_lex import Bail, tokenize
    text = "".join(f"X{s}\n" if "." in s or s.lstrip("+-") else "" for s in nums)
    valid = [s for s in nums if "." in s or s.lstrip("+-")]
    # a run without a point is only digits: valid as long as it has a digit
    try:
        w = tokenize(text)
    except Bail as exc:  # only for numbers of 16 digits or more
        assert any(len(s.lstrip("+-").replace(".", "")) > 15 for s in valid), exc
        return
    assert w.value.tolist() == [float(s) for s in valid]


# -- hypothesis-generated programs of the subset --------------------------------------

_PLANE = {17: (0, 1, 2, "IJ"), 18: (2, 0, 1, "KI"), 19: (1, 2, 0, "JK")}


def _num(v, nd):
    return f"{v:.{nd}f}"


#: The tool table of the generated programs with tools (mm): (x, y, z) offsets of T1..T4.
TOOL_OFFSETS = {1: (0.0, 0.0, 10.5), 2: (0.1, 0.0, -3.25), 3: (0.0, 0.0, 0.0),
                4: (0.0, -0.05, 25.4001)}
_TBL_DIR = tempfile.mkdtemp(prefix="orthopost-fast-")
atexit.register(shutil.rmtree, _TBL_DIR, True)
TOOL_TABLE = os.path.join(_TBL_DIR, "tools.tbl")
with open(TOOL_TABLE, "w") as _f:
    _f.write("".join(f"T{n} P{n} X{x} Y{y} Z{z} D3 ; tool {n}\n"
                     for n, (x, y, z) in TOOL_OFFSETS.items()))
TOOL_OPTIONS = GcodeOptions(tool_table=TOOL_TABLE)


@st.composite
def programs(draw, tools=False):
    """A program of the subset that the general interpreter accepts without a diagnostic.

    ``tools``: also tool changes (T, M6), tool length offsets (G43 H, G43, G49:
    the table is :data:`TOOL_TABLE`), G4 dwells, G64 P Q and multi-turn arcs (P).
    """
    inch = draw(st.booleans())
    k = 25.4 if inch else 1.0
    nd = 4
    lines = []
    if draw(st.booleans()):
        lines.append("%")
    lines.append(draw(st.sampled_from(["G17 G21 G90", "g21 g94 g40 g49 G80 G54 G61",
                                       "(setup) G64 G97 G98", "N1 G90.1 G90"])))
    lines.append("G20" if inch else "G21")
    pos = [0.0, 0.0, 0.0]  # program units
    plane = 17
    incr = False
    ijk_abs = False
    feed_set = False
    motion = None
    tlo = (0.0, 0.0, 0.0)  # tool length offset in force, mm
    in_spindle = 0

    def set_tlo(h):
        nonlocal tlo, pos
        new = TOOL_OFFSETS.get(h, (0.0, 0.0, 0.0))
        # the machine position stays: the program position moves by the offset change
        pos = [pos[a] + tlo[a] - new[a] for a in range(3)]
        tlo = new

    n_moves = draw(st.integers(1, 25))
    ops = ["line", "line", "rapid", "arc", "arc_r", "modal", "units", "dist", "plane", "ijk",
           "event", "comment", "feed"]
    if tools:
        ops += ["tool", "tool", "tlo", "dwell", "blend", "home", "g53"]
    for i in range(n_moves):
        op = draw(st.sampled_from(ops))
        pre = draw(st.sampled_from(["", "", f"N{10 * i + 10} ", f"n{i} "]))
        if op == "tool":
            t = draw(st.sampled_from([0, 1, 2, 3, 4]))
            form = draw(st.integers(0, 4))
            if form == 0:
                lines.append(pre + f"T{t} M6")
                in_spindle = t
            elif form == 1:
                lines.append(pre + f"T{t}")
                if draw(st.booleans()):
                    lines.append("M6")
                    in_spindle = t
            elif form == 2:
                lines.append(pre + f"T{t} M6 G43 H{t}")
                in_spindle = t
                set_tlo(t)
            elif form == 3:
                lines.append(pre + f"T{t} M6")
                lines.append("G43")
                in_spindle = t
                set_tlo(t)
            else:  # a tool change with its offset on the first move, CAM style
                lines.append(pre + f"T{t} M6")
                in_spindle = t
                set_tlo(t)
                z = round(draw(st.floats(5, 50)), 3)
                lines.append(f"G0 G43 H{t} Z{_num(z, 3)}")
                pos[2] = z * k if not incr else pos[2] + z * k
                motion = 0
            continue
        if op == "tlo":
            form = draw(st.integers(0, 2))
            if form == 0:
                h = draw(st.sampled_from([0, 1, 2, 3, 4]))
                lines.append(pre + f"G43 H{h}")
                set_tlo(h)
            elif form == 1:
                lines.append(pre + "G43")
                set_tlo(in_spindle)
            else:
                lines.append(pre + "G49")
                set_tlo(0)
            continue
        if op == "home":  # G28: machine 0 (nothing stores a position) on the axes it names
            form = draw(st.integers(0, 2))
            if form == 0:
                lines.append(pre + "G28")
                axes = [0, 1, 2]
            elif form == 1:  # CAM style
                lines.append(pre + ("G28 Z0" if incr else "G28 G91 Z0\nG90"))
                axes = [2]
            else:
                x, y = (round(draw(st.floats(-20, 20)), 3) for _ in range(2))
                lines.append(pre + f"G28 X{_num(x, 3)} Y{_num(y, 3)}")
                axes = [0, 1]
            for a in axes:
                pos[a] = 0.0 - tlo[a]
            continue
        if op == "g53":
            if incr:
                continue
            z = round(draw(st.floats(-5, 5)), 3)
            if draw(st.booleans()) or not feed_set:
                lines.append(pre + f"G53 G0 Z{_num(z, 3)}")
                motion = 0
            else:
                lines.append(pre + f"G53 G1 Z{_num(z, 3)}")
                motion = 1
            pos[2] = z * k - tlo[2]
            continue
        if op == "dwell":
            lines.append(pre + "G4 P" + draw(st.sampled_from(["0", "0.5", "1.25", "3"])))
            continue
        if op == "blend":
            lines.append(pre + draw(st.sampled_from(["G64 P0.01", "G64 P0.05 Q0.02", "G64",
                                                    "G61", "G61.1", "G64 Q0.1"])))
            continue
        if op == "units":
            inch = not inch
            k = 25.4 if inch else 1.0
            f = draw(st.sampled_from(["", " F100", " F0.5"]))
            feed_set = feed_set or bool(f)
            lines.append(pre + ("G20" if inch else "G21") + f)  # positions stay in mm
            continue
        if op == "dist":
            incr = not incr
            lines.append(pre + ("G91" if incr else "G90"))
            continue
        if op == "plane":
            plane = draw(st.sampled_from([17, 18, 19]))
            lines.append(pre + f"G{plane}")
            continue
        if op == "ijk":
            ijk_abs = not ijk_abs
            lines.append(pre + ("G90.1" if ijk_abs else "G91.1"))
            continue
        if op == "event":
            lines.append(pre + draw(st.sampled_from(["S1000 M3", "M5", "M8", "M9", "M7", "S250",
                                                    "M4 S10", "M0", "M48"])))
            continue
        if op == "comment":
            lines.append(draw(st.sampled_from(["(note)", "; note", "", "  ", "(a=1, b;2)"])))
            continue
        if op == "feed":
            lines.append(pre + "F" + _num(draw(st.floats(1, 5000)), 2))
            feed_set = True
            continue
        feed = ""
        if not feed_set and op != "rapid":
            feed = " F" + _num(draw(st.floats(1, 5000)), 1)
            feed_set = True
        cur_mm = [p for p in pos]
        if op in ("line", "rapid", "modal"):
            target = [round(draw(st.floats(-50, 50)), 3) for _ in range(3)]
            axes = draw(st.sets(st.sampled_from([0, 1, 2]), min_size=1))
            words = []
            new = list(cur_mm)
            for a in sorted(axes):
                v = target[a]
                new[a] = (cur_mm[a] + v * k) if incr else v * k
                words.append(f"{'XYZ'[a]}{_num(v, 3)}")
            if op == "modal" and motion in (0, 1):
                g = ""
            else:
                g = "G0 " if op == "rapid" else "G1 "
                motion = 0 if op == "rapid" else 1
            lines.append(pre + g + " ".join(words) + feed)
            pos = new
            continue
        # arcs: pick a centre and an end on the circle, in the plane's axes
        ia, ib, ic, letters = _PLANE[plane]
        r = draw(st.floats(0.5, 20))  # program units
        phi0 = draw(st.floats(-math.pi, math.pi))
        dphi = draw(st.floats(0.3, 2 * math.pi - 0.3))
        if op == "arc_r" and abs(dphi - math.pi) < 0.2:
            dphi = math.pi + 0.4
        ccw = draw(st.booleans())
        full = op == "arc" and draw(st.integers(0, 9)) == 0
        cur = [c / k for c in cur_mm]  # program units
        ca = cur[ia] - r * math.cos(phi0)
        cb = cur[ib] - r * math.sin(phi0)
        phi1 = phi0 + (dphi if ccw else -dphi)
        end = list(cur)
        if not full:
            end[ia] = round(ca + r * math.cos(phi1), nd)
            end[ib] = round(cb + r * math.sin(phi1), nd)
        if draw(st.booleans()):
            end[ic] = round(cur[ic] + draw(st.floats(-2, 2)), nd)
        words = ["G3" if ccw else "G2"]
        for a in range(3):
            if end[a] != cur[a] or (full and a == ia):
                v = end[a] - cur[a] if incr else end[a]
                words.append(f"{'XYZ'[a]}{_num(v, nd)}")
        if op == "arc_r":
            if end[ia] == cur[ia] and end[ib] == cur[ib]:
                continue
            words.append("R" + _num(r if dphi <= math.pi else -r, nd))
        else:
            oa, ob = (ca, cb) if ijk_abs else (ca - cur[ia], cb - cur[ib])
            words.append(f"{letters[0]}{_num(oa, nd)}")
            words.append(f"{letters[1]}{_num(ob, nd)}")
        if tools and draw(st.integers(0, 3)) == 0:
            words.append(f"P{draw(st.integers(1, 3))}")  # turns
        lines.append(pre + " ".join(words) + feed)
        motion = 2
        new_prog = list(end)
        # the interpreter keeps mm; with rounding of incremental words, re-derive from words
        pos = [new_prog[a] * k if (end[a] != cur[a] or (full and a == ia)) else cur_mm[a]
               for a in range(3)]
    lines.append(draw(st.sampled_from(["M2", "M30", "", "%"])))
    return "\n".join(lines) + draw(st.sampled_from(["\n", ""]))


def _check_generated(text, options=GcodeOptions()):
    general = interpret(text, fast=False, options=options)
    fast = try_fast(text, options=options)
    if fast is None:
        # only a program the general interpreter complains about, an arc within
        # rounding of a tolerance, or G91 moves under a tool length offset may be refused
        why = explain(text, options)
        assert any(d.code != "GC022" for d in general.diagnostics) \
            or why.startswith(("an arc", "an R arc", "no motion", "incremental (G91)")), why
        return None
    assert all(d.code == "GC022" for d in general.diagnostics)
    assert not differences(fast, general), differences(fast, general)
    return fast


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(programs())
def test_generated_programs(text):
    _check_generated(text)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(programs(tools=True))
def test_generated_programs_with_tools(text):
    """Tool changes, offsets, dwells, G64 P Q and P turns: both paths agree."""
    _check_generated(text, TOOL_OPTIONS)


# -- mutated programs: whatever the fast path accepts, it reads as the general does ------

_NOISE = list("GMXYZIJKRFSNPTgmxyz0123456789.-+ ()\n;%/#[]\tABO")


def mutated(text: str, edits) -> str:
    """``text`` with the (op, at, char) edits applied: insert, delete or replace a character."""
    s = list(text)
    for op, at, ch in edits:
        i = at % len(s)
        if op < 0.4:
            s.insert(i, ch)
        elif op < 0.7:
            del s[i]
        else:
            s[i] = ch
    return "".join(s)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10**6), st.lists(st.tuples(st.floats(0, 1), st.integers(0, 10**6),
                                                 st.sampled_from(_NOISE)), min_size=1,
                                       max_size=4))
def test_mutated_programs(seed, edits):
    text = mutated(gen_hsm.generate(30, seed=seed, inch=seed % 3 == 0, line_numbers=seed % 2 == 0),
                   edits)
    fast = try_fast(text)
    if fast is not None:
        assert not differences(fast, interpret(text, fast=False))


@pytest.mark.parametrize("word", ["0.", "-0.", "+0", ".5", "-.5", "00.00", "1234567.", "12345678.",
                                  "123456789.", ".123456789012345", "-999999999999999",
                                  "1.2345678901234"])
def test_number_edge_cases(word):
    from orthopost.gcode._fast_lex import tokenize
    assert tokenize(f"X{word} Y1\n").value.tolist() == [float(word), 1.0]


@pytest.mark.parametrize("word", [".", "-.", "+", "1..", "..1", ".1.", "1-", "1+2",
                                  "9999999999999999"])
def test_malformed_numbers_bail(word):
    from orthopost.gcode._fast_lex import Bail, tokenize
    with pytest.raises(Bail):
        tokenize(f"X{word} Y1\n")
