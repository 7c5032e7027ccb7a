"""``orthopost post``: write the joint-space program (and trace, report, samples)."""

from __future__ import annotations

import click

from ..outputs.trace import DEFAULT_ENCODING, DEFAULT_RATE_HZ, DEFAULT_TRANSFORM_RATE_HZ, ENCODINGS
from ._fixture import fixture_options, load_fixtures_or_exit
from ._jerk import apply_jerk, jerk_option
from ._options import load_machine_or_exit, machine_option, verbosity_options
from ._run import LineProgress, exit_code, guarded, make_options, pipeline_options, summarize


@click.command("post")
@click.argument("file", type=click.Path(dir_okay=False, allow_dash=True))
@click.option("-o", "--output", "out_path", type=click.Path(dir_okay=False), required=True,
              help="Joint-space program to write (RS-274/NGC, G93).")
@click.option("--trace", "trace_path", type=click.Path(dir_okay=False), default=None,
              help="Also write an MCAP trace for Foxglove.")
@click.option("--trace-rate", type=click.FloatRange(min=1e-3), default=DEFAULT_RATE_HZ, show_default=True,
              help="Trace sample rate, Hz of machine time (the first, the last and every "
                   "diagnostic's worst sample are always kept).")
@click.option("--transform-rate", type=click.FloatRange(min=1e-3), default=DEFAULT_TRANSFORM_RATE_HZ,
              show_default=True,
              help="Rate of the trace's /tf (the machine moving in Foxglove's 3D panel), Hz of "
                   "machine time; at most --trace-rate.")
@click.option("--trace-topics", default=None,
              help="Comma-separated trace topics to write (default: all).")
@click.option("--trace-encoding", type=click.Choice(ENCODINGS), default=DEFAULT_ENCODING, show_default=True,
              help="Message encoding of the trace (Foxglove reads both; docs/trace.md).")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), default=None,
              help="Also write the JSON report.")
@click.option("--samples", "samples_path", type=click.Path(dir_okay=False), default=None,
              help="Also write the joint trajectory at the servo period (.csv or .npz).")
@click.option("--chord-tolerance", type=click.FloatRange(min=1e-6), default=None,
              help="Joint-space interpolation tolerance, mm (default: the machine file's).")
@click.option("--comments/--no-comments", default=False, help="Carry source comments over.")
@click.option("--force", is_flag=True,
              help="Write the joint-space program even when a check fails (never on bad input).")
@click.option("--stream/--no-stream", default=True, show_default=True,
              help="Process and write the program in chunks, so memory does not grow with the "
                   "number of samples; --no-stream runs it whole (same verdict and diagnostics; "
                   "the outputs' numbers agree to ~1e-9, a last printed digit may differ).")
@machine_option
@pipeline_options
@fixture_options
@jerk_option
@verbosity_options
def command(file, out_path, trace_path, trace_rate, transform_rate, trace_topics, trace_encoding, json_path,
            samples_path,
            chord_tolerance, comments, force, stream, machine_file, max_step, feed_mode,
            tool_table, block_delete, fixtures, jerk_limit):
    """Post-process FILE into a joint-space program for the three actuators.

    The program is written only when every check passes (or with --force when
    only checks failed); the trace and report are written in any case, for
    review.  Outputs are written atomically and never over an input file.  On a
    terminal a progress bar (by source line) shows once a program takes over a second.

    \b
    Examples:
      orthopost post samples/programs/pocket.ngc -o pocket-joints.ngc
      orthopost post part.ngc -o part-j.ngc --trace part.mcap --json part.json
    """
    from ..api import post

    machine = load_machine_or_exit(machine_file)
    options = make_options(max_step, feed_mode, tool_table, block_delete,
                           fixtures=load_fixtures_or_exit(fixtures))
    options = apply_jerk(options, feed_mode, jerk_limit)
    topics = tuple(t.strip() for t in trace_topics.split(",")) if trace_topics else None
    bar = LineProgress(file)
    try:
        rep = guarded(lambda: post(file, out_path, machine=machine, trace=trace_path,
                                   report=json_path, samples=samples_path, trace_rate=trace_rate,
                                   transform_rate=transform_rate, trace_encoding=trace_encoding,
                                   trace_topics=topics, chord_tolerance=chord_tolerance,
                                   comments=comments, force=force, options=options,
                                   stream=stream, on_chunk=bar), file)
    finally:
        bar.close()
    summarize(rep)
    if out_path not in rep.written:
        why = {"invalid": "bad input", "error": "orthopost could not finish the file"}.get(
            rep.verdict, "a check failed; --force writes it anyway" if not force else "see above")
        click.echo(f"{file}: joint-space program not written ({why})", err=True)
    codes = {d.code for d in rep.diagnostics}
    raise SystemExit(2 if codes & {"IO004", "IO005"} else exit_code([rep.verdict]))
