"""Stage-1 reader: motion, units, distance modes, comments, diagnostics.

Expected values are worked out by hand in each test (closed forms).
"""

import math

import numpy as np
import pytest

from orthopost.diagnostics import Severity
from orthopost.gcode import interpret, read_program
from orthopost.gcode.toolpath import SegmentKind


def codes(tp):
    return [(d.code, d.line, d.column) for d in tp.diagnostics]


def test_lines_and_rapids_absolute_incremental():
    tp = interpret("G21 G90\nG0 X1 Y2 Z3\nG1 X4 F600\nG91 G1 X1 Y-1\nM2\n")
    assert list(tp.kind) == [SegmentKind.RAPID, SegmentKind.LINE, SegmentKind.LINE]
    np.testing.assert_allclose(tp.end, [[1, 2, 3], [4, 2, 3], [5, 1, 3]])
    np.testing.assert_allclose(tp.start[1:], tp.end[:-1])
    assert np.isnan(tp.feed[0]) and tp.feed[1] == 600 and tp.feed[2] == 600
    assert list(tp.line) == [2, 3, 4]


def test_inches_are_converted_once():
    tp = interpret("G20 G0 X1 Y0.5\nG1 Z-0.1 F10\n")
    np.testing.assert_allclose(tp.end[0], [25.4, 12.7, 0.0])
    np.testing.assert_allclose(tp.end[1], [25.4, 12.7, -2.54])
    assert tp.feed[1] == pytest.approx(254.0)


def test_feed_on_a_line_applies_before_its_unit_change():
    # ORACLES.md: F is applied before G20/G21 of the same block (F10 in mm = 10 mm/min)
    tp = interpret("G21\nF10 G20 G1 X1\n")
    assert tp.feed[0] == pytest.approx(10.0)


def test_ijk_arc_quarter_circle():
    # start (10,0), centre (0,0): I-10 J0; G3 to (0,10) is +90 degrees about +Z
    tp = interpret("G0 X10 Y0\nG3 X0 Y10 I-10 J0 F100\n")
    assert tp.kind[1] == SegmentKind.ARC
    np.testing.assert_allclose(tp.center[1], [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(tp.normal[1], [0, 0, 1])
    assert tp.sweep[1] == pytest.approx(math.pi / 2)
    assert tp.length[1] == pytest.approx(10 * math.pi / 2)


def test_r_arc_both_signs():
    # chord from (0,0) to (10,0), R=5 -> semicircle centre (5,0); G2 positive R: clockwise
    tp = interpret("G1 F100\nG2 X10 Y0 R5\n")
    np.testing.assert_allclose(tp.center[1], [5, 0, 0], atol=1e-9)
    assert tp.sweep[1] == pytest.approx(-math.pi)
    # R = 10 over a chord of 10: centre at distance sqrt(100 - 25) from the chord middle;
    # G3 with negative R takes the long way (> 180 degrees)
    tp = interpret("G1 F100\nG3 X10 Y0 R-10\n")
    c = tp.center[1]
    assert c[0] == pytest.approx(5.0)
    assert abs(c[1]) == pytest.approx(math.sqrt(75.0))
    assert tp.sweep[1] == pytest.approx(2 * math.pi - 2 * math.asin(0.5))


def test_comments_n_words_and_case():
    tp = interpret("n10 g1 x1 f100 (a comment) ; trailing\n( only a comment )\nN20 G1 Y2\nM2\n")
    np.testing.assert_allclose(tp.end, [[1, 0, 0], [1, 2, 0]])
    assert list(tp.line) == [1, 3]
    assert not codes(tp)


def test_program_end_stops_and_warns():
    tp = interpret("G1 X1 F100\nM30\nG1 X5\n")
    assert len(tp) == 1
    assert ("GC012", 3, 1) in codes(tp)


def test_error_has_line_and_column_and_changes_no_state():
    # line 2: unknown word letter at column 7; line 3 G1 without feed is an error too;
    # the rejected G91 on line 2 must not change the distance mode.
    tp = interpret("G0 X1\nG91 X2 O5\nG1 X3\n")
    got = codes(tp)
    assert ("GC015", 2, 8) in got
    assert ("GC006", 3, 1) in got
    assert len(tp) == 1


def test_rejected_block_keeps_the_modal_state():
    tp = interpret("G1 X1 F100\nG91 G1 X1 Q\nX2\nM2\n")
    assert [c for c, _, _ in codes(tp)] == ["GC014"]
    np.testing.assert_allclose(tp.end[-1], [2, 0, 0])  # still G90


def test_missing_program_end_is_a_warning():
    tp = interpret("G0 X1\nG0 Y1")
    assert [(d.code, d.severity) for d in tp.diagnostics] == [("GC022", Severity.WARNING)]


def test_feed_without_rate_is_an_error():
    tp = interpret("G1 X1\n")
    assert codes(tp)[0] == ("GC006", 1, 1)
    assert tp.diagnostics[0].severity == Severity.ERROR


def test_read_program_missing_file(tmp_path):
    tp = read_program(str(tmp_path / "nope.ngc"))
    assert len(tp) == 0
    assert [d.code for d in tp.diagnostics] == ["IO001"]


def test_read_program_bad_utf8_position(tmp_path):
    p = tmp_path / "bad.ngc"
    p.write_bytes(b"G0 X1\nG1 X\xff2 F1\n")
    tp = read_program(str(p))
    d = tp.diagnostics[0]
    assert (d.code, d.line, d.column) == ("IO002", 2, 5)


def test_read_program_nul_and_crlf(tmp_path):
    p = tmp_path / "bin.ngc"
    p.write_bytes(b"G0 X1\r\nG0\x00")
    assert read_program(str(p)).diagnostics[0].code == "IO003"
    p.write_bytes(b"G0 X1\r\nG0 Y2\r\n")
    tp = read_program(str(p))
    np.testing.assert_allclose(tp.end, [[1, 0, 0], [1, 2, 0]])
    import hashlib
    assert tp.source.sha256 == hashlib.sha256(b"G0 X1\r\nG0 Y2\r\n").hexdigest()
    assert tp.source.n_lines == 2


def test_hostile_input_is_diagnosed_not_raised():
    from orthopost.gcode import GcodeOptions
    text = ("G0 X" + "[" * 3000 + "1" + "]" * 3000 + "\nG0 X[10**300*10**300]\n"
            "G1 X" + "#" * 2000 + "1\nG0 X1" + " " * 300 + "\nM2")
    tp = interpret(text, options=GcodeOptions(max_line_length=100_000), fast=False)
    assert [(d.code, d.line) for d in tp.diagnostics] == [("GC014", 1), ("GC002", 2), ("GC014", 3)]
    tp = interpret(text, fast=False)
    assert [(d.code, d.line, d.column) for d in tp.diagnostics if d.code == "GC010"][0] == \
        ("GC010", 1, 253)


def test_full_circles_survive_offsets_and_inches():
    # the start position goes through mm and the work offsets; the end word must still be
    # recognised as the start (a full turn, not a sliver)
    import random
    rng = random.Random(3)
    for _ in range(300):
        ox, oy, x, y, i = (round(rng.uniform(-50, 50), 4) for _ in range(5))
        text = f"G20 G10 L2 P1 X{ox} Y{oy}\nG92 X{oy}\nG0 X{x} Y{y}\nG2 X{x} Y{y} I{i} F100\nM2"
        tp = interpret(text, fast=False)
        assert tp.sweep[1] == pytest.approx(-2 * math.pi), text


def test_a_file_larger_than_the_limit_is_not_read(tmp_path):
    from orthopost.gcode import GcodeOptions, read_program

    p = tmp_path / "big.ngc"
    p.write_bytes(b"G0 X1\n" * 1000)  # 6000 bytes
    tp = read_program(str(p), GcodeOptions(max_file_bytes=5000))
    assert [d.code for d in tp.diagnostics] == ["IO007"] and len(tp) == 0
    assert len(read_program(str(p), GcodeOptions(max_file_bytes=6000))) == 1000
    # an endless source is bounded too
    tp = read_program("/dev/zero", GcodeOptions(max_file_bytes=1 << 20))
    assert [d.code for d in tp.diagnostics] == ["IO007"]
