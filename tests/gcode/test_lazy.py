"""The general interpreter in bounded memory (orthopost.gcode._lazy, issue #6): a program
read with a line index and lexed lazily, its segments handed on in pieces, gives the
Toolpath the whole read gives, bit for bit, with the same diagnostics (file:line:column,
repeats counted over the whole run), for pieces down to one line of text and one segment;
and its peak memory does not grow with the program's length.

Oracles: :func:`orthopost.gcode.read_program` / :func:`interpret` of the whole text with
the general interpreter (``fast=False``), itself compared with LinuxCNC's rs274 in
test_rs274_diff.py; the file's SHA-256 by hashlib and its line count by ``str.split``;
the LinuxCNC sample programs (O-word subroutines and loops) as inputs.
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from orthopost._stream_read import PIECE_FIELDS
from orthopost.gcode import GcodeOptions, _lazy, read_program
from orthopost.gcode.control import build_program
from orthopost.gcode.toolpath import Toolpath
from tests.conftest import ROOT

from .general_programs import general_program

NCFILES = "/usr/share/linuxcnc/ncfiles"


@contextlib.contextmanager
def line_pieces(size: int):
    saved, _lazy.LINE_PIECE = _lazy.LINE_PIECE, size
    try:
        yield
    finally:
        _lazy.LINE_PIECE = saved


def drain(pieces):
    """(list of Toolpath pieces, the diagnostics the generator returns)."""
    parts = []
    while True:
        try:
            parts.append(next(pieces))
        except StopIteration as end:
            return parts, end.value


def assert_same_toolpath(parts, diags, whole: Toolpath, source, where=""):
    assert source == whole.source, where
    for f in PIECE_FIELDS:
        want = getattr(whole, f)
        got = (np.concatenate([getattr(p, f) for p in parts]) if parts
               else np.zeros((0,) + want.shape[1:], want.dtype))
        assert got.dtype == want.dtype and got.shape == want.shape, (where, f)
        assert got.tobytes() == want.tobytes(), (where, f)
    events, n = [], 0
    for p in parts:
        events += [(n + e.segment, e.line, e.kind, e.words) for e in p.events]
        n += len(p)
    assert events == [(e.segment, e.line, e.kind, e.words) for e in whole.events], where
    assert tuple(diags) == whole.diagnostics, where


def pieces_of_file(path, opts, every, name=None):
    got = _lazy.read_pieces(str(path), opts, fast=False, every=every, name=name)
    assert isinstance(got, _lazy.ProgramPieces)
    parts, diags = drain(got.pieces)
    return parts, diags, got.source


@pytest.mark.parametrize("variant", ["lf", "crlf", "bom", "no-end"])
@pytest.mark.parametrize("size,every", [(1, 1), (37, 5), (1 << 16, 8192)])
def test_file_pieces_give_the_whole_read(tmp_path, variant, size, every):
    text = general_program(30, crlf=variant == "crlf", bom=variant == "bom",
                           end=variant != "no-end")
    src = tmp_path / "p.ngc"
    src.write_bytes(text.encode("utf-8"))
    whole = read_program(str(src), GcodeOptions())
    assert len(whole) > 300 and whole.events
    codes = {d.code for d in whole.diagnostics}
    assert {"GC010", "GC014", "GC021"} <= codes
    assert any("found 30 times" in d.message for d in whole.diagnostics)  # counted repeats
    assert ("GC022" in codes) == (variant == "no-end")
    with line_pieces(size):
        parts, diags, source = pieces_of_file(src, GcodeOptions(), every)
    assert all(len(p) >= every for p in parts[:-1]) and len(parts) >= len(whole) // (2 * every)
    assert source.sha256 == hashlib.sha256(src.read_bytes()).hexdigest()
    assert_same_toolpath(parts, diags, whole, source, f"{variant} {size} {every}")


@pytest.mark.parametrize("size,every", [(1, 3), (500, 64)])
def test_text_pieces_and_kept_text(size, every):
    text = general_program(12, crlf=True)
    for keep in (False, True):
        opts = GcodeOptions(keep_text=keep)
        whole = read_program("t.ngc", opts, text=text)
        with line_pieces(size):
            got = _lazy.read_pieces("t.ngc", opts, text=text, every=every)
        parts, diags = drain(got.pieces)
        assert_same_toolpath(parts, diags, whole, got.source, f"keep {keep}")
        assert (got.source.text is not None) == keep


def test_fast_programs_come_back_whole(tmp_path):
    """A program the fast path reads is the fast path's whole Toolpath (as read_program's)."""
    text = "G21 G90 G94\nG0 X1 Y1 Z5\nG1 Z-1 F600\nG1 X5\nM30\n"
    got = _lazy.read_pieces("t.ngc", GcodeOptions(), text=text)
    assert isinstance(got, Toolpath) and len(got) == 3
    src = tmp_path / "p.ngc"
    src.write_text(text)
    got = _lazy.read_pieces(str(src), GcodeOptions(keep_text=True))
    assert isinstance(got, Toolpath) and got.source.text == text


def test_input_errors_go_to_the_whole_read(tmp_path):
    """NULs, a bad UTF-8 byte, a missing file, a file too large: read_program's empty
    Toolpath and its diagnostic at the bad byte's line and column."""
    bad = tmp_path / "bad.ngc"
    bad.write_bytes(b"#1=2\nG0 X1\nG1 X\xff2 F100\nM30\n")
    nul = tmp_path / "nul.ngc"
    nul.write_bytes(b"#1=2\nG0 X1\x00\nM30\n")
    for path, code, line, col in ((bad, "IO002", 3, 5), (nul, "IO003", 2, 6),
                                  (tmp_path / "none.ngc", "IO001", None, None)):
        got = _lazy.read_pieces(str(path), GcodeOptions(), fast=False)
        assert isinstance(got, Toolpath) and len(got) == 0
        d = got.diagnostics[0]
        assert (d.code, d.line, d.column) == (code, line, col)
    big = tmp_path / "big.ngc"
    big.write_text("#1=1\nG0 X1\nM30\n")
    got = _lazy.read_pieces(str(big), GcodeOptions(max_file_bytes=5), fast=False)
    assert [d.code for d in got.diagnostics] == ["IO007"]


def test_lazy_lines_are_the_whole_programs_lines(tmp_path):
    """Every line looked up (in order, backwards, at random) is the line build_program
    lexed, and the O-word links are its links."""
    text = general_program(6)
    src = tmp_path / "p.ngc"
    src.write_text(text)
    want = build_program(text, "p.ngc", 252)
    with line_pieces(100):
        scan = _lazy.scan_file(str(src), 252)
        lines = _lazy.LazyLines(_lazy._FileText(str(src)), scan, 252)
        prog = _lazy.Program("p.ngc", lines)
        _lazy.link_program(prog)
        assert (prog.subs, prog.link, prog.endif, prog.do_while) == \
            (want.subs, want.link, want.endif, want.do_while)
        assert len(lines) == len(want.lines)
        order = [*range(len(want.lines)), *reversed(range(len(want.lines))),
                 *np.random.default_rng(1).integers(0, len(want.lines), 300).tolist()]
        for i in order:
            assert _key(lines[i]) == _key(want.lines[i]), i
        assert [_key(ln) for ln in lines[3:9]] == [_key(ln) for ln in want.lines[3:9]]
        assert len(lines._cache) <= _lazy.CACHED_PIECES
        lines.close()


def _key(ln):
    """A line's fields, its compiled expressions by their source text and columns."""
    ow = ln.oword
    return (ln.number, ln.text, ln.block_delete, ln.percent,
            [(w.letter, w.column, w.text) for w in ln.words],
            [(t[0], t[2], c) for t, _, c in ln.assignments], ln.comments,
            None if ow is None else (ow.name, ow.keyword, len(ow.args), ow.column), ln.error)


def _samples():
    return sorted(glob.glob(os.path.join(NCFILES, "**", "*.ngc"), recursive=True))


@pytest.mark.skipif(not os.path.isdir(NCFILES), reason="LinuxCNC sample programs not installed")
def test_linuxcnc_samples_in_pieces(tmp_path):
    """The LinuxCNC samples (subroutines, loops, conditionals, errors), each read whole and
    in pieces of 64 bytes and 3 segments; their subroutine folder on the search path."""
    done = 0
    for path in _samples():
        if os.path.getsize(path) > 40_000:
            continue
        opts = GcodeOptions(search_path=(os.path.dirname(path),), max_blocks=200_000,
                            max_loop_iterations=20_000)
        whole = read_program(path, opts)
        if len(whole) > 20_000:
            continue
        with line_pieces(64):
            parts, diags, source = pieces_of_file(path, opts, 3)
        assert_same_toolpath(parts, diags, whole, source, path)
        done += 1
    assert done >= 40


_CHILD = textwrap.dedent("""
    import sys
    sys.path.insert(0, {root!r})
    from orthopost.gcode import GcodeOptions, read_program
    from orthopost.gcode._lazy import read_pieces
    path, mode = sys.argv[1], sys.argv[2]
    n = 0
    if mode == "whole":
        n = len(read_program(path, GcodeOptions()))
    else:
        for tp in read_pieces(path, GcodeOptions(), fast=False).pieces:
            n += len(tp)
    with open("/proc/self/status") as f:
        hwm = next(int(l.split()[1]) for l in f if l.startswith("VmHWM:"))
    print(n, hwm)
""")


def _peak(tmp_path, cells, mode):
    """(segments, peak resident memory in MB) of reading the program in a fresh process."""
    path = tmp_path / f"{cells}.ngc"
    if not path.exists():
        path.write_text(general_program(cells))
    code = _CHILD.format(root=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code, str(path), mode], capture_output=True,
                         text=True, check=True, timeout=600, cwd=ROOT).stdout.split()
    return int(out[0]), int(out[1]) / 1024.0


@pytest.mark.slow
def test_peak_memory_of_the_pieces_does_not_grow_with_the_program(tmp_path):
    """VmHWM of reading a general-interpreter program of N and 4N lines in pieces stays
    nearly flat, while the whole read's (the control) grows with it."""
    n1, piece1 = _peak(tmp_path, 1000, "pieces")
    n4, piece4 = _peak(tmp_path, 4000, "pieces")
    assert n4 > 3.9 * n1 > 12_000
    _, whole1 = _peak(tmp_path, 1000, "whole")
    _, whole4 = _peak(tmp_path, 4000, "whole")
    assert whole4 - whole1 > 20, (whole1, whole4)  # MB: the control does grow
    assert piece4 - piece1 < 0.2 * (whole4 - whole1), (piece1, piece4, whole1, whole4)
    assert piece4 < 1.1 * piece1, (piece1, piece4)
