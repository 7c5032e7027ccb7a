"""read_program on large files: the SHA-256 computed in a thread beside the reading.

Oracle: hashlib on the file's bytes, computed here; and the same program read from
a small file (hashed inline) or given as text must give the same Toolpath.
"""

from __future__ import annotations

import hashlib

import numpy as np

from orthopost.gcode import interpret, read_program, source


def _program(n: int) -> bytes:
    lines = ["G21 G90 G94", "G1 Z-1 F600"]
    lines += [f"X{i % 997 * 0.013:.3f} Y{i % 613 * 0.021:.3f}" for i in range(n)]
    return ("\n".join(lines) + "\nM2\n").encode()


def test_large_file_hash_and_toolpath(tmp_path):
    data = _program(120_000)
    assert len(data) >= source.HASH_THREAD_BYTES
    p = tmp_path / "big.ngc"
    p.write_bytes(data)
    tp = read_program(str(p))
    assert tp.source.sha256 == hashlib.sha256(data).hexdigest()
    assert tp.source.path == str(p) and tp.source.n_lines == data.count(b"\n")
    ref = interpret(data.decode(), str(p))
    assert np.array_equal(tp.end, ref.end) and np.array_equal(tp.line, ref.line)
    assert not tp.end.flags.writeable  # still a proper Toolpath (read-only arrays)
    assert tp.diagnostics == ref.diagnostics


def test_large_file_through_the_general_interpreter(tmp_path):
    data = _program(60_000).replace(b"G1 Z-1 F600", b"#1=600\nG1 Z-1 F#1")  # not the fast path
    p = tmp_path / "param.ngc"
    p.write_bytes(data)
    tp = read_program(str(p))
    assert tp.source.sha256 == hashlib.sha256(data).hexdigest()
    assert len(tp) == 60_001


def test_large_bad_file_keeps_its_diagnostic_and_hash(tmp_path):
    data = _program(60_000) + b"G1 X\xff\n"
    p = tmp_path / "bad.ngc"
    p.write_bytes(data)
    tp = read_program(str(p))
    assert tp.source.sha256 == hashlib.sha256(data).hexdigest()
    (d,) = tp.diagnostics
    assert d.code == "IO002" and d.line == data.count(b"\n") and d.column == 5


def test_small_and_large_files_read_alike(tmp_path, monkeypatch):
    data = _program(2_000)
    p = tmp_path / "p.ngc"
    p.write_bytes(data)
    small = read_program(str(p))
    monkeypatch.setattr(source, "HASH_THREAD_BYTES", 1)
    large = read_program(str(p))
    assert small.source == large.source
    assert np.array_equal(small.end, large.end) and small.events == large.events


def test_read_at_most(tmp_path):
    p = tmp_path / "f.bin"
    p.write_bytes(b"x" * 1000)
    with open(p, "rb") as f:
        assert source._read_at_most(f, 10_000) == b"x" * 1000
    with open(p, "rb") as f:
        assert source._read_at_most(f, 1001) == b"x" * 1000
    with open(p, "rb") as f:
        assert source._read_at_most(f, 1000) == b"x" * 1000
    with open(p, "rb") as f:
        assert source._read_at_most(f, 10) == b"x" * 10
    with open(p, "rb") as f, open(p, "ab") as g:  # grows after the size is taken
        real_fstat = source.os.fstat
        size = real_fstat(f.fileno())
        g.write(b"y" * 500)
        g.flush()
        source.os.fstat = lambda fd: size
        try:
            assert source._read_at_most(f, 1200) == b"x" * 1000 + b"y" * 200
        finally:
            source.os.fstat = real_fstat
    with open("/dev/zero", "rb") as f:  # not a regular file: read up to n
        assert source._read_at_most(f, 3000) == bytes(3000)


def test_limit_still_applies(tmp_path):
    p = tmp_path / "big.ngc"
    p.write_bytes(b"G0 X1\n" * 100)
    from orthopost.gcode import GcodeOptions
    tp = read_program(str(p), GcodeOptions(max_file_bytes=599))
    assert [d.code for d in tp.diagnostics] == ["IO007"]
    tp = read_program(str(p), GcodeOptions(max_file_bytes=600))
    assert "IO007" not in [d.code for d in tp.diagnostics] and len(tp) == 100
