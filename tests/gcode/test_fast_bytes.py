"""read_program hands ASCII LF files to the fast path as bytes (no decoded copy).

Oracle: the general interpreter on the decoded text (``interpret(..., fast=False)``);
the bytes path must give the same Toolpath, and every file it must not take (CR line
ends, NUL bytes, non-ASCII text, a bad tool direction) must behave as before.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from orthopost.gcode import GcodeOptions, interpret, read_program, source
from tests.conftest import gen_hsm
from tests.gcode.test_fast import differences


@pytest.fixture(autouse=True)
def strict_fast_path(monkeypatch):
    import orthopost.gcode.fast as fast
    monkeypatch.setattr(fast, "STRICT", True)


def _same_as_general(path, options=GcodeOptions()):
    tp = read_program(str(path), options)
    text = path.read_bytes().decode("utf-8").replace("\r\n", "\n")
    ref = interpret(text, str(path), options, sha256=tp.source.sha256, fast=False)
    assert not differences(tp, ref), differences(tp, ref)[:3]
    return tp


@pytest.mark.parametrize("lines", [300, 60_000])  # inline hash, and hashed in a thread
def test_generated_program_read_from_bytes(tmp_path, monkeypatch, lines):
    text = gen_hsm().generate(lines, seed=5)
    p = tmp_path / "hsm.ngc"
    p.write_text(text)
    taken = []
    real = source._fast_bytes

    def spy(*a, **k):
        tp = real(*a, **k)
        taken.append(tp is not None)
        return tp

    monkeypatch.setattr(source, "_fast_bytes", spy)
    tp = _same_as_general(p)
    assert taken == [True]
    assert (len(p.read_bytes()) >= source.HASH_THREAD_BYTES) == (lines > 1000)
    kept = read_program(str(p), GcodeOptions(keep_text=True))
    assert kept.source.text == text  # keep_text still gets the text (decoded from the bytes)
    assert isinstance(kept.source.text, str)
    assert tp.end.base is tp.start.base  # one buffer, two read-only views
    assert not tp.start.flags.writeable and not tp.end.flags.writeable
    assert np.array_equal(tp.start[1:], tp.end[:-1]) and not tp.start[0].any()


def test_comments_and_missing_end_read_from_bytes(tmp_path):
    p = tmp_path / "c.ngc"
    p.write_text("(first) G0 X1 ; rest\nG1 F100 X2 (a)(b)\n")  # no M2: GC022 with its line text
    tp = _same_as_general(p)
    assert [d.code for d in tp.diagnostics] == ["GC022"]
    assert tp.diagnostics[0].text == "G1 F100 X2 (a)(b)"


@pytest.mark.parametrize("data,code", [
    (b"G0 X1\r\nG0 X2\r\nM2\r\n", None),  # CRLF: decoded, then read
    (b"G0 X1 (a\x00b)\nM2\n", "IO003"),  # NUL in a comment: still a binary file
    ("G0 X1 (\u00e9)\nM2\n".encode(), None),  # UTF-8: decoded, general interpreter
])
def test_files_the_bytes_path_leaves_alone(tmp_path, data, code):
    p = tmp_path / "x.ngc"
    p.write_bytes(data)
    tp = read_program(str(p))
    assert [d.code for d in tp.diagnostics if d.code == code] == ([code] if code else [])
    if code is None:
        _same_as_general(p)


def test_bad_tool_direction_still_raises(tmp_path):
    p = tmp_path / "x.ngc"
    p.write_text("G0 X1\nM2\n")
    opts = dataclasses.replace(GcodeOptions(), tool_direction=(0.0, 0.0, 2.0))
    with pytest.raises(ValueError, match="tool_direction"):
        read_program(str(p), opts)
