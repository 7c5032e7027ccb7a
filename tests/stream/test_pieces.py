"""A streamed run reading its program in pieces (``_stream_run.PIECE_BYTES``) gives what the
whole read gives (issue 6): the same chunks and Summary bit for bit, the same report,
joint program, trajectory and MCAP trace byte for byte, for pieces down to one line
(cuts inside runs of arcs, at tool changes, G64 changes and dwells).

Oracles: the streamed run of the program interpreted whole (``PIECE_BYTES = 0``, the
general interpreter's or the whole fast read, itself tested against the whole-file run
in test_streamed.py); ``slice_result`` of the whole-file run within 1e-9; the file's
SHA-256 by hashlib and its line count by ``str.count``.
"""

from __future__ import annotations

import contextlib
import hashlib
from dataclasses import fields, is_dataclass, replace

import numpy as np
import pytest

import orthopost
import orthopost._stream_run as sr
from orthopost.gcode import GcodeOptions
from orthopost.pipeline import Options, run
from orthopost.stream import Restart, Summary, run_chunks, slice_result, summary_of

from ._programs import programs
from .test_streamed import same, ties_like
from tests.conftest import gen_hsm

#: piece sizes in bytes: one line a piece, a few lines, a few hundred, one piece
PIECES = (1, 37, 400, 1 << 20)


def exact(x, y, where=""):
    """x == y to the bit: arrays (dtype, shape, bytes), dataclasses field by field."""
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        assert isinstance(x, np.ndarray) and isinstance(y, np.ndarray), where
        assert x.dtype == y.dtype and x.shape == y.shape, where
        assert x.tobytes() == y.tobytes(), where
    elif is_dataclass(x) and not isinstance(x, type):
        assert type(x) is type(y), where
        for f in fields(x):
            if f.name in ("machine", "options"):
                continue
            exact(getattr(x, f.name), getattr(y, f.name), f"{where}.{f.name}")
    elif isinstance(x, (tuple, list)):
        assert len(x) == len(y), f"{where}: {len(x)} != {len(y)}"
        for i, (u, v) in enumerate(zip(x, y)):
            exact(u, v, f"{where}[{i}]")
    elif isinstance(x, dict):
        assert x.keys() == y.keys(), where
        for k in x:
            exact(x[k], y[k], f"{where}[{k}]")
    elif isinstance(x, float) and isinstance(y, float) and np.isnan(x):
        assert np.isnan(y), where
    else:
        assert x == y, f"{where}: {x!r} != {y!r}"


def after_restart(items):
    """The items after the last Restart (all of them if none)."""
    k = max((i for i, x in enumerate(items) if isinstance(x, Restart)), default=-1)
    return items[k + 1:]


@contextlib.contextmanager
def pieces_of(size: int):
    """Read programs in pieces of ``size`` bytes (0: whole) inside the block."""
    saved, sr.PIECE_BYTES = sr.PIECE_BYTES, size
    try:
        yield
    finally:
        sr.PIECE_BYTES = saved


def _items(name, text, opts, piece, path=None):
    with pieces_of(piece):
        return list(run_chunks(path or name, options=opts, text=None if path else text))


def _header_program(tmp_path):
    """gen_hsm with its header (tool table, G43 offsets, tool changes, dwells) and G64 P
    switched on and off along the program."""
    gh = gen_hsm()
    lines = gh.generate(1500, seed=11, header=True).splitlines(keepends=True)
    for k in range(120, len(lines) - 5, 170):
        lines.insert(k, "G64 P0.02\n" if (k // 170) % 2 else "G61\n")
    lines.insert(400, "G4 P0.2\n")
    tbl = tmp_path / "t.tbl"
    tbl.write_text(gh.tool_table(False))
    return "".join(lines), GcodeOptions(tool_table=str(tbl))


FAST = ["hsm-g64.ngc", "hsm-g61.ngc", "zigzag-g64.ngc", "zigzag-g61.1.ngc", "dwells-tools.ngc",
        "fast-feeds.ngc", "many-warnings.ngc"]


@pytest.mark.parametrize("name", FAST)
@pytest.mark.parametrize("chunk", [3, 60, 700])
def test_pieces_give_the_whole_reads_chunks(name, chunk):
    text = programs()[name]
    base = replace(Options(), chunk_samples=chunk, prefetch=0)
    want = _items(name, text, base, 0)
    assert isinstance(want[-1], Summary)
    whole = run(name, options=base, text=text)
    for piece in PIECES:
        got = _items(name, text, base, piece)
        assert not any(isinstance(x, Restart) for x in got), (name, piece)
        exact(got, want, f"{name} pieces of {piece}")
    # and the oracle of the chunk contract, for the smallest pieces (ties_like: the sign of
    # the acceleration at a stop between equal and opposite steps)
    for c in got[:-1]:
        a = c.span.first_segment
        want_c = slice_result(whole, a, a + len(c.toolpath))
        same(ties_like(c, want_c), want_c, f"{name} chunk {a}")
    same(got[-1], summary_of(whole), f"{name} summary")


@pytest.mark.parametrize("jerk,law", [(True, "safe"), (False, "programmed"), (False, "constant")])
def test_pieces_under_every_time_law(jerk, law):
    text = programs()["dwells-tools.ngc"] if jerk else programs()["hsm-g64.ngc"]
    base = replace(Options(), chunk_samples=50, prefetch=0, jerk=jerk, feed_mode=law)
    want = _items("p", text, base, 0)
    for piece in (1, 200):
        exact(_items("p", text, base, piece), want, f"{law} {piece}")


def test_file_pieces_and_their_source(tmp_path):
    """A file read in pieces: the Source's hash is hashlib's of the file, its line count
    the file's, and every chunk and the Summary are the whole read's; a last line without
    a line feed and lines longer than a piece too."""
    text, gopts = _header_program(tmp_path)
    text = text.rstrip("\n")  # no final line feed
    src = tmp_path / "p.ngc"
    src.write_bytes(text.encode())
    base = replace(Options(), chunk_samples=900, prefetch=0, gcode=gopts, max_step=0.05)
    want = _items(str(src), None, base, 0, path=str(src))
    assert len(want) > 10
    sha = hashlib.sha256(src.read_bytes()).hexdigest()
    for piece in (5, 999, 1 << 16):
        got = _items(str(src), None, base, piece, path=str(src))
        assert not any(isinstance(x, Restart) for x in got)
        exact(got, want, f"pieces of {piece}")
        assert got[-1].source.sha256 == sha and got[-1].source.n_lines == text.count("\n") + 1
        assert all(c.source == got[-1].source for c in got[:-1])  # known from the first chunk


def _post_files(tmp, tag, src, opts, piece, **kw):
    out = tmp / tag
    out.mkdir()
    files = {"program": out / "j.ngc", "trace": out / "t.mcap", "report": out / "r.json",
             "samples": out / "s.csv"}
    with pieces_of(piece):
        rep = orthopost.post(src, files["program"], trace=files["trace"], report=files["report"],
                             samples=files["samples"], stream=True, options=opts, force=True, **kw)
    return rep, {k: (p.read_bytes() if p.exists() else None) for k, p in files.items()}, out


def _reports(rep):
    from orthopost.outputs.junit import junit_bytes
    from orthopost.outputs.report import report_bytes, run_report
    from orthopost.outputs.sarif import sarif_bytes

    d = [rep.to_dict()]
    return report_bytes(run_report(d, orthopost.machine.default_machine())), junit_bytes(d), \
        sarif_bytes(d)


@pytest.mark.parametrize("name", ["dwells-tools.ngc", "hsm-g64.ngc", "stroke.ngc"])
def test_post_writes_the_same_bytes_from_pieces(tmp_path, name):
    """Joint program, MCAP trace, trajectory, JSON report; and the JSON, JUnit and SARIF
    reports of the check: byte for byte those of the whole read."""
    src = tmp_path / name
    src.write_text(programs()[name])
    base = replace(Options(), chunk_samples=120)
    rep0, want, _ = _post_files(tmp_path, "whole", str(src), base, 0)
    assert want["trace"] and want["report"] and want["samples"]
    for piece in (1, 64, 5000):
        rep, got, out = _post_files(tmp_path, f"p{piece}", str(src), base, piece)
        assert rep.verdict == rep0.verdict
        for k in want:
            assert got[k] == want[k], (name, piece, k)
        assert _reports(rep) == _reports(rep0)
        assert sorted(p.name for p in out.iterdir()) == ["j.ngc", "r.json", "s.csv", "t.mcap"]


def test_a_refusal_after_chunks_restarts_with_the_whole_read(tmp_path):
    """A parameter (#1, the general interpreter's) near the end: the chunks read in
    pieces before it are void (Restart), then come the whole read's; a streamed post
    writes the whole read's files and leaves no temporary behind."""
    lines = programs()["hsm-g61.ngc"].splitlines(keepends=True)
    lines.insert(len(lines) - 3, "#1=5\nG1 X[#1] F500\n")
    text = "".join(lines)
    base = replace(Options(), chunk_samples=80, prefetch=0)
    got = _items("p", text, base, 200)
    k = [i for i, x in enumerate(got) if isinstance(x, Restart)]
    assert len(k) == 1 and k[0] > 2  # chunks went out before the refusal
    want = _items("p", text, base, 0)
    exact(after_restart(got), want)
    same(got[-1], summary_of(run("p", options=base, text=text)), "summary")
    src = tmp_path / "p.ngc"
    src.write_text(text)
    _, files0, _ = _post_files(tmp_path, "whole", str(src), base, 0)
    seen = []
    rep, files, out = _post_files(tmp_path, "pieces", str(src), base, 200,
                                  on_chunk=lambda c: seen.append(c.span.first_segment))
    assert files == files0
    assert seen.count(0) == 2  # the chunks again from the first
    assert sorted(p.name for p in out.iterdir()) == ["j.ngc", "r.json", "s.csv", "t.mcap"]


def test_a_refusal_in_the_first_piece_reads_whole_without_a_restart():
    text = "#1=2\n" + programs()["hsm-g61.ngc"]
    base = replace(Options(), chunk_samples=80, prefetch=0)
    got = _items("p", text, base, 1 << 20)
    assert not any(isinstance(x, Restart) for x in got)
    exact(got, _items("p", text, base, 0))


@pytest.mark.parametrize("piece", [1, 300])
def test_the_sample_limits_over_pieces(piece):
    """GC023 read in pieces: the whole read's diagnostic (the whole program's total and
    its longest move), after a Restart when chunks went out first."""
    text = programs()["hsm-g61.ngc"]
    lines = text.splitlines(keepends=True)
    lines.insert(len(lines) - 3, "G1 X90 Y90 F500\nG1 X-90 Y-90\n")  # two long moves
    text = "".join(lines)
    for limits in ({"max_samples": 400}, {"max_streamed_samples": 2000}):
        base = replace(Options(), chunk_samples=100, prefetch=0, **limits)
        want = _items("p", text, base, 0)
        assert "GC023" in {d.code for d in want[-1].diagnostics}
        got = _items("p", text, base, piece)
        exact(after_restart(got), want, str(limits))
        if piece == 1:  # found at the long moves or the end, after the first chunks
            assert any(isinstance(x, Restart) for x in got)
