"""A streamed run of a program only the general interpreter reads (parameters, O-words,
canned cycles, a non-ASCII comment, standard input, ``keep_text``), its lines lexed lazily
and its segments handed on in pieces (orthopost.gcode._lazy, issue #6): the same chunks and
Summary, bit for bit, as the run of the program interpreted whole, and its peak memory does
not grow with the program's length.

Oracles: the streamed run of the program interpreted whole (``PIECE_BYTES = 0``:
``read_program``, the general interpreter's Toolpath, itself compared with rs274 in
tests/gcode); ``slice_result`` / ``summary_of`` of the whole-file ``run``; hashlib.
"""

from __future__ import annotations

import contextlib
import glob
import hashlib
import io
import os
import subprocess
import sys
import tempfile
import textwrap
from dataclasses import replace

import pytest

import orthopost.gcode._lazy as lazy
from orthopost.gcode import GcodeOptions
from orthopost.pipeline import Options, run
from orthopost.stream import Restart, Summary, run_chunks, slice_result, summary_of
from tests.conftest import ROOT
from tests.gcode.general_programs import general_program

from .test_pieces import _items, exact, pieces_of
from .test_streamed import same, ties_like


@contextlib.contextmanager
def small_pieces(segments: int, text_bytes: int):
    saved = lazy.PIECE_SEGMENTS, lazy.LINE_PIECE
    lazy.PIECE_SEGMENTS, lazy.LINE_PIECE = segments, text_bytes
    try:
        yield
    finally:
        lazy.PIECE_SEGMENTS, lazy.LINE_PIECE = saved


@pytest.mark.parametrize("segments,text_bytes", [(1, 1), (7, 300), (4096, 1 << 14)])
def test_general_file_chunks_are_the_whole_reads(tmp_path, segments, text_bytes):
    src = tmp_path / "p.ngc"
    src.write_bytes(general_program(25, crlf=True).encode())
    base = replace(Options(), chunk_samples=100, prefetch=0)
    want = _items(str(src), None, base, 0, path=str(src))
    assert len(want) > 5 and isinstance(want[-1], Summary)
    with small_pieces(segments, text_bytes):
        got = _items(str(src), None, base, 1 << 20, path=str(src))
    assert not any(isinstance(x, Restart) for x in got)
    exact(got, want, f"{segments} {text_bytes}")
    assert got[-1].source.sha256 == hashlib.sha256(src.read_bytes()).hexdigest()
    codes = {d.code for d in got[-1].diagnostics}
    assert {"GC010", "GC014", "GC021"} <= codes  # file:line:column as the whole read's
    whole = run(str(src), options=base)
    for c in got[:-1]:
        a = c.span.first_segment
        want_c = slice_result(whole, a, a + len(c.toolpath))
        same(ties_like(c, want_c), want_c, f"chunk {a}")
    same(got[-1], summary_of(whole), "summary")


def test_general_text_prefetched_and_kept(tmp_path):
    """A program given as text (non-ASCII), with ``keep_text``, chunks made ahead."""
    text = general_program(15)
    for keep in (False, True):
        base = replace(Options(), chunk_samples=500, prefetch=1,
                       gcode=GcodeOptions(keep_text=keep))
        want = _items("t.ngc", text, base, 0)
        with small_pieces(5, 200):
            got = _items("t.ngc", text, base, 1 << 20)
        exact(got, want, f"keep {keep}")
        assert (got[-1].source.text == text) if keep else got[-1].source.text is None


def _stdin_items(monkeypatch, data: bytes, opts, piece):
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(data)))
    with pieces_of(piece):
        return list(run_chunks("-", options=opts))


def _spooled():
    return set(glob.glob(os.path.join(tempfile.gettempdir(), "orthopost-stdin-*")))


@pytest.mark.parametrize("kind", ["general", "fast"])
def test_standard_input_is_read_in_pieces(monkeypatch, kind):
    """Standard input spooled to a file in blocks: the chunks of the whole read of it, the
    hash of its bytes, the temporary file removed."""
    from .test_pieces import programs
    text = general_program(12) if kind == "general" else programs()["hsm-g61.ngc"]
    data = text.encode()
    base = replace(Options(), chunk_samples=400, prefetch=0)
    want = _stdin_items(monkeypatch, data, base, 0)
    before = _spooled()
    with small_pieces(9, 500):
        got = _stdin_items(monkeypatch, data, base, 1 << 20)
    exact(got, want, kind)
    assert got[-1].source.path == "<stdin>"
    assert got[-1].source.sha256 == hashlib.sha256(data).hexdigest()
    assert _spooled() == before


def test_standard_input_too_large(monkeypatch):
    base = replace(Options(), prefetch=0, gcode=GcodeOptions(max_file_bytes=100))
    got = _stdin_items(monkeypatch, general_program(3).encode(), base, 1 << 20)
    want = _stdin_items(monkeypatch, general_program(3).encode(), base, 0)
    assert [d.code for d in got[-1].diagnostics] == ["IO007"]
    exact(got, want)


_CHILD = textwrap.dedent("""
    import sys, time
    import orthopost
    t = time.process_time()
    rep = orthopost.check(sys.argv[1], stream=True, max_step=0.1, chunk_samples=20_000)
    with open("/proc/self/status") as f:
        hwm = next(int(l.split()[1]) for l in f if l.startswith("VmHWM:"))
    print(rep.summary.n_samples, hwm)
""")


@pytest.mark.slow
def test_streamed_check_of_a_general_program_has_flat_peak_memory(tmp_path):
    """VmHWM of a streamed check of a general-interpreter program of N and 4N lines (25 k
    and 100 k lines, 0.2 M and 0.9 M samples) stays within 10 %."""
    peaks = []
    for cells in (1000, 4000):
        path = tmp_path / f"{cells}.ngc"
        path.write_text(general_program(cells))
        out = subprocess.run([sys.executable, "-c", _CHILD, str(path)], capture_output=True,
                             text=True, check=True, cwd=ROOT, timeout=600).stdout.split()
        peaks.append((int(out[0]), int(out[1]) / 1024.0))
    (n1, m1), (n4, m4) = peaks
    assert n4 > 3.5 * n1 > 150_000
    assert m4 < 1.1 * m1, peaks
