"""``orthopost toolpath FILE``: print the interpreted toolpath as JSON."""

from __future__ import annotations

import json
import sys

import click

from ._options import EXIT_INPUT, EXIT_OK, print_diagnostics, verbosity_options

EPILOG = """\b
Examples:
  orthopost toolpath samples/programs/pocket.ngc --jsonl | head
  orthopost toolpath part.ngc --tool-table tools.tbl --tool-table-units inch
\b
Each segment is {"kind": "rapid"|"line"|"arc", "line", "start", "end", "feed"}
(mm, mm/min, machine coordinates; arcs add "center", "normal", "sweep" in rad);
a dwell is {"kind": "dwell", "line", "seconds"}.  Exit 2 on error diagnostics.
"""


@click.command("toolpath", epilog=EPILOG)
@click.argument("file", type=click.Path(dir_okay=False, allow_dash=True))
@click.option("--tool-table", type=click.Path(dir_okay=False), default=None,
              help="LinuxCNC .tbl tool table for G43 H / M6.")
@click.option("--tool-table-units", type=click.Choice(["mm", "inch"]), default="mm",
              show_default=True, help="Units of the tool table's offsets.")
@click.option("--search-path", "search_path", multiple=True,
              type=click.Path(file_okay=False, exists=True),
              help="Folder searched for O<name> call subroutine files (repeatable).")
@click.option("--block-delete/--no-block-delete", default=False, show_default=True,
              help="Skip lines starting with '/'.")
@click.option("--jsonl", is_flag=True, help="One JSON object per line instead of a JSON array.")
@verbosity_options
def command(file, tool_table, tool_table_units, search_path, block_delete, jsonl):
    """Interpret FILE ('-' for stdin) and print its segments as JSON on stdout."""
    from ..diagnostics import has_errors
    from ..gcode import GcodeOptions, read_program

    opts = GcodeOptions(block_delete=block_delete, tool_table=tool_table,
                        tool_table_units=tool_table_units, search_path=tuple(search_path))
    tp = read_program(file, opts)
    print_diagnostics(tp.diagnostics)
    out = sys.stdout
    if jsonl:
        for rec in tp.to_records():
            out.write(json.dumps(rec) + "\n")
    else:
        out.write("[" + ",\n".join(json.dumps(r) for r in tp.to_records()) + "]\n")
    raise SystemExit(EXIT_INPUT if has_errors(tp.diagnostics) else EXIT_OK)
