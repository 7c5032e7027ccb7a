"""The general interpreter in bounded memory: lines lexed lazily, segments handed on in pieces.

:func:`read_pieces` is :func:`~orthopost.gcode.read_program` for a streamed run
(docs/gcode.md "Bounded memory"): instead of every lexed line of the program
(:func:`~.control.build_program`) and every segment record of the run, it
keeps

* a **line index**: the program text is scanned once in pieces of whole lines
  (:data:`LINE_PIECE` bytes), hashing the raw bytes, counting the lines and
  lexing only the lines that may hold an O-word statement (they hold an ``o``);
  of the O-word statements the links need (all but ``call`` and ``return``) the
  keyword and label are kept (:func:`~.control.link_program` links them as it
  links a whole program's lines), and of every line the byte offset of its piece.
  :class:`LazyLines` then lexes a line when the interpreter reaches it, from a
  few cached pieces re-read from the file (or cut from the text), so loops and
  subroutine calls find their lines again without keeping every parsed line;
* the **segments in pieces**: the interpreter (:meth:`.Interpreter.steps`)
  stops after the block at which :data:`PIECE_SEGMENTS` segments are held; they
  become one Toolpath piece (events indexed within it, as the fast path's
  pieces are), and are dropped from the interpreter.

The pieces concatenate to the Toolpath :func:`~orthopost.gcode.interpret` makes
of the whole text, bit for bit, with the same diagnostics (the generator's
return value, at its end: repeated problems are counted over the whole run).
No numerics here.
"""

from __future__ import annotations

import bisect
import hashlib
from collections import OrderedDict
from dataclasses import dataclass

from ..diagnostics import make
from .control import Program, link_program
from .lexer import Line, lex_line
from .options import GcodeOptions
from .source import line_pieces

__all__ = [
    "LINE_PIECE",
    "PIECE_SEGMENTS",
    "LazyLines",
    "ProgramPieces",
    "read_pieces",
    "scan_file",
    "scan_text",
]

#: bytes (characters for a text) of program read at a time, by the scan and when a line is
#: looked up again; whole lines (a line longer than that makes a longer piece)
LINE_PIECE = 1 << 14
#: pieces of the lazily read program cached (each lexed as far as it was reached)
CACHED_PIECES = 8
#: segments the interpreter holds before it hands them on as one Toolpath piece
PIECE_SEGMENTS = 4096


class _NotText(Exception):
    """The file is not UTF-8 text without NULs (the whole read reports where)."""


def _convert(s: str) -> str:
    if "\r" in s:
        s = s.replace("\r\n", "\n").replace("\r", "\n")
    return s


class _FileText:
    """A program file's text by byte offsets (``decode``'s text: BOM dropped, CRs converted)."""

    def __init__(self, path: str):
        self.f = open(path, "rb")  # noqa: SIM115 - read as the interpreter goes (closed by close())

    def read(self, a: int, b: int) -> str:
        self.f.seek(a)
        s = self.f.read(b - a).decode("utf-8")
        if a == 0 and s.startswith("\ufeff"):
            s = s[1:]
        return _convert(s)

    def close(self):
        self.f.close()


class _StrText:
    """A program given as text, by character offsets (CRs converted piece by piece)."""

    def __init__(self, text: str):
        self.text = text

    def read(self, a: int, b: int) -> str:
        return _convert(self.text[a:b])

    def close(self):
        pass


def _cuts(read, size: int, nl):
    """Yield ``(offset, raw piece, last)``: :func:`~.source.line_pieces` of ``read`` with
    each piece's offset from the start."""
    off = 0
    for piece, last in line_pieces(read, size, nl):
        yield off, piece, last
        off += len(piece)


#: O-word statements the links leave alone (resolved when they run)
_UNLINKED = frozenset({"call", "return"})


class _OLine:
    """What :func:`~.control.link_program` reads of an O-word line (``line.oword``'s
    keyword and name): kept for the linked statements instead of their Line."""

    __slots__ = ("keyword", "name")

    def __init__(self, keyword, name):
        self.keyword, self.name = keyword, name

    @property
    def oword(self):
        return self


@dataclass
class _Scan:
    offsets: list  # piece k is [offsets[k], offsets[k + 1])
    firsts: list  # line index of piece k's first line
    n: int  # lines (text.split("\n"))
    owords: dict  # line index -> _OLine, the linked O-word statements
    long: list  # (line number, length, first 80 characters): lines over max_line_length
    ends_lf: bool
    sha256: str


def _scan(pieces, lim, decode=None, h=None) -> _Scan:
    offsets, firsts, owords, long = [], [], {}, []
    base = 0
    end = 0
    tail = ""
    for off, raw, last in pieces:
        if h is not None:
            h.update(raw)
        if decode is not None:
            s = decode(off, raw)
        else:
            s = _convert(raw)
        offsets.append(off)
        firsts.append(base)
        end = off + len(raw)
        lines = s.split("\n")
        if not last:
            lines.pop()  # the piece ends with its line feed
        for j, t in enumerate(lines):
            if lim is not None and len(t) > lim:
                long.append((base + j + 1, len(t), t[:80]))
            elif "o" in t or "O" in t:
                ow = lex_line(t, base + j + 1).oword
                if ow is not None and ow.keyword not in _UNLINKED:
                    owords[base + j] = _OLine(ow.keyword, ow.name)
        base += len(lines)
        if s:
            tail = s[-1]
    offsets.append(end)
    return _Scan(offsets, firsts, base, owords, long, tail == "\n", h.hexdigest() if h else "")


def _decode_bytes(off: int, raw: bytes) -> str:
    if b"\x00" in raw:
        raise _NotText()
    try:
        s = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise _NotText() from None
    if off == 0 and s.startswith("\ufeff"):
        s = s[1:]
    return _convert(s)


def scan_file(path: str, lim: int | None, size: int | None = None) -> _Scan | None:
    """The line index of a program file, or None when it is not UTF-8 text (NULs, a bad byte)
    or cannot be read (the whole read reports it)."""
    try:
        with open(path, "rb") as f:
            return _scan(_cuts(f.read, size or LINE_PIECE, b"\n"), lim, _decode_bytes,
                         hashlib.sha256())
    except (_NotText, OSError):
        return None


def scan_text(text: str, lim: int | None, size: int | None = None) -> _Scan:
    """The line index of a program given as text (``sha256`` left to the caller)."""
    pos = [0]

    def read(n):
        s = text[pos[0]:pos[0] + n]
        pos[0] += len(s)
        return s
    return _scan(_cuts(read, size or LINE_PIECE, "\n"), lim)


class _Piece:
    __slots__ = ("hi", "lexed", "lo", "texts")

    def __init__(self, lo, texts):
        self.lo, self.hi, self.texts = lo, lo + len(texts), texts
        self.lexed = [None] * len(texts)


class LazyLines:
    """The lines of a program (index ``i``: source line ``i + 1``), lexed when looked up.

    A sequence as ``Program.lines`` is (``len``, indexing, iteration; a slice is an
    iterator), holding the O-word lines and a few pieces of the text
    (:data:`CACHED_PIECES`, least recently used dropped).
    """

    def __init__(self, text, scan: _Scan, lim: int | None):
        self._text, self._scan, self._lim = text, scan, lim
        self._cache: OrderedDict = OrderedDict()
        self._cur = _Piece(0, [])

    def __len__(self) -> int:
        return self._scan.n

    def __getitem__(self, i):
        if isinstance(i, slice):
            return (self[k] for k in range(*i.indices(self._scan.n)))
        n = self._scan.n
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(i)
        p = self._cur
        if not p.lo <= i < p.hi:
            p = self._cur = self._piece(bisect.bisect_right(self._scan.firsts, i) - 1)
        j = i - p.lo
        ln = p.lexed[j]
        if ln is None:
            t = p.texts[j]
            lim = self._lim
            ln = p.lexed[j] = (lex_line(t, i + 1) if lim is None or len(t) <= lim
                               else Line(i + 1, t[:lim]))
        return ln

    def __iter__(self):
        for i in range(self._scan.n):
            yield self[i]

    def owords(self):
        """``(index, line)`` of the O-word statements the links need (all but ``call`` and
        ``return``), in order; ``line.oword`` has their ``keyword`` and ``name``."""
        return self._scan.owords.items()

    def _piece(self, k: int) -> _Piece:
        p = self._cache.get(k)
        if p is not None:
            self._cache.move_to_end(k)
            return p
        sc = self._scan
        texts = self._text.read(sc.offsets[k], sc.offsets[k + 1]).split("\n")
        if k + 1 < len(sc.firsts):
            texts.pop()
        p = self._cache[k] = _Piece(sc.firsts[k], texts)
        if len(self._cache) > CACHED_PIECES:
            self._cache.popitem(last=False)
        return p

    def close(self):
        self._text.close()
        self._cache.clear()
        self._cur = _Piece(0, [])


@dataclass
class ProgramPieces:
    """A program read for a streamed run: its Source and its Toolpath pieces.

    ``pieces`` yields Toolpaths (segments in order; events indexed within each) and
    returns the program's diagnostics at its end, as ``fast_pieces`` does.
    """

    source: object
    pieces: object


def _pieces(prog: Program, lines: LazyLines, src, options, tools, first_diags, every):
    from . import _sub_loader
    from .interpreter import Interpreter
    from .toolpath import toolpath_from_records

    interp = Interpreter(options, tools, _sub_loader(options))
    total = 0
    try:
        for _ in interp.steps(prog, every):
            records, events = interp.take()
            total += len(records)
            yield toolpath_from_records(records, src, events)
        records, events = interp.take()
        total += len(records)
        if records or events:
            yield toolpath_from_records(records, src, events)
    finally:
        lines.close()
    diags = [*first_diags, *interp.diagnostics()]
    if not total and not any(d.severity >= 2 for d in diags):
        diags.append(make("GC011", "program has no motion", file=src.path))
    return diags


def read_pieces(path: str, options: GcodeOptions = GcodeOptions(), *, text: str | None = None,  # noqa: B008
                name: str | None = None, fast: bool = True, every: int | None = None):
    """Read a program for a streamed run: a whole Toolpath or :class:`ProgramPieces`.

    What :func:`~orthopost.gcode.read_program` reads (``name``: the name it gives
    the file, default ``path``), in bounded memory where the general interpreter
    runs it: with ``fast`` the program is first offered whole to the fast path, as
    ``read_program`` does (then its Toolpath comes back whole); a program the
    general interpreter runs comes back as pieces (``every`` segments each, default
    :data:`PIECE_SEGMENTS`).  Files that are not UTF-8 text (NULs, a bad byte),
    cannot be read, are too large or are not regular files, standard input
    (``"-"``: a streamed run spools it to a file first) and an invalid
    ``tool_direction`` go to ``read_program`` (the same Toolpath and diagnostics as
    ever; an empty one for those input errors).
    """
    import os
    import stat

    from .source import _fast_bytes, _read_at_most, decode, read_program
    from .toolpath import Source

    name = name or path
    d = options.tool_direction
    if ((path == "-" and text is None)
            or (d is not None and (len(d) != 3 or abs(sum(c * c for c in d) ** 0.5 - 1.0) > 1e-9))):
        return read_program(path, options, text=text, name=name)
    lim = options.max_line_length
    tools, first = {}, []
    if options.tool_table:
        from .tooltable import read_tool_table
        tools, first = read_tool_table(options.tool_table, options.tool_table_units)
        first = list(first)
    keep = None
    if text is not None:
        h = hashlib.sha256()
        for i in range(0, len(text), 1 << 20):
            h.update(text[i:i + (1 << 20)].encode("utf-8"))
        sha = h.hexdigest()
        if options.keep_text or (fast and not first):
            text = _convert(text)  # as read_program converts it
        if fast and not first:  # as interpret() offers it to the fast path
            from .fast import try_fast
            tp = try_fast(text, name, options, sha256=sha)
            if tp is not None:
                return tp
        if options.keep_text:
            keep = text
        scan = scan_text(text, lim)
        store = _StrText(text)
    else:
        try:
            st = os.stat(path)
        except OSError:
            st = None
        if st is None or not stat.S_ISREG(st.st_mode) or st.st_size > options.max_file_bytes:
            return read_program(path, options, name=name)
        if options.keep_text or fast:
            try:
                with open(path, "rb") as f:
                    data = _read_at_most(f, options.max_file_bytes + 1)
            except OSError:
                return read_program(path, options, name=name)
            if len(data) > options.max_file_bytes:
                return read_program(path, options, name=name)
            sha = hashlib.sha256(data).hexdigest()
            if fast:  # as read_program offers it to the fast path
                tp = _fast_bytes(data, name, options, sha)
                if tp is not None:
                    return tp
        if options.keep_text:
            keep, _ = decode(data, name)
            del data
            if keep is None:
                return read_program(path, options, name=name)
            scan = scan_text(keep, lim)
            store = _StrText(keep)
        else:
            data = None
            scan = scan_file(path, lim)
            if scan is None:
                return read_program(path, options, name=name)
            sha = scan.sha256
            store = _FileText(path)
    for number, length, head in scan.long:
        first.append(make("GC010", f"line is {length} characters long (limit {lim})",
                          file=name, line=number, column=lim + 1, text=head))
    n_lines = scan.n - (1 if scan.ends_lf else 0)
    src = Source(name, sha, n_lines, keep)
    lines = LazyLines(store, scan, lim)
    prog = Program(name, lines)
    link_program(prog)
    return ProgramPieces(src, _pieces(prog, lines, src, options, tools, first,
                                      every or PIECE_SEGMENTS))
