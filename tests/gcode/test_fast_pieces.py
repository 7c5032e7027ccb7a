"""The fast path read in pieces (fast.read_piece): concatenated pieces equal the whole read.

Oracles: the whole program read at once (``try_fast``, itself tested against the
general interpreter), compared bit for bit; and the general interpreter
(``interpret(..., fast=False)``) on the whole text, within the usual 1e-12 mm.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orthopost.gcode import GcodeOptions, interpret
from orthopost.gcode.fast import PieceState, read_piece, try_fast
from orthopost.gcode.toolpath import Event

from .test_fast import FIELDS, TOOL_OPTIONS, differences, gen_hsm, programs


@pytest.fixture(autouse=True)
def strict_fast_path(monkeypatch):
    import orthopost.gcode.fast as fast
    monkeypatch.setattr(fast, "STRICT", True)


def pieces_of(text: str, cuts) -> list[str]:
    """``text`` cut before the given 0-based lines (whole lines, none empty)."""
    lines = text.splitlines(keepends=True)
    bounds = sorted({0, len(lines), *(c for c in cuts if 0 < c < len(lines))})
    return ["".join(lines[a:b]) for a, b in zip(bounds[:-1], bounds[1:])]


def read_in_pieces(pieces, options=GcodeOptions()):
    """(concatenated arrays by field, events with program segment indices, last diagnostics,
    final state), or None if a piece is refused."""
    state, parts = None, []
    for i, piece in enumerate(pieces):
        got = read_piece(piece, state, options, last=i == len(pieces) - 1)
        if got is None:
            return None
        tp, state = got
        parts.append(tp)
    arrays = {f: np.concatenate([getattr(tp, f) for tp in parts]) for f in FIELDS}
    events, base = [], 0
    for tp in parts:
        events += [dataclasses.replace(e, segment=e.segment + base) for e in tp.events]
        base += len(tp)
    return arrays, tuple(events), parts[-1].diagnostics, state


def assert_pieces_equal_whole(text, cuts, options=GcodeOptions()):
    whole = try_fast(text, options=options)
    assert whole is not None
    got = read_in_pieces(pieces_of(text, cuts), options)
    assert got is not None, "a piece was refused though the whole program is not"
    arrays, events, diagnostics, state = got
    for f in FIELDS:
        a, b = arrays[f], getattr(whole, f)
        assert a.dtype == b.dtype and a.shape == b.shape, f
        assert a.tobytes() == b.tobytes(), (f, np.flatnonzero(
            (a != b).reshape(len(a), -1).any(axis=1))[:3])
    assert events == whole.events
    assert diagnostics == whole.diagnostics
    assert state.line == whole.source.n_lines and state.segments == len(whole)
    assert state.position == tuple(whole.end[-1].tolist())
    # and against the independent oracle, the general interpreter on the whole text
    general = interpret(text, options=options, fast=False)
    assert not differences(whole, general)
    return state


@pytest.mark.parametrize("header,inch", [(False, False), (True, False), (False, True)])
def test_generated_program_in_pieces(tmp_path, header, inch):
    text = gen_hsm.generate(3000, seed=7, inch=inch, header=header)
    opts = GcodeOptions()
    if header:
        tbl = tmp_path / "t.tbl"
        tbl.write_text(gen_hsm.tool_table(inch))
        opts = GcodeOptions(tool_table=str(tbl))
    rng = np.random.default_rng(3)
    for n_cuts in (1, 5, 40):
        cuts = rng.integers(1, text.count("\n"), n_cuts).tolist()
        assert_pieces_equal_whole(text, cuts, opts)
    # every line a piece of its own, for the header (tool changes, offsets, dwells)
    if header:
        head = "".join(text.splitlines(keepends=True)[:60]) + "M2\n"
        assert_pieces_equal_whole(head, range(1, 61), opts)


def test_state_carries_every_modal_value():
    text = ("%\nG20 G91 G90.1 G18 G64 P0.001\nT1 M6\nS5000 M3\nG1 F20 X1 Z1\n"
            "(a piece with no motion)\nG2 X1 Z0 I1.5 K1\nG90 G61.1\nG0 X0 Y0 Z0\n%\n")
    lines = text.count("\n")
    for cut in range(1, lines):
        state = assert_pieces_equal_whole(text, [cut, cut + 1], TOOL_OPTIONS)
        assert state.ended and state.opened and state.started
    first, st1 = read_piece("%\nG20 G91 G90.1 G18 G64 P0.001\nT1 M6\nS5000 M3\n", None,
                            TOOL_OPTIONS)
    assert len(first) == 0  # a piece without motion: its modal words go to the state
    assert (st1.units, st1.incremental, st1.ijk_absolute, st1.plane) == (25.4, True, True, 180)
    assert (st1.path_mode, st1.blend, st1.tool, st1.speed) == (2, 0.001 * 25.4, 1, 5000.0)
    assert st1.opened and st1.started and not st1.ended


def test_piece_events_and_lines_are_the_programs():
    text = "G0 X1\nM3 S100\nG1 F10 X2\nM5\nM2\n"
    tp1, s1 = read_piece("G0 X1\nM3 S100\n", None)
    tp2, s2 = read_piece("G1 F10 X2\nM5\nM2\n", s1, last=True)
    assert tp2.line.tolist() == [3] and tp2.start[0].tolist() == [1.0, 0.0, 0.0]
    assert tp1.events == (Event(1, 2, "spindle", "S100"), Event(1, 2, "spindle", "M3 S100"))
    assert tp2.events[0] == Event(1, 4, "spindle", "M5")
    assert s2.ended and s2.speed == 100.0
    assert_pieces_equal_whole(text, [2])


def test_refusals():
    assert read_piece("G0 X1", None) is None  # a partial line (not last)
    assert read_piece("", None) is None
    _, ended = read_piece("G0 X1\nM2\n", None)
    assert read_piece("G0 X2\n", ended) is None  # words after the program end
    assert read_piece("(nothing)\n", PieceState(), last=True) is None  # no motion at all
    tp, _ = read_piece("(nothing)\n", PieceState(segments=3, started=True, ended=True), last=True)
    assert len(tp) == 0 and tp.diagnostics == ()  # ended earlier: no GC022
    tp, _ = read_piece("(nothing)\n", PieceState(line=6, segments=3, started=True, last_line=5,
                                                 last_text="G0 X1"), last=True)
    assert [(d.code, d.line, d.text) for d in tp.diagnostics] == [("GC022", 6, "G0 X1")]
    # a feed move needs a feed rate from this or an earlier piece
    assert read_piece("G1 X1\n", None) is None
    assert read_piece("G1 X1\n", PieceState(feed=100.0)) is not None


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(programs(tools=True), st.lists(st.integers(1, 200), max_size=6))
def test_generated_programs_in_pieces(text, cuts):
    if try_fast(text, options=TOOL_OPTIONS) is None:
        return  # outside the subset (the general interpreter's): nothing to cut
    assert_pieces_equal_whole(text, cuts, TOOL_OPTIONS)
