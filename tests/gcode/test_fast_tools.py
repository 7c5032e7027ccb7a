"""The fast path on tool changes, tool length offsets, dwells, G64 P Q and P-turn arcs.

Both paths must build identical Toolpaths (``assert_same`` of test_fast.py:
every array and dtype, events, source, diagnostics); the expected values of
each hand-written program are closed forms written here (offsets from the
tool table in the test, positions as the general interpreter's documented
``(m - o) + o`` round trip through program coordinates).  rs274 is the
outside oracle of a generated CAM-style program with a tool-change header.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orthopost.gcode import GcodeOptions, interpret
from orthopost.gcode.fast import explain, try_fast

from .test_fast import (
    NCFILES,
    TOOL_OFFSETS,
    TOOL_OPTIONS,
    assert_same,
    differences,
    gen_hsm,
    mutated,
)

Z1, Z2 = TOOL_OFFSETS[1][2], TOOL_OFFSETS[2][2]  # 10.5, -3.25 mm
X2 = TOOL_OFFSETS[2][0]  # 0.1 mm


@pytest.fixture(autouse=True)
def strict_fast_path(monkeypatch):
    import orthopost.gcode.fast as fast
    monkeypatch.setattr(fast, "STRICT", True)


def same(text, options=TOOL_OPTIONS):
    return assert_same(text, options=options)


def test_cam_header_tool_and_offset():
    tp = same("%\n(T1 D=6)\nG90 G94 G17 G21\nT1 M6\nS12000 M3\nG0 X10 Y5\nG43 H1 Z15\n"
              "G1 Z-1 F500\nX20\nG0 Z15\nM5\nM30\n%\n")
    assert tp.tool.tolist() == [1] * 5
    assert tp.end[:, 2].tolist() == [0.0, 15 + Z1, -1 + Z1, (-1 + Z1 - Z1) + Z1, 15 + Z1]
    ev = [(e.segment, e.line, e.kind, e.words) for e in tp.events]
    assert ev == [(0, 4, "tool", "T1"), (0, 4, "tool", "T1 M6"), (0, 5, "spindle", "S12000"),
                  (0, 5, "spindle", "M3 S12000"), (5, 11, "spindle", "M5"),
                  (5, 12, "stop", "M30")]


def test_offset_round_trip_of_absent_axes():
    # an axis the block does not name goes through program coordinates: (m - o) + o
    z = 1.1 + Z1
    tp = same("T1 M6 G43 H1\nG0 Z1.1\nT2 M6\nG43\nX1\nY2\nG43 H0\nX3\nG49\nY4\nM2\n")
    want_z = [z, (z - Z2) + Z2, (((z - Z2) + Z2) - Z2) + Z2]
    assert tp.end[:3, 2].tolist() == want_z
    assert tp.end[1, 0] == 1.0 + X2  # T2 also has an X offset
    assert tp.end[2, 0] == ((1.0 + X2) - X2) + X2
    assert tp.end[3].tolist() == [3.0, 2.0, want_z[-1]]  # H0: no offset, machine = program
    assert tp.tool.tolist() == [1, 2, 2, 2, 2]


def test_g43_without_h_uses_the_tool_changed_in_the_same_block():
    tp = same("T1\nT2 M6 G43\nG0 Z0\nM2\n")
    assert tp.end[0].tolist() == [(0.0 - X2) + X2, 0.0, Z2]  # X stays
    assert [e.words for e in tp.events] == ["T1", "T2", "T2 M6", "M2"]


def test_dwells():
    tp = same("G64 P0.02\nG0 X1\nG4 P1.5\nG61 G4 P2\nT1 M6 G43 H1 G4 P0.25\nG1 Y1 F10\nM2\n")
    dw = tp.kind == 3
    assert dw.tolist() == [False, True, True, True, False]
    assert tp.dwell.tolist() == [0.0, 1.5, 2.0, 0.25, 0.0]
    assert (tp.start[dw] == tp.end[dw]).all() and (tp.end[dw] == [1.0, 0.0, 0.0]).all()
    assert np.isnan(tp.feed[dw]).all()
    assert tp.column.tolist()[1:4] == [1, 5, 14]  # the G4 word
    # a dwell (step 8) sees the path mode before its block's G61 (step 14), and the new tool
    assert tp.path_mode.tolist() == [2, 2, 2, 0, 0]
    assert tp.blend_tolerance[:3].tolist() == [0.02] * 3
    assert tp.tool.tolist() == [0, 0, 0, 1, 1]
    assert tp.end[4].tolist() == [1.0, 1.0, (0.0 - Z1) + Z1]


def test_blend_tolerance_units():
    tp = same("G20 G64 P0.001 Q0.002\nG1 X1 F10\nG21\nG64\nX2\nG64 P0.05\nX3\nG61.1\nX4\nM2\n")
    bt = tp.blend_tolerance
    assert bt[0] == 0.001 * 25.4 and np.isnan(bt[1]) and bt[2] == 0.05 and np.isnan(bt[3])
    assert tp.path_mode.tolist() == [2, 2, 2, 1]


def test_p_turn_arcs():
    tp = same("G1 X0 Y0 F100\nG2 X10 Y0 I5 J0 P3\nG3 X10 Y0 I-5 P2\nG3 X0 Y0 R5 P2\n"
              "G18 G2 X0 Z0 I-5 K0 P4\nM2\n")
    assert tp.sweep[1] == pytest.approx(-math.pi - 4 * math.pi, abs=1e-12)
    assert tp.sweep[2] == pytest.approx(4 * math.pi, abs=1e-12)  # full circle, two turns
    assert tp.sweep[3] == pytest.approx(math.pi + 2 * math.pi, abs=1e-12)
    assert tp.center[4].tolist() == pytest.approx([-5.0, 0.0, 0.0], abs=1e-12)
    assert tp.sweep[4] == pytest.approx(-8 * math.pi, abs=1e-12)


def test_arcs_under_an_offset():
    # G18: Z is in the plane, so the centre and the sweep go through program coordinates
    tp = same("T1 M6 G43 H1\nG18 G0 X0 Y0 Z0\nG2 X10 Z0 I5 K0 F100\nG3 X10 Z0 K5 P2\n"
              "G17 G2 X20 Y0 I5 J0 Z-2\nM2\n")
    assert tp.center[1].tolist() == [5.0, 0.0, Z1]
    assert tp.sweep[1] == pytest.approx(-math.pi, abs=1e-12)
    assert tp.center[2].tolist() == [10.0, 0.0, 5.0 + Z1]
    assert tp.sweep[2] == pytest.approx(4 * math.pi, abs=1e-12)
    assert tp.end[3].tolist() == [20.0, 0.0, -2.0 + Z1]
    assert tp.center[3].tolist() == [15.0, 0.0, (Z1 - Z1) + Z1]


def test_incremental_moves_under_an_offset():
    # G91 under an offset: ((m - o) + v) + o, move by move; an absent axis (m - o) + o
    tp = same("T1 M6 G43 H1\nG0 Z1.1\nG91 G1 Z0.1 F100\nZ0.1\nX1\nG4 P1\nZ-0.3\n"
              "G2 X2 I1 J0\nG90 G1 X0\nM2\n")
    z = 1.1 + Z1
    want = [z]
    for v in (0.1, 0.1, None, None, -0.3, None, None):
        if v is None:
            want.append(want[-1] if len(want) == 4 else (want[-1] - Z1) + Z1)  # 4: the dwell
        else:
            want.append(((want[-1] - Z1) + v) + Z1)
    assert tp.end[:, 2].tolist() == want
    assert tp.center[6].tolist() == [2.0, 0.0, (want[5] - Z1) + Z1]


def test_g28_home_and_g53():
    tp = same("T2 M6 G43\nG0 X1 Y2 Z3\nG28 X4\nG0 Y1\nG28\nG53 G0 Z-1\nX5\n"
              "G53 G1 X7 F100\nG91 G28 Z1 M0\nG90 G0 X1\nM2\n")
    o = TOOL_OFFSETS[2]
    x1, y2, z3 = 1 + o[0], 2 + o[1], 3 + o[2]
    mz = (z3 - o[2]) + o[2]  # Z, not named, through program coordinates
    want = [
        [x1, y2, z3],
        [4 + o[0], (y2 - o[1]) + o[1], mz],  # G28 X4: the intermediate point...
        [0.0, (y2 - o[1]) + o[1], mz],  # ... then X home (machine 0), the rest kept
        [(0.0 - o[0]) + o[0], 1 + o[1], (mz - o[2]) + o[2]],
    ]
    assert tp.end[:4].tolist() == want
    assert tp.end[5].tolist() == [0.0, 0.0, 0.0]  # G28 without words: all axes home
    assert tp.end[6].tolist() == [0.0, 0.0, -1.0]  # G53: machine coordinates, rest kept
    assert tp.end[7].tolist() == [5 + o[0], (0.0 - o[1]) + o[1], (-1.0 - o[2]) + o[2]]
    assert tp.end[8].tolist() == [7.0, tp.end[7, 1], tp.end[7, 2]]  # G53 G1 keeps Y and Z
    z_mid = ((tp.end[8, 2] - o[2]) + 1.0) + o[2]  # G91 G28 Z1: up 1 under the offset ...
    assert tp.end[9:11, 2].tolist() == [z_mid, 0.0]  # ... then Z home
    assert tp.kind.tolist() == [0, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0]
    assert tp.column.tolist()[1:3] == [1, 1] and tp.column[9] == 5  # the G28 word
    assert [(e.segment, e.words) for e in tp.events if e.kind == "stop"] == [(11, "M0"),
                                                                              (12, "M2")]


FUSION = """%
(Fusion 360 style, LinuxCNC post)
(T1 D=6 CR=0 - flat end mill)
G90 G94 G40 G17 G91.1
G21
G28 G91 Z0
G90
(Face1)
T1 M6
S5000 M3
G54
M8
G0 X10 Y5
G43 Z15 H1
G0 Z5
G1 Z-1 F300
X20
G2 X30 Y5 I5 J0
G3 X30 Y5 I-5 J0 P2
G0 Z15
G28 G91 Z0
G90
M9
(Contour2)
T2 M6
S8000 M3
G0 X0 Y0
G43 Z15 H2
G64 P0.02
G1 Z-0.5 F200
G4 P0.5
X5 Y5
G0 Z15
G28 G91 Z0
G90
G49
G28 G91 X0 Y0
G90
M5
M30
%
"""


def test_fusion_style_program():
    tp = same(FUSION)
    assert tp.tool.tolist()[0] == 0 and set(tp.tool.tolist()) == {0, 1, 2}
    assert [e.words for e in tp.events if e.kind == "tool"] == ["T1", "T1 M6", "T2", "T2 M6"]
    assert tp.end[-1].tolist() == [0.0, 0.0, 0.0]  # homed: machine 0


def test_inch_table_and_tool_direction(tmp_path):
    tbl = tmp_path / "inch.tbl"
    tbl.write_text("T1 P1 Z0.1 X0.01\n")
    for d in [(0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, -1.0, 0.0)]:
        opts = GcodeOptions(tool_table=str(tbl), tool_table_units="inch", tool_direction=d)
        tp = same("T1 M6\nG43\nG0 X1 Y1 Z1\nM2\n", opts)
        o = (0.01 * 25.4 + 0.1 * 25.4 * d[0], 0.1 * 25.4 * d[1], 0.1 * 25.4 * d[2])
        assert tp.end[0].tolist() == [1 + o[0], 1 + o[1], 1 + o[2]]


def test_tool_bail_outs(tmp_path):
    """Reasons that need a tool table; the general interpreter then reads the file."""
    cases = [
        ("T9 M6\nG0 X1\nM2\n", "a T word for a tool not in the tool table", True),
        ("T1 M6 G43\nG91\n" + "G0 Z0.001\n" * 10_001 + "M2\n",
         "more than 10000 incremental (G91) moves under a tool length offset", False),
        ("T1 M6\nG43 H1\n" + "G43 H2 G0 X1\nG43 H1 X2\n" * 201 + "M2\n",
         "more than 400 changes of G90/G91 or of the tool length offset", False),
    ]
    for text, reason, complains in cases:
        assert try_fast(text, options=TOOL_OPTIONS) is None
        assert explain(text, TOOL_OPTIONS).startswith(reason), explain(text, TOOL_OPTIONS)
        general = interpret(text, options=TOOL_OPTIONS, fast=False)
        assert not differences(interpret(text, options=TOOL_OPTIONS), general)
        assert any(d.code != "GC022" for d in general.diagnostics) == complains
    text = "G0 X1\n" + "G91 X1\nG90 X1\n" * 201 + "M2\n"  # (no tool table needed)
    assert explain(text).startswith("more than 400 changes of G90/G91")
    assert not differences(interpret(text), interpret(text, fast=False))
    # G91 is fine while the offset is zero, and back in G90 under an offset
    tp = same("G91 G0 X1\nX1\nG90 T1 M6 G43\nG0 Y1\nG49\nG91 Z1\nM2\n")
    assert tp.end[:, 2].tolist() == [0.0, 0.0, (0.0 - Z1) + Z1, ((0.0 - Z1) + Z1) + 1.0]


def test_generated_hsm_with_header(tmp_path):
    for inch, seed in ((False, 0), (True, 1)):
        tbl = tmp_path / f"t{int(inch)}.tbl"
        tbl.write_text(gen_hsm.tool_table(inch))
        opts = GcodeOptions(tool_table=str(tbl), tool_table_units="inch" if inch else "mm")
        text = gen_hsm.generate(4000, seed=seed, inch=inch, header=True)
        tp = assert_same(text, options=opts)
        assert set(tp.tool.tolist()) == {1, 2}
        assert (tp.kind == 3).sum() == 2
        assert [e.words for e in tp.events if e.kind == "tool"] == ["T1", "T1 M6", "T2", "T2 M6"]
        z1 = 1.6732 * 25.4 if inch else 42.5  # T1's offset in gen_hsm.tool_table
        ln = next(i + 1 for i, t in enumerate(text.split("\n")) if "G43 H1" in t)
        approach = int(np.flatnonzero(tp.line == ln)[0])  # G43 H1 Z5. (0.1969 in)
        assert tp.end[approach, 2] == (0.1969 * 25.4 if inch else 5.0) + z1


_NOISE = list("GMXYZIJKRFSNHPQTgmxyzt0123456789.-+ ()\n;%")


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 10**6), st.lists(st.tuples(st.floats(0, 1), st.integers(0, 10**6),
                                                 st.sampled_from(_NOISE)), min_size=1,
                                       max_size=4))
def test_mutated_header_programs(seed, edits):
    """Whatever the fast path accepts of a mutated tool-change program, it reads as the general."""
    text = mutated(gen_hsm.generate(40, seed=seed, inch=seed % 3 == 0, line_numbers=seed % 2 == 0,
                                    header=True), edits)
    fast = try_fast(text, options=TOOL_OPTIONS)
    if fast is not None:
        assert not differences(fast, interpret(text, options=TOOL_OPTIONS, fast=False))


def test_default_gen_hsm_has_no_header():
    text = gen_hsm.generate(500, seed=3)
    assert "M6" not in text and "G43" not in text and "G4 " not in text


@pytest.mark.rs274
def test_linuxcnc_samples_with_a_tool_table(tmp_path):
    """LinuxCNC samples that use T / M6 / G43 now take the fast path, identically."""
    tbl = tmp_path / "sim.tbl"
    tbl.write_text("".join(f"T{n} P{n} Z{0.1 * n:.4f} D0.125 ;\n" for n in range(1, 21)))
    opts = GcodeOptions(tool_table=str(tbl), tool_table_units="inch")
    accepted = []
    for path in sorted(NCFILES.rglob("*.ngc")):
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        if assert_same(text, str(path), options=opts, must_accept=False) is not None:
            accepted.append(path.name)
    assert "cds.ngc" in accepted, accepted  # T, M6, G43 in its header


@pytest.mark.rs274
def _fast_against_rs274(text: str, table: str, *, inch: bool = False):
    """The fast path's Toolpath of ``text`` with the tool table ``table`` (inch, as rs274
    reads tool tables), and its differences from rs274's reading of the same program."""
    import tempfile

    from .diff import compare
    from .rs274 import run_rs274

    with tempfile.NamedTemporaryFile("w", suffix=".tbl", delete=False) as f:
        f.write(table)
    try:
        opts = GcodeOptions(tool_table=f.name, tool_table_units="inch")
        tp = try_fast(text, "prog.ngc", opts)
        assert tp is not None, explain(text, opts)
        return tp, compare(tp, run_rs274(text, tool_table=table), inch=inch)
    finally:
        os.unlink(f.name)


def test_fusion_style_program_against_rs274():
    """G28 G91 Z0, T M6, G43 Z H, G64 P, G4, P turns: the fast path's toolpath matches rs274."""
    table = "T1 P1 Z1.25 D0.25 ;\nT2 P2 Z0.8125 D0.125 ;\n"
    assert _fast_against_rs274(FUSION, table)[1] == []


@pytest.mark.rs274
def test_header_program_against_rs274():
    """A CAM-style program with tool changes, read by the fast path, matches rs274."""
    for inch in (False, True):
        text = gen_hsm.generate(1500, seed=11, inch=inch, line_numbers=False, header=True)
        tp, diffs = _fast_against_rs274(text, gen_hsm.tool_table(inch=True), inch=inch)
        assert (tp.kind == 3).any() and set(tp.tool.tolist()) == {1, 2}
        assert diffs == []
