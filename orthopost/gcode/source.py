"""Reading program files: bytes -> text -> :func:`interpret`.

:func:`read_program` never raises on bad user input: a missing file is an
IO001 diagnostic and an empty Toolpath, invalid UTF-8 an IO002 at the line and
column of the first bad byte, NUL bytes (binary files) an IO003.

A file whose bytes are plain ASCII text with LF line ends (no CR, no NUL, as CAM
output is) goes to the fast path (:func:`.fast.try_fast`) as bytes, not decoded:
the tokenizer reads them in place, and a decoded copy (the program's size again,
first-touched memory) is made only for the general interpreter, when the fast
path leaves the program to it.

A file of ``HASH_THREAD_BYTES`` or more is hashed (SHA-256 of the raw bytes,
``Source.sha256``) in a thread while it is decoded and interpreted: hashlib
releases the GIL, so on a multi-core machine the hash costs no wall time.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import stat
import sys
import threading

from ..diagnostics import make
from .options import GcodeOptions

__all__ = ["read_program", "decode", "empty_toolpath", "line_pieces"]


def decode(data: bytes, file: str):
    """Decode program bytes; returns (text or None, diagnostics).

    CRLF and lone CR line ends become LF; a UTF-8 byte-order mark is dropped.
    """
    nul = data.find(b"\x00")
    if nul >= 0:
        line = data.count(b"\n", 0, nul) + 1
        col = nul - (data.rfind(b"\n", 0, nul) + 1) + 1
        return None, [make("IO003", "file contains NUL bytes: not a text program", file=file,
                           line=line, column=col)]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        pos = exc.start
        line = data.count(b"\n", 0, pos) + 1
        col = pos - (data.rfind(b"\n", 0, pos) + 1) + 1
        return None, [make("IO002", f"byte 0x{data[pos]:02x} is not valid UTF-8", file=file,
                           line=line, column=col)]
    if text.startswith("\ufeff"):
        text = text[1:]
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    return text, []


def _read_at_most(f, n: int) -> bytes:
    """Up to ``n`` bytes of ``f``; a regular file is read into a buffer of its own size.

    (``f.read(n)`` allocates ``n`` bytes first: 1 GiB for every program, which
    tracemalloc counts even though the pages are never touched.)
    """
    st = os.fstat(f.fileno())
    if not stat.S_ISREG(st.st_mode) or st.st_size >= n:
        return f.read(n)
    data = f.read(st.st_size + 1)
    if len(data) > st.st_size:  # it grew since fstat: the rest, up to n in all
        data += f.read(n - len(data))
    return data


def _fast_bytes(data: bytes, name: str, options: GcodeOptions, sha256: str):
    """The fast path on the file's bytes, or None (not ASCII LF text, or left to the general).

    What :func:`interpret` would do with the decoded text (the same Toolpath);
    a ``tool_direction`` that :func:`interpret` refuses is left to it.
    """
    # (the fast path refuses bytes that are not ASCII, carriage returns and NULs: decode()
    # then has a CR to convert, an IO002 or IO003 to report, UTF-8 to decode)
    d = options.tool_direction
    if d is not None and (len(d) != 3 or abs(sum(c * c for c in d) ** 0.5 - 1.0) > 1e-9):
        return None  # interpret() raises its ValueError
    from .fast import try_fast
    return try_fast(data, name, options, sha256=sha256)


def empty_toolpath(file: str, sha: str, diagnostics, n_lines: int = 0):
    from .toolpath import Source, toolpath_from_records
    return toolpath_from_records([], Source(file, sha, n_lines), diagnostics=diagnostics)


def too_large(name: str, limit: int):
    """The empty Toolpath with the IO007 error of a program above ``limit`` bytes."""
    return empty_toolpath(name, "", [make(
        "IO007", f"{name} is larger than {limit:,} bytes (GcodeOptions.max_file_bytes); "
                 "not read", file=name)])


def read_program(path: str, options: GcodeOptions = GcodeOptions(), *, text: str | None = None,
                 name: str | None = None):
    """Read and interpret a program file (``"-"`` reads standard input).

    With ``text``, ``path`` is only the program's name and no file is read.
    ``name`` is the name the Toolpath and diagnostics give the file (default
    ``path``; ``"<stdin>"`` for ``"-"``).
    """
    from . import interpret
    if text is not None:
        sha = hashlib.sha256(text.encode("utf-8")).hexdigest()
        if "\r" in text:
            text = text.replace("\r\n", "\n").replace("\r", "\n")
        return interpret(text, path, options, sha256=sha)
    name = name or ("<stdin>" if path == "-" else path)
    limit = options.max_file_bytes
    try:
        if path == "-":
            data = sys.stdin.buffer.read(limit + 1)
        else:
            with open(path, "rb") as f:
                data = _read_at_most(f, limit + 1)
    except OSError as exc:
        reason = exc.strerror or str(exc)
        return empty_toolpath(name, "", [make("IO001", f"cannot read {name}: {reason}", file=name)])
    if len(data) > limit:
        return too_large(name, limit)
    if len(data) < HASH_THREAD_BYTES:
        sha = hashlib.sha256(data).hexdigest()
        tp = _fast_bytes(data, name, options, sha)
        if tp is not None:
            return tp
        decoded, diags = decode(data, name)
        if decoded is None:
            return empty_toolpath(name, sha, diags, data.count(b"\n") + 1)
        return interpret(decoded, name, options, sha256=sha)
    # a large file: hashed in a thread (hashlib releases the GIL) while it is decoded and
    # interpreted; the Toolpath then gets the hash (its Source is the only place it goes)
    digest: list = []

    def hash_bytes(raw: bytes):
        digest.append(hashlib.sha256(raw).hexdigest())

    hasher = threading.Thread(target=hash_bytes, args=(data,), name="read_program-sha256",
                              daemon=True)
    hasher.start()
    try:
        tp = _fast_bytes(data, name, options, _PENDING)
        if tp is None:
            decoded, diags = decode(data, name)
            if decoded is None:
                hasher.join()
                return empty_toolpath(name, digest[0], diags, data.count(b"\n") + 1)
            del data  # the bytes are not needed any more (the hasher holds them while it runs)
            tp = interpret(decoded, name, options, sha256=_PENDING)
    finally:
        hasher.join()
    return dataclasses.replace(tp, source=dataclasses.replace(tp.source, sha256=digest[0]))


#: Files of at least this many bytes are hashed in a thread, beside the reading.
HASH_THREAD_BYTES = 1 << 20
_PENDING = "<sha256 pending>"


def line_pieces(read, size: int, nl):
    """Yield ``(piece, last)``: the text ``read(size)`` returns, in pieces of whole lines.

    A piece holds about ``size`` characters (more when one line is longer) and ends with
    the line feed ``nl``, except the last, which holds the rest (possibly empty, for an
    empty text).
    """
    buf = read(size)
    while True:
        more = read(size)
        if not more:
            break
        cut = buf.rfind(nl)
        if cut < 0:  # a line longer than a piece: read on
            buf += more
            continue
        piece, buf = buf[:cut + 1], buf[cut + 1:] + more
        yield piece, False
    yield buf, True
