"""LinuxCNC tool table files (``.tbl``).

One tool per line: ``T<n> P<pocket> [X..] [Y..] [Z..] [A..] ... [D<diameter>]
[I..] [J..] [Q<orientation>] [;comment]``; words in any order, case-insensitive,
blank lines and ``;`` comments allowed.  Offsets are in the table's units
(``GcodeOptions.tool_table_units``) and converted to mm here.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..diagnostics import Diagnostic, make

__all__ = ["Tool", "read_tool_table", "parse_tool_table"]

_WORD = re.compile(r"([A-Za-z])\s*([-+]?(?:\d+\.?\d*|\.\d+))")


@dataclass(frozen=True)
class Tool:
    """One tool: number, pocket, offsets (mm) along machine X, Y, Z, diameter (mm)."""

    number: int
    pocket: int
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    diameter: float = 0.0


def parse_tool_table(text: str, file: str, units: str = "mm") -> tuple[dict[int, Tool], list[Diagnostic]]:
    """Parse tool table text; returns ({tool number: Tool}, diagnostics)."""
    diags: list[Diagnostic] = []
    if units not in ("mm", "inch"):
        diags.append(make("GC018", f"tool table units must be 'mm' or 'inch', not {units!r}", file=file))
        return {}, diags
    k = 25.4 if units == "inch" else 1.0
    tools: dict[int, Tool] = {}
    for lineno, raw in enumerate(text.splitlines(), 1):
        body = raw.split(";", 1)[0]
        if not body.strip():
            continue
        fields: dict[str, float] = {}
        pos = 0
        bad = None
        for m in _WORD.finditer(body):
            if body[pos:m.start()].strip():
                bad = (pos, body[pos:m.start()].strip())
                break
            fields[m.group(1).lower()] = float(m.group(2))
            pos = m.end()
        if bad is None and body[pos:].strip():
            bad = (pos, body[pos:].strip())
        if bad is not None:
            diags.append(make("GC018", f"tool table: cannot read {bad[1][:20]!r}", file=file,
                              line=lineno, column=bad[0] + 1, text=raw))
            continue
        if "t" not in fields or fields["t"] != int(fields["t"]) or fields["t"] < 0:
            diags.append(make("GC018", "tool table line without a valid T number", file=file,
                              line=lineno, column=1, text=raw))
            continue
        n = int(fields["t"])
        if n in tools:
            diags.append(make("GC018", f"tool T{n} is defined twice", file=file, line=lineno,
                              column=1, text=raw))
            continue
        tools[n] = Tool(n, int(fields.get("p", n)), fields.get("x", 0.0) * k,
                        fields.get("y", 0.0) * k, fields.get("z", 0.0) * k,
                        fields.get("d", 0.0) * k)
    return tools, diags


def read_tool_table(path: str, units: str = "mm") -> tuple[dict[int, Tool], list[Diagnostic]]:
    """Read a tool table file; a missing or unreadable file is a GC018 diagnostic."""
    try:
        with open(path, "rb") as f:
            data = f.read()
        text = data.decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        return {}, [make("GC018", f"cannot read tool table {path}: {exc}", file=path)]
    return parse_tool_table(text, path, units)
