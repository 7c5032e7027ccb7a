"""Parameters, expressions and O-word control flow (expected values by hand)."""

import numpy as np
import pytest

from orthopost.gcode import GcodeOptions, interpret


def ends(text, **kw):
    tp = interpret(text, fast=False, options=GcodeOptions(**kw))
    return tp, [tuple(round(float(v), 9) for v in e) for e in tp.end]


def test_do_while_runs_until_false():
    # do-while: body runs, then repeats while the condition holds: Y1, Y2, Y3
    tp, e = ends("#5=0\no8 do\n#5=[#5+1]\nG0 Y#5\no8 while [#5 lt 3]\nM2")
    assert e == [(0, 1, 0), (0, 2, 0), (0, 3, 0)]


def test_expressions_closed_forms():
    tp, e = ends("G0 X[2+3*4] Y[[2+3]*4] Z[2**3**2]\nG0 X[7 mod 3] Y[-7 mod 3] Z[atan[1]/[1]]\n"
                 "G0 X[1 eq 1.00001] Y[1 ne 1.001] Z[round[-2.5]]\nM2")
    assert e[0] == (14, 20, 64)  # ** is left-associative: (2**3)**2
    assert e[1] == (1, 2, 45)
    assert e[2] == (1, 1, -3)


def test_assignments_take_effect_after_the_line():
    tp, e = ends("#1=1\n#1=2 G0 X#1\nG0 X#1\nM2")
    assert e == [(1, 0, 0), (2, 0, 0)]


def test_subroutine_locals_are_restored():
    tp, e = ends("o1 sub\n#1=[#1*10]\n#<loc>=3\nG0 X#1\no1 endsub\n#1=7\no1 call [2]\nG0 Y#1\n"
                 "G0 Z[exists[#<loc>]]\nM2")
    assert e == [(20, 0, 0), (20, 7, 0), (20, 7, 0)]


def test_loop_limit_is_a_diagnostic():
    tp, _ = ends("o1 while [1]\nG91 G0 X1\no1 endwhile\nM2", max_loop_iterations=50)
    assert [d.code for d in tp.diagnostics] == ["GC016"]
    assert len(tp) == 50  # the body ran max_loop_iterations times


def test_call_depth_limit():
    tp, _ = ends("o1 sub\nG91 G0 X1\no1 call\no1 endsub\no1 call\nM2", max_call_depth=5)
    assert "GC016" in [d.code for d in tp.diagnostics]
    assert len(tp) == 5  # one move per call level


def test_search_path_is_never_left(tmp_path):
    inside = tmp_path / "lib"
    inside.mkdir()
    (tmp_path / "secret.ngc").write_text("o<secret> sub\nG0 X9\no<secret> endsub\n")
    (inside / "link.ngc").symlink_to(tmp_path / "secret.ngc")
    tp, _ = ends("o<link> call\nM2", search_path=(str(inside),))
    assert [d.code for d in tp.diagnostics][0] == "GC017"
    tp, _ = ends("o<../secret> call\nM2", search_path=(str(inside),))
    assert "GC017" in [d.code for d in tp.diagnostics] or "GC015" in [d.code for d in tp.diagnostics]
    assert len(tp) == 0


def test_expression_errors_have_columns():
    tp, _ = ends("G0 X1\nG0 X[1/0]\nG0 X[sqrt[-1]]\nG0 X#<undefined>\nM2")
    got = [(d.code, d.line, d.column) for d in tp.diagnostics]
    assert got == [("GC014", 2, 7), ("GC014", 3, 6), ("GC014", 4, 5)]


def test_dialect_doc_lists_every_code():
    from pathlib import Path

    from orthopost.gcode.modal import G_GROUPS, G_UNSUPPORTED, M_GROUPS, M_UNSUPPORTED, g_name
    doc = (Path(__file__).parents[2] / "docs" / "gcode-dialect.md").read_text()
    supported, _, rest = doc.partition("## Not supported")
    for code in G_GROUPS:
        assert g_name(code) in supported
    for code in M_GROUPS:
        assert f"M{code}" in supported
    for code in G_UNSUPPORTED:
        assert f"`{g_name(code)}`" in rest
    for code in M_UNSUPPORTED:
        assert f"`M{code}`" in rest


def test_tool_length_along_tool_direction(tmp_path):
    tbl = tmp_path / "t.tbl"
    tbl.write_text("T3 P3 Z10 ;\n")
    d = (0.6, 0.0, 0.8)
    tp = interpret("T3 M6\nG43 H3\nG0 X0 Y0 Z0\nG49\nG0 X0 Z0\nM2", fast=False,
                   options=GcodeOptions(tool_table=str(tbl), tool_direction=d))
    np.testing.assert_allclose(tp.end[0], [6.0, 0.0, 8.0])  # 10 mm along (0.6, 0, 0.8)
    np.testing.assert_allclose(tp.end[1], [0.0, 0.0, 0.0])


def test_events_record_spindle_coolant_tool_and_messages():
    tp = interpret("T2 M6\nS12000 M3\nG0 X1\nM8\n(MSG,Check the clamp)\nG0 X2\nM5 M9\nM2",
                   fast=False)
    got = [(e.segment, e.kind, e.words) for e in tp.events]
    assert ("tool", "T2") in [(k, w) for _, k, w in got]
    assert (0, "tool", "T2 M6") in got
    assert (0, "spindle", "S12000") in got and (0, "spindle", "M3 S12000") in got
    assert (1, "coolant", "M8") in got and (1, "message", "(MSG,Check the clamp)") in got
    assert (2, "spindle", "M5") in got and (2, "coolant", "M9") in got
    msg = [d for d in tp.diagnostics if d.code == "GC021"]
    assert msg and msg[0].message == "Check the clamp" and msg[0].line == 5


def test_path_control_recorded_per_segment():
    from orthopost.gcode.toolpath import PathMode
    tp = interpret("G64 P0.05\nG1 X1 F100\nG61.1 X2\nG61 X3\nG20 G64 P0.01 X4\nM2", fast=False)
    assert list(tp.path_mode) == [PathMode.BLEND, PathMode.EXACT_STOP, PathMode.EXACT_PATH,
                                  PathMode.BLEND]
    assert tp.blend_tolerance[0] == pytest.approx(0.05)
    assert np.isnan(tp.blend_tolerance[1]) and np.isnan(tp.blend_tolerance[2])
    assert tp.blend_tolerance[3] == pytest.approx(0.254)  # P in inches, recorded in mm


def test_return_from_inside_a_loop_resets_its_count():
    # each call leaves its loop through return after 3 iterations; with a limit of 4 the
    # second call must not inherit the first call's count
    text = ("o1 sub\n#2=0\no2 while [1]\n#2=[#2+1]\nG91 G0 X1\no3 if [#2 ge 3]\no1 return\n"
            "o3 endif\no2 endwhile\no1 endsub\no1 call\no1 call\nM2")
    tp, _ = ends(text, max_loop_iterations=4)
    assert not [d for d in tp.diagnostics if d.code == "GC016"]
    assert len(tp) == 6


def test_an_error_inside_a_loop_is_reported_once_with_its_count():
    from orthopost.gcode import interpret

    text = "#1=0\no100 while [#1 LT 500]\nG1 X1 Q5 F100\n#1=[#1+1]\no100 endwhile\nM2\n"
    tp = interpret(text, "x.ngc")
    errs = [d for d in tp.diagnostics if d.severity >= 2]
    assert [(d.code, d.line) for d in errs] == [("GC001", 3)]
    assert "found 500 times" in errs[0].message
