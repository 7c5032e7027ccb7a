"""``orthopost check``: validate programs against the machine."""

from __future__ import annotations

import click

from ._fixture import fixture_options, load_fixtures_or_exit
from ._jerk import apply_jerk, jerk_option
from ._options import load_machine_or_exit, machine_option, verbosity_options
from ._run import (LineProgress, exit_code, guarded, make_options, pipeline_options,
                   report_options, summarize, write_reports)


@click.command("check")
@click.argument("files", nargs=-1, required=True, type=click.Path(dir_okay=False, allow_dash=True))
@machine_option
@pipeline_options
@fixture_options
@click.option("--margin/--no-margin", default=True, show_default=True,
              help="Report the smallest margin to the well-conditioned workspace edge (WS001).")
@jerk_option
@report_options
@verbosity_options
def command(files, machine_file, max_step, feed_mode, tool_table, block_delete, fixtures, margin,
            jerk_limit, json_path, junit_path, sarif_path):
    """Check NC programs: reachability, conditioning, actuator limits, bar stress.

    A summary goes to stderr; exit 0 when every check passes, 1 when a check
    fails, 2 on bad input or usage.  FILE may be '-' for standard input.
    Programs are checked in chunks, so memory does not grow with their length; on a
    terminal a progress bar (by source line) shows once a program takes over a second.

    \b
    Examples:
      orthopost check samples/programs/pocket.ngc
      orthopost check samples/programs/*.ngc --json report.json
      orthopost check part.ngc --fixture vice.stl --fixture-offset 0,0,-80
    """
    from ..api import check

    machine = load_machine_or_exit(machine_file)
    meshes = load_fixtures_or_exit(fixtures)
    options = make_options(max_step, feed_mode, tool_table, block_delete, fixtures=meshes,
                           margin=margin)
    options = apply_jerk(options, feed_mode, jerk_limit)
    reports = []
    for path in files:
        bar = LineProgress(path)
        try:
            rep = guarded(lambda: check(path, machine=machine, options=options, stream=True,
                                        on_chunk=bar), path)
        finally:
            bar.close()
        summarize(rep)
        reports.append(rep.to_dict())
    status = write_reports(reports, machine, json_path=json_path, junit_path=junit_path,
                           sarif_path=sarif_path, inputs=(*files, machine.source))
    raise SystemExit(status or exit_code([r["verdict"] for r in reports]))
