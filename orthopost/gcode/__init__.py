"""orthopost.gcode: RS-274/NGC programs to a :class:`Toolpath` (docs/architecture.md).

Entry points: :func:`interpret` (text -> Toolpath) and :func:`read_program`
(file -> Toolpath).  The dialect (what is supported, what is not) is data in
:mod:`orthopost.gcode.modal` and prose in ``docs/gcode-dialect.md``.
"""

from __future__ import annotations

import hashlib
import os

from ..diagnostics import make
from .control import build_program
from .interpreter import Interpreter
from .options import GcodeOptions
from .source import decode, read_program
from .toolpath import Source, Toolpath, toolpath_from_records

__all__ = ["GcodeOptions", "interpret", "read_program", "Toolpath"]


def _sub_loader(options: GcodeOptions):
    """``load(name) -> (Program | None, (code, message) | None)`` for ``O<name> call``.

    Looks for ``name.ngc`` in ``options.search_path`` folders only; a name with
    a path separator, or a file whose real path leaves its folder (a symlink
    out), is refused (GC017).
    """
    cache: dict = {}

    def load(name: str):
        if name in cache:
            return cache[name]
        if not options.search_path:
            out = (None, ("GC015", f"subroutine O<{name}> is not defined in this file (no search "
                                   "path for subroutine files is set)"))
        elif any(c in name for c in "/\\\0") or name in (".", "..") or name.startswith("."):
            out = (None, ("GC017", f"subroutine name <{name}> is not a plain file name"))
        else:
            out = (None, ("GC015", f"subroutine O<{name}> is not defined and {name}.ngc is not "
                                   "on the search path"))
            for folder in options.search_path:
                root = os.path.realpath(folder)
                cand = os.path.join(root, name + ".ngc")
                if not os.path.isfile(cand):
                    continue
                real = os.path.realpath(cand)
                if os.path.commonpath([real, root]) != root:
                    out = (None, ("GC017", f"{cand} resolves outside the search path folder"))
                    break
                try:
                    with open(real, "rb") as f:
                        data = f.read()
                except OSError as exc:
                    out = (None, ("GC017", f"cannot read {cand}: {exc.strerror}"))
                    break
                text, diags = decode(data, cand)
                if text is None:
                    out = (None, (diags[0].code, f"{cand}: {diags[0].message}"))
                    break
                out = (build_program(text, cand), None)
                break
        cache[name] = out
        return out

    return load


def interpret(text: str, file: str = "<input>", options: GcodeOptions = GcodeOptions(), *,
              sha256: str | None = None, fast: bool = True) -> Toolpath:
    """Interpret program text into a :class:`Toolpath` (diagnostics inside it).

    ``text`` uses LF line ends (``read_program`` converts CRLF).  ``sha256``
    is the hash of the raw file bytes when known (else of ``text``).  With
    ``fast`` (default) typical CAM output goes through the vectorized fast path
    (:mod:`.fast`, same Toolpath); ``fast=False`` forces the general interpreter.
    """
    if sha256 is None:
        sha256 = hashlib.sha256(text.encode("utf-8")).hexdigest()
    diags = []
    tools = {}
    if options.tool_table:
        from .tooltable import read_tool_table
        tools, tdiags = read_tool_table(options.tool_table, options.tool_table_units)
        diags.extend(tdiags)
    if options.tool_direction is not None:
        d = options.tool_direction
        n = sum(c * c for c in d) ** 0.5
        if len(d) != 3 or abs(n - 1.0) > 1e-9:
            raise ValueError(f"GcodeOptions.tool_direction must be a unit 3-vector, got {d}")
    if fast and not diags:
        from .fast import try_fast
        tp = try_fast(text, file, options, sha256=sha256)
        if tp is not None:
            return tp
    lim = options.max_line_length
    prog = build_program(text, file, lim)
    for line, raw in zip(prog.lines, text.split("\n")):
        if len(raw) > lim:
            diags.append(make("GC010", f"line is {len(raw)} characters long (limit {lim})",
                              file=file, line=line.number, column=lim + 1, text=raw[:80]))
    interp = Interpreter(options, tools, _sub_loader(options))
    interp.run(prog)
    diags.extend(interp.diagnostics())
    if not interp.records and not any(d.severity >= 2 for d in diags):
        diags.append(make("GC011", "program has no motion", file=file))
    n_lines = len(prog.lines) - (1 if text.endswith("\n") else 0)
    src = Source(file, sha256, n_lines, text if options.keep_text else None)
    return toolpath_from_records(interp.records, src, interp.events, diags)
