"""Reading program files: bytes -> text -> :func:`interpret`.

:func:`read_program` never raises on bad user input: a missing file is an
IO001 diagnostic and an empty Toolpath, invalid UTF-8 an IO002 at the line and
column of the first bad byte, NUL bytes (binary files) an IO003.
"""

from __future__ import annotations

import hashlib
import sys

from ..diagnostics import make
from .options import GcodeOptions

__all__ = ["read_program", "decode", "empty_toolpath"]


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


def empty_toolpath(file: str, sha: str, diagnostics, n_lines: int = 0):
    from .toolpath import Source, toolpath_from_records
    return toolpath_from_records([], Source(file, sha, n_lines), diagnostics=diagnostics)


def read_program(path: str, options: GcodeOptions = GcodeOptions(), *, text: str | None = None):
    """Read and interpret a program file (``"-"`` reads standard input).

    With ``text``, ``path`` is only the program's name and no file is read.
    """
    from . import interpret
    if text is not None:
        sha = hashlib.sha256(text.encode("utf-8")).hexdigest()
        if "\r" in text:
            text = text.replace("\r\n", "\n").replace("\r", "\n")
        return interpret(text, path, options, sha256=sha)
    name = "<stdin>" if path == "-" else path
    limit = options.max_file_bytes
    try:
        if path == "-":
            data = sys.stdin.buffer.read(limit + 1)
        else:
            with open(path, "rb") as f:
                data = f.read(limit + 1)
    except OSError as exc:
        reason = exc.strerror or str(exc)
        return empty_toolpath(name, "", [make("IO001", f"cannot read {name}: {reason}", file=name)])
    if len(data) > limit:
        return empty_toolpath(name, "", [make(
            "IO007", f"{name} is larger than {limit:,} bytes (GcodeOptions.max_file_bytes); "
                     "not read", file=name)])
    sha = hashlib.sha256(data).hexdigest()
    decoded, diags = decode(data, name)
    if decoded is None:
        return empty_toolpath(name, sha, diags, data.count(b"\n") + 1)
    return interpret(decoded, name, options, sha256=sha)
