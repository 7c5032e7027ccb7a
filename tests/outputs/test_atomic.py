"""Atomic writes: all or nothing, never over an input."""

from __future__ import annotations

import os

import pytest

from orthopost.outputs.atomic import OutputRefused, atomic_open, atomic_write, check_not_input


def test_writes_bytes_and_callables(tmp_path):
    p = tmp_path / "a.txt"
    atomic_write(p, b"hello")
    assert p.read_bytes() == b"hello"
    atomic_write(p, lambda f: f.write(b"again"))
    assert p.read_bytes() == b"again"
    assert sorted(os.listdir(tmp_path)) == ["a.txt"]


def test_exception_mid_write_leaves_the_old_file_and_no_temporary(tmp_path):
    p = tmp_path / "out.bin"
    p.write_bytes(b"previous")

    def half(f):
        f.write(b"partial data")
        raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError):
        atomic_write(p, half)
    assert p.read_bytes() == b"previous"
    assert sorted(os.listdir(tmp_path)) == ["out.bin"]
    q = tmp_path / "new.bin"
    with pytest.raises(KeyboardInterrupt):
        with atomic_open(q) as f:
            f.write(b"x")
            raise KeyboardInterrupt
    assert not q.exists() and sorted(os.listdir(tmp_path)) == ["out.bin"]


def test_refuses_an_input_file_by_any_spelling_or_hard_link(tmp_path):
    src = tmp_path / "prog.ngc"
    src.write_text("G0 X1\n")
    link = tmp_path / "alias.ngc"
    os.link(src, link)
    for target in (src, tmp_path / "." / "prog.ngc", link):
        with pytest.raises(OutputRefused) as exc:
            atomic_write(target, b"oops", inputs=[str(src)])
        assert exc.value.code == "IO004"
    assert src.read_text() == "G0 X1\n"
    # pseudo inputs and other files are fine
    check_not_input(tmp_path / "other.ngc", ["-", "<stdin>", None, str(src)])


def test_new_file_gets_normal_permissions(tmp_path):
    p = tmp_path / "perm.txt"
    umask = os.umask(0o022)
    try:
        atomic_write(p, b"x")
    finally:
        os.umask(umask)
    assert (p.stat().st_mode & 0o777) == 0o644
