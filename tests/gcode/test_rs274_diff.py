"""Differential tests: orthopost's general interpreter against LinuxCNC's rs274.

Three sources of programs:

1. every motion-producing sample in /usr/share/linuxcnc/ncfiles that uses
   only supported features (eligibility is decided by :func:`unsupported`, a
   scan of the text that shares no code with the interpreter);
2. hand-written programs, one per feature of issue 3;
3. hypothesis-generated programs mixing the features.

Each is run through rs274 and through ``interpret(..., fast=False)``; segment
kinds, lines, end points, arc centres, sweeps and feeds must agree
(tests/gcode/diff.py), and a program rs274 rejects must be rejected at the
same line.
"""

from __future__ import annotations

import glob
import os
import re
import shutil

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orthopost.gcode import GcodeOptions, interpret

from .diff import compare
from .rs274 import machine_moves, run_rs274

pytestmark = pytest.mark.rs274

NCFILES = "/usr/share/linuxcnc/ncfiles"

#: Tool table given to both interpreters for the samples: tools 1..20 with
#: length 0.1*n inch (rs274 reads tool tables in inches).
TOOLS = "".join(f"T{n} P{n} Z{0.1 * n:.4f} D0.125 ;\n" for n in range(1, 21))

_UNSUPPORTED_RE = [
    (re.compile(r"g\s*0*5(\.\d)?(?![\d.])", re.I), "G5 splines"),
    (re.compile(r"g\s*0*[78](?![\d.])", re.I), "G7/G8 lathe modes"),
    (re.compile(r"g\s*33", re.I), "G33 spindle-synchronized motion"),
    (re.compile(r"g\s*38", re.I), "G38 probing"),
    (re.compile(r"g\s*4\s*[12](?![\d])", re.I), "G41/G42 cutter compensation"),
    (re.compile(r"g\s*7\s*[0-26](?![\d.])", re.I), "G70-G72/G76 lathe cycles"),
    (re.compile(r"g\s*88(?![\d.])", re.I), "G88 manual-retract cycle"),
    (re.compile(r"g\s*9\s*[56](?![\d.])", re.I), "G95/G96"),
    (re.compile(r"g\s*52", re.I), "G52"),
    (re.compile(r"g\s*1\s*[789]\s*\.\s*1", re.I), "UVW planes"),
    (re.compile(r"g\s*10\s*l\s*0*1(?![\d])|g\s*10\s*l\s*1[01]", re.I), "G10 L1/L10/L11 tool table"),
    (re.compile(r"m\s*(6[1-8]|7[0-3]|19|5[0-3]|1\d\d)(?![\d.])", re.I), "unsupported M code"),
    (re.compile(r"(?<![a-z<_#])[abcuvw]\s*[-+\d.#\[]", re.I), "rotary/UVW axis words"),
    (re.compile(r"[@^]"), "polar coordinates"),
]


def _strip_comments(text: str) -> str:
    text = re.sub(r"\([^)]*\)", "", text)
    return "\n".join(line.split(";", 1)[0] for line in text.splitlines())


def unsupported(text: str) -> list[str]:
    """Reasons why a program uses features orthopost does not support."""
    body = _strip_comments(text)
    body = re.sub(r"\b(sub|endsub|call|while|endwhile|do|if|elseif|else|endif|repeat|endrepeat|"
                  r"break|continue|return|abs|acos|asin|atan|cos|exp|fix|fup|ln|round|sin|sqrt|"
                  r"tan|exists|and|or|xor|mod|eq|ne|gt|ge|lt|le)\b", " ", body, flags=re.I)
    body = re.sub(r"#<[^>]*>", "#1", body)
    return sorted({why for rx, why in _UNSUPPORTED_RE if rx.search(body)})


def _samples():
    out = []
    for path in sorted(glob.glob(os.path.join(NCFILES, "**", "*.ngc"), recursive=True)):
        with open(path, encoding="utf-8", errors="replace") as f:
            text = f.read()
        out.append((os.path.relpath(path, NCFILES), text))
    return out


#: (empty without rs274: the module must import, its tests are then skipped by conftest)
SAMPLES = _samples() if os.path.isdir(NCFILES) and shutil.which("rs274") else []

#: Samples that use only supported words but hit a documented difference
#: (docs/gcode-dialect.md, "Differences from rs274").
KNOWN_DIFFERENCES = {
    "skeleton.ngc": "M6 with G43 in one block: rs274 (standalone) re-reads its position at "
                    "the tool change from its canon, which drops tool-offset changes made "
                    "since the last move, so its next move jumps by the tool length; "
                    "orthopost keeps the machine position continuous",
}

#: Motion-producing samples left out of the comparison, and why (the scan's verdict on
#: LinuxCNC 2.9's ncfiles; test_sample_eligibility checks the scan still says so).
EXCLUDED_SAMPLES = {
    "b-index.ngc": "rotary/UVW axis words",
    "comp-g1.ngc": "G41/G42 cutter compensation",
    "comp.ngc": "G41/G42 cutter compensation",
    "comp311.ngc": "G41/G42 cutter compensation",
    "comp311_2.ngc": "G41/G42 cutter compensation",
    "cone.ngc": "rotary/UVW axis words",
    "daisy.ngc": "rotary/UVW axis words",
    "g76.ngc": "G41/G42 cutter compensation, G70-G72/G76 lathe cycles",
    "gmoccapy_2_tools_with_cutter_radius_compensation.ngc": "G41/G42 cutter compensation",
    "gridprobe.ngc": "G38 probing",
    "hole-circle.ngc": "polar coordinates",
    "lathe-g76.ngc": "G41/G42 cutter compensation, G70-G72/G76 lathe cycles",
    "lathe_g70_71_demo.ngc": "G41/G42 cutter compensation, G70-G72/G76 lathe cycles, "
                             "rotary/UVW axis words",
    "lathe_g7x_face_boring.ngc": "G70-G72/G76 lathe cycles",
    "lathe_g7x_quadrants.ngc": "G70-G72/G76 lathe cycles",
    "lathe_pawn.ngc": "G7/G8 lathe modes",
    "lathecomp.ngc": "G41/G42 cutter compensation",
    "mmount.ngc": "G33 spindle-synchronized motion, G41/G42 cutter compensation",
    "offsets.ngc": "unsupported M code",
    "polar.ngc": "polar coordinates",
    "smartprobe.ngc": "G38 probing",
    "spiral.ngc": "polar coordinates",
    "systems.ngc": "G5 splines",
    "threading.ngc": "G33 spindle-synchronized motion",
    "tool-length-probe.ngc": "G38 probing",
    "toplevel.ngc": "unsupported M code",
    "useful-subroutines.ngc": "G41/G42 cutter compensation",
}


def _run_both(text, *, folder=None, tools=None, block_delete=False, files=None, inch=None):
    res = run_rs274(text, tool_table=tools, block_delete=block_delete, extra_files=files,
                    workdir=None)
    opts = GcodeOptions(block_delete=block_delete,
                        search_path=tuple(p for p in [folder] if p))
    if tools:
        import tempfile
        with tempfile.NamedTemporaryFile("w", suffix=".tbl", delete=False) as f:
            f.write(tools)
        opts = GcodeOptions(block_delete=block_delete, tool_table=f.name, tool_table_units="inch",
                            search_path=opts.search_path)
    tp = interpret(text, "program.ngc", opts, fast=False)
    if inch is None:
        inch = bool(re.search(r"g\s*20(?![\d.])", _strip_comments(text), re.I))
    return tp, res, inch


def _eligible_samples():
    out = []
    for name, text in SAMPLES:
        if unsupported(text) or name in KNOWN_DIFFERENCES:
            continue
        res = run_rs274(text, tool_table=TOOLS)
        if machine_moves(res.calls):
            out.append((name, text))
    return out


ELIGIBLE = _eligible_samples() if SAMPLES else []


@pytest.mark.skipif(not SAMPLES, reason="LinuxCNC sample programs not installed")
def test_sample_eligibility():
    """The scan excludes exactly the listed motion samples, for the listed reasons."""
    by_name = dict(SAMPLES)
    for name, why in EXCLUDED_SAMPLES.items():
        if name in by_name:
            assert ", ".join(unsupported(by_name[name])) == why, name
    eligible = {n for n, _ in ELIGIBLE}
    assert {"3D_Chips.ngc", "flowsnake.ngc", "arcspiral.ngc"} <= eligible
    for name, text in SAMPLES:
        if name in eligible or name in EXCLUDED_SAMPLES or name in KNOWN_DIFFERENCES:
            continue
        res = run_rs274(text, tool_table=TOOLS)
        assert not machine_moves(res.calls), (f"{name} produces motion but is neither compared "
                                              "nor listed as excluded")


@pytest.mark.parametrize("name,text", ELIGIBLE, ids=[n for n, _ in ELIGIBLE])
def test_linuxcnc_sample(name, text):
    folder = os.path.dirname(os.path.join(NCFILES, name))
    res = run_rs274(text, tool_table=TOOLS, workdir=None)
    tp, _, inch = _run_both(text, folder=folder, tools=TOOLS)
    problems = compare(tp, res, inch=inch)
    assert not problems, "\n".join(problems)


def test_enough_samples_are_compared():
    # the installed LinuxCNC ships ~10 plain-motion samples that use only supported words
    assert len(ELIGIBLE) >= 8, [n for n, _ in ELIGIBLE]


# -- hand-written programs, one feature each -----------------------------------------

FEATURES = {
    "lines_units_modes": "G21 G90 F100\nG1 X10 Y5\nG91 X1 Y1\nG90 G20 G1 X1\nG21 G0 Z3\nM2",
    "arcs_ijk_planes": "G0 X10\nG3 X0 Y10 I-10 J0 F200\nG18 G2 X10 Z0 I10 K0\n"
                       "G19 G3 Y0 Z10 J-10 K0\nG17 G2 X10 Y0 I0 J-10 Z-3\nM2",
    "arcs_r_negative_full_multiturn": "G1 F100\nG2 X10 Y0 R5\nG3 X0 Y0 R-5\nG2 X0 Y0 I5 J0\n"
                                      "G3 X0 Y0 I5 J0 P3 Z-2\nG90.1 G2 X10 Y0 I5 J0\nG91.1\nM2",
    "arc_radius_mismatch": "G1 F100 X1\nG2 X10 Y0 I5.03 J0\nM2",
    "arc_within_tolerance": "G1 F100\nG2 X10 Y0 I5.01 J0\nM2",
    "inch_arc_tolerance": "G20 G1 F10\nG2 X1 Y0 I0.501 J0\nG2 X0 Y0 I-0.5 J0.004\nM2",
    "dwell_and_spindle": "S1000 M3\nG4 P0.5\nM8\nG1 X1 F10\nM5 M9\nM2",
    "modal_motion_only_coordinates": "G1 F300\nX1\nY2\nG0\nZ3\nG2 X1 Y4 R2\nX3 Y2 R2\nM2",
    "inverse_time": "G93 G1 X10 F2\nG2 X20 I5 F1\nG94 F100 G1 X0\nM2",
    "inverse_time_zero_length": "G93 G1 X10 F2\nG1 X10 F5\nG20 G1 X1 F1\nG1 X1 F3\nM2",
    "inverse_time_needs_f": "G93 G1 X10 F2\nG1 X20\nM2",
    "path_control": "G64 P0.1 Q0.2\nG1 X1 F100\nG61\nX2\nG61.1\nX3\nM2",
    "work_offsets": "G10 L2 P1 X10 Y20 Z30\nG0 X1 Y1 Z1\nG10 L2 P2 X-5\nG55 G0 X0\n"
                    "G10 L20 P1 X0 Y0\nG54 G0 X1 Y1\nG59.3 G0 X2\nM2",
    "xy_rotation": "G0 X5 Y5\nG10 L2 P1 X1 Y2 R30\nG0 X10 Y0\nG92 X0 Y0\nG0 X1\nG92.1\n"
                   "G0 X1 Y1\nG18 G2 X3 Z0 I1 K0 F100\nG55\nG0 X1\nG54 G0 X2\nG17 G3 X5 Y5 R4\n"
                   "G19 G91 G3 Y2 Z2 J1 K1 F10\nG90 G17 G81 X1 Y1 Z-1 R1\nG80\nG28.1\nG0 X9\n"
                   "G28\nG10 L2 P0 R-45 X0\nG0 X1 Y2\nG91 G2 X1 Y1 I1 J0\nG90 G53 G0 X1\n"
                   "G92 X1 Y1\nG30.1\nG0 X0\nG30\nM2",
    "g92_family": "G0 X5 Y5\nG92 X0 Y0\nG0 X1\nG92.2\nG0 X1\nG92.3\nG0 X2\nG92.1\nG0 X3\nM2",
    "g53_and_home": "G0 X1 Y2 Z3\nG28.1\nG0 X5\nG43.1 Z2\nG28\nG0 X0 Y0 Z0\nG53 G0 X1 Y1 Z1\n"
                    "G28 Z4\nG49\nG30.1\nG0 X9\nG30 X8\nM2",
    "tool_length": "T1 M6\nG43 H1\nG0 Z0\nG43\nG0 X1\nT2 M6\nG43 H2\nG0 X2\nG43.2 H1\nG0 X3\n"
                   "G49\nG0 X4\nM2",
    "canned_g81_g82": "G0 Z2\nG81 X1 Y1 Z-1 R1 F10\nX3\nG91 G81 X1 Y1 Z-1 R0 L3\n"
                      "G90 G98 G82 X0 Z-2 R1 P0.5\nG80\nG0 Z0.5\nG99 G81 X1 R1 Z0\nM2",
    "canned_peck": "G0 Z5\nG83 X1 Y1 Z-3 R1 Q0.7 F10\nG73 X2 Z-2.5 R0.5 Q1\nG80\nG91 G0 X1\n"
                   "G83 X1 Z-2 R-1 Q0.5 L2\nM2",
    "canned_boring": "S100 M3\nG0 Z5\nG85 X1 Y1 Z-3 R1 F10\nG86 X2 Z-2 R1 P1\nG89 X3 Z-2 R1 P1\n"
                     "G87 X4 Y4 Z-2 R1 I1 J0 K-1\nG80\nM2",
    "canned_tapping": "G0 Z5\nS100 M3\nG84 X1 Y1 Z-2 R1 F10 P0.5\nX2\nG80\nM4\n"
                      "G99 G74 X2 Z-1 R1\nG91 G74 X1 Z-1 R0\nG90 G80 M3\nG91 G84 X1 Z-1 R0 L2\n"
                      "G90 G80\nG74 X0 Z-1 R1\nM2",
    "canned_switch_needs_r": "G0 Z5\nG81 X1 Y1 Z-1 R1 F10\nG82 X2 P1 R2 Z-1\nG83 X3 Q1\nM2",
    "canned_g87_planes": "S10 M3\nG0 Z5\nG18 G87 X1 Y-1 Z1 R1 I0.5 J-2 K0.5 F10\n"
                         "G19 G87 X-1 Y1 Z1 R1 I-2 J0.5 K0.5\n"
                         "G17 G91 G87 X1 Y1 Z-1 R1 I0.5 J0.3 K0.5\nM2",
    "canned_planes": "G0 X5 Y5 Z5\nG18 G81 X1 Z1 Y-1 R1 F10\nG19 G81 Y2 Z2 X-1 R2\nG17\nM2",
    "canned_errors": "G0 Z2\nG81 X1 Y1 Z3 R1 F10\nM2",
    "parameters_expressions": "#1=5\n#<abc>=[#1*2]\nG1 X#<abc> Y[sin[30]*2] Z[2**3 mod 5] "
                              "F[abs[-100]]\nG1 X[atan[1]/[1]] Y[sqrt[16]+fix[2.7]+fup[2.1]]\n"
                              "G1 X[round[2.5]] Y[exp[0]+ln[1]] Z[-[1+2]*3]\n"
                              "#2=[1 eq 1.00001] #3=[3 gt 2 and 1 lt 0]\nG1 X#2 Y#3\n"
                              "G1 X[10/4] Y[-7 mod 3] Z[acos[0]+asin[1]]\nM2",
    "control_flow": "#1=5\no1 while [#1 gt 0]\n#1=[#1-1]\nG91 G1 X1 F100\no1 endwhile\n"
                    "o2 repeat [3]\nG0 Y1\no2 endrepeat\nG90\no3 if [#1 eq 0]\nG0 X0\n"
                    "o3 elseif [1]\nG0 X5\no3 else\nG0 X9\no3 endif\n#4=0\n"
                    "o5 while [#4 lt 10]\n#4=[#4+1]\no6 if [#4 eq 2]\no5 continue\no6 endif\n"
                    "G0 Z#4\no7 if [#4 gt 3]\no5 break\no7 endif\no5 endwhile\nM2",
    "subroutines": "o<square> sub\nG91 G1 X#1 F100\nY#1\nX-#1\nY-#1\nG90\no<square> return\n"
                   "o<square> endsub\no100 sub\no<square> call [#1*2]\no100 endsub\n"
                   "o<square> call [2]\no100 call [3]\n#<_r>=1\nG0 X#<_r>\nM2",
    "syntax": "% \nn10 g 1 x 1 0 f 1 0 0 (comment)\nN20 G1 Y-1.5 ; comment\n"
              "(MSG, hello world)\nG1X.5Y+2.\n/G0 X100\n%\nG0 X77",
    "n_words_before_o_words": "N10 o100 sub\nN20 G0 X#1\nN30 o100 endsub\nN40 o100 call [3]\n"
                              "N50 M2",
    "two_codes_one_group": "G1 F100 X1\nG0 G1 X2\nM2",
    "repeated_word": "G1 F100 X1 X2\nM2",
    "g1_no_feed": "G1 X1\nM2",
    "axis_words_g80": "G80 X1\nM2",
    "unknown_g": "G1 F100 X1\nG66 X2\nM2",
    "r_too_small": "G1 F100\nG2 X10 Y0 R4\nM2",
    "k_in_xy_plane": "G1 F100 X1\nG2 X1 I5 K2\nM2",
    "undefined_named": "G1 F100 X#<nope>\nM2",
    "division_by_zero": "G1 F100 X[1/0]\nM2",
    "duplicate_label": "o1 if [1]\nG0 X1\no1 endif\no1 if [1]\nG0 X2\no1 endif\nM2",
}


#: Words that need a code to use them (rs274's checks): accepted and rejected cases.
STRAY_WORDS = [
    "G1 X1 R2 F100\nM2", "G0 X1 P1\nM2", "G1 X1 Q1 F1\nM2", "G1 X1 L1 F1\nM2",
    "G1 X1 I1 F1\nM2", "H1\nM2", "G0 X1 K1\nM2", "G81 X1 Z-1 R1 F10\nR2\nM2",
    "G81 X1 Z-1 R1 F10 P1\nM2", "G83 X1 Z-1 R1 F10 Q0.5 P1\nM2", "G64 Q1\nM2",
    "G2 X1 I0.5 L2 F10\nM2", "G10 L20 P1 X1 Q1\nM2", "G1 F10 X1 H1\nM2", "G28 P1\nM2",
    "G73 X1 Z-1 R1 Q1 F10 P1\nM2", "G74 X1 Z-1 R1 F10 L2\nM2",
    "G84 X1 Z-1 R1 F10 L2 S100 M3\nM2", "S100 M4\nG74 X1 Z-1 R1 F10 P1\nM2",
    "G0 X1\nG10 L2 P1 I1\nM2", "G43.2 H1\nM2", "G87 X1 Z-1 R1 F10 I1 J1 K1 L2 S1 M3\nM2",
    "G0 X1\nG4 P1 X2\nM2", "G0 X1\nG10 L2 P1 K1\nM2", "G43 H1 X1 F1\nM2",
]


@pytest.mark.parametrize("text", STRAY_WORDS)
def test_word_users(text):
    tp, res, inch = _run_both(text, tools=TOOLS)
    problems = compare(tp, res, inch=inch)
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("name", sorted(FEATURES))
def test_feature_program(name):
    tp, res, inch = _run_both(FEATURES[name], tools=TOOLS)
    problems = compare(tp, res, inch=inch)
    assert not problems, "\n".join(problems)


def test_block_delete_switch():
    text = "G0 X1\n/G0 Y2\nG0 Z3\nM2"
    for on in (False, True):
        tp, res, inch = _run_both(text, block_delete=on)
        assert not compare(tp, res, inch=inch)
        assert len(tp) == (2 if on else 3)


def test_subroutine_from_search_path(tmp_path):
    sub = "o<plunge> sub\nG1 Z-#1 F50\nG0 Z1\no<plunge> endsub\n"
    (tmp_path / "plunge.ngc").write_text(sub)
    text = "G0 X1\no<plunge> call [2]\nG0 X2\no<plunge> call [3]\nM2"
    res = run_rs274(text, workdir=str(tmp_path))
    tp = interpret(text, "program.ngc", GcodeOptions(search_path=(str(tmp_path),)), fast=False)
    # segments of a file subroutine report the line of the call in the main file
    moves = machine_moves(res.calls)
    assert res.ok and len(moves) == len(tp) == 6
    for m, end, line in zip(moves, tp.end, tp.line):
        assert max(abs(a - b) for a, b in zip(m.end, end)) < 2e-4
    assert list(tp.line) == [1, 2, 2, 3, 4, 4]


# -- generated programs ----------------------------------------------------------------

_num = st.integers(-400, 400).map(lambda i: i / 10)
_pos = st.integers(1, 300).map(lambda i: i / 10)


_PLANE = {"G17": ("XYZ", "IJ"), "G18": ("ZXY", "KI"), "G19": ("YZX", "JK")}


def _r(x):
    return round(x, 4)


@st.composite
def _arc(draw):
    """A valid arc: G91 end offset computed from a centre offset and a sweep."""
    import math
    plane = draw(st.sampled_from(sorted(_PLANE)))
    (a, b, c), (ia, ib) = _PLANE[plane]
    ci, cj = draw(_num), draw(_num)
    if abs(ci) + abs(cj) < 0.5:
        ci = 1.0
    th = draw(st.integers(-350, 350)) * math.pi / 180
    # start at the origin of the offsets: centre (ci, cj); end = centre + Rot(th)(-c)
    ex = ci + (-ci * math.cos(th) + cj * math.sin(th))
    ey = cj + (-ci * math.sin(th) - cj * math.cos(th))
    code = draw(st.sampled_from(["G2", "G3"]))
    helix = f" {c}{draw(_num)}" if draw(st.booleans()) else ""
    turns = f" P{draw(st.integers(1, 3))}" if draw(st.booleans()) else ""
    if draw(st.booleans()):  # R form (not for full circles)
        r = math.hypot(ci, cj) * draw(st.sampled_from([1, -1]))
        if math.hypot(ex, ey) < 1e-3:
            return f"{plane} G91 {code} {a}{_r(ex)} {b}{_r(ey)} {ia}{_r(ci)} {ib}{_r(cj)}\nG90"
        return f"{plane} G91 {code} {a}{_r(ex)} {b}{_r(ey)}{helix} R{_r(r)} F120\nG90"
    return (f"{plane} G91 {code} {a}{_r(ex)} {b}{_r(ey)}{helix} {ia}{_r(ci)} {ib}{_r(cj)}"
            f"{turns} F150\nG90")


@st.composite
def _block(draw):
    kind = draw(st.sampled_from(["g0", "g1", "arc", "arc", "arc", "mode", "offset", "cycle",
                                 "cycle", "param", "dwell", "tlo", "coords", "expr", "flow",
                                 "flow"]))
    axes = draw(st.lists(st.sampled_from("XYZ"), min_size=1, max_size=3, unique=True))
    words = " ".join(f"{a}{draw(_num)}" for a in axes)
    if kind == "g0":
        return f"G0 {words}"
    if kind == "g1":
        return f"G1 {words} F{draw(_pos) * 10:g}"
    if kind == "arc":
        return draw(_arc())
    if kind == "coords":
        return words  # coordinates only: the modal motion mode applies
    if kind == "mode":
        return draw(st.sampled_from(["G90", "G91", "G20", "G21", "G93", "G94 F100", "G61",
                                     "G64 P0.01", "G64", "G61.1", "G90.1\nG91.1", "G98", "G99",
                                     "G80", "G17", "G18", "G19"]))
    if kind == "offset":
        return draw(st.sampled_from([f"G92 {words}", "G92.1", "G92.2", "G92.3",
                                     f"G10 L2 P1 {words}", f"G10 L20 P2 {words}",
                                     f"G10 L2 P0 {words}", "G54", "G55", "G59.1",
                                     f"G53 G0 {words}", f"G53 G1 {words} F200", "G28.1", "G28",
                                     f"G30 {words}", "G30.1", f"G28 {words}"]))
    if kind == "cycle":
        code = draw(st.sampled_from(["G81", "G82 P0.2", "G83 Q0.5", "G73 Q0.7", "G85",
                                     "G89 P0.1", "G86 P0.3", "G87 I0.5 J0.2 K-0.5", "G84",
                                     "G84 P0.2"]))
        plane = draw(st.sampled_from(sorted(_PLANE)))
        (a, b, c), _ = _PLANE[plane]
        bottom = -draw(_pos)
        above = draw(_pos)
        inc = draw(st.booleans())
        mode = "G91" if inc else "G90"
        r = above if inc else _r(bottom + above)
        ret = draw(st.sampled_from(["G98", "G99"]))
        return (f"G94 F100 S500 M3\n{plane} {mode} {ret} {code} {a}{draw(_num)} {b}{draw(_num)} "
                f"{c}{bottom} R{r} L{draw(st.integers(1, 3))}\n{a}{draw(_num)}\nG80 G90")
    if kind == "param":
        return f"#{draw(st.integers(1, 5))}=[{draw(_num)}*2] G0 X[#1+1]"
    if kind == "expr":
        e = draw(st.sampled_from(["[#1*2+sin[30]]", "[cos[#2]*3]", "[abs[#3]-1]",
                                  "[#4 mod 3]", "[2**2/4]", "[atan[#1]/[2]/10]", "[fix[#2/3]]",
                                  "[sqrt[abs[#5]]]", "[#1 gt #2]", "[round[#3]+fup[0.2]]"]))
        return f"G1 {draw(st.sampled_from('XYZ'))}{e} F[100+#1*0]"
    if kind == "flow":
        n = draw(st.integers(100, 999))
        body = f"G91 G1 {draw(st.sampled_from('XYZ'))}{draw(_num)} F100\nG90"
        return draw(st.sampled_from([
            f"o{n} repeat [{draw(st.integers(0, 3))}]\n{body}\no{n} endrepeat",
            f"#6={draw(st.integers(0, 3))}\no{n} while [#6 gt 0]\n#6=[#6-1]\n{body}\n"
            f"o{n} endwhile",
            f"o{n} if [#1 gt {draw(_num)}]\n{body}\no{n} elseif [#2 lt 0]\nG0 X1\n"
            f"o{n} else\nG0 Y1\no{n} endif",
            f"o{n} sub\n{body}\nG0 Z#1\no{n} endsub\no{n} call [{draw(_num)}]",
        ]))
    if kind == "dwell":
        return f"G4 P{draw(_pos)}"
    # (no M6 here: rs274 standalone re-reads its position at M6 and drops offset changes made
    # since the last move; see KNOWN_DIFFERENCES)
    return draw(st.sampled_from(["G43 H1", "G43 H2", "G49", f"G43.1 Z{draw(_num)}", "G43.2 H3"]))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(["G21 G90 G17 G94 F100", "G20 G90 G17 G94 F10"]),
       st.lists(_block(), min_size=1, max_size=14))
def test_generated_programs(head, blocks):
    text = head + "\n" + "\n".join(blocks) + "\nM2"
    if re.search(r"G1[89] G9[01] G9[89] G[78]4", text):
        return  # G74/G84 outside G17: rs274 swaps axes there, orthopost refuses (documented)
    tp, res, inch = _run_both(text, tools=TOOLS, inch=False)
    # mixed-unit programs: compare within the inch tolerance if G20 appears anywhere
    inch = "G20" in text
    problems = compare(tp, res, inch=inch)
    assert not problems, text + "\n" + "\n".join(problems)
