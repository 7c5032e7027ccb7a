"""``orthopost batch``: validate (and optionally post) many programs at once."""

from __future__ import annotations

import sys

import click

from ._options import EXIT_INPUT, load_machine_or_exit, machine_option, print_diagnostics, quiet, verbosity_options
from ._run import exit_code, make_options, pipeline_options, report_options, write_reports


@click.command("batch")
@click.argument("paths", nargs=-1, required=True)
@click.option("--jobs", "-j", type=click.IntRange(min=0), default=0, show_default=True,
              help="Worker processes (0 = one per core).")
@click.option("--scheduler", default=None, metavar="tcp://HOST:PORT",
              help="Run on a Dask distributed cluster instead of local processes.")
@click.option("--post-dir", type=click.Path(file_okay=False), default=None,
              help="Write each passing file's joint-space program into this folder, as "
                   "<stem>.joints.ngc (streamed, like 'orthopost post').")
@click.option("--timeout", type=click.FloatRange(min=0.001), default=None,
              help="Time limit per file, s, from when its worker starts it (the file is then "
                   "reported and the batch goes on).")
@machine_option
@pipeline_options
@report_options
@verbosity_options
def command(paths, jobs, scheduler, post_dir, timeout, machine_file, max_step, feed_mode,
            tool_table, block_delete, json_path, junit_path, sarif_path):
    """Check many programs: PATHS are files, folders (searched recursively for
    .ngc .nc .tap .gcode .cnc) or glob patterns.

    Each file is checked in chunks, as 'orthopost check' does (memory does not
    grow with its length; its report is the one 'orthopost check --no-margin'
    gives), in worker processes with one thread each, largest file first.
    One file's error, time-out or crash never stops the batch.  A progress bar shows on a
    terminal; a summary table ends the run.  Exit 0 when every file passes,
    1 when any fails or cannot be finished, 2 when any is bad input or an
    output cannot be written.

    \b
    Examples:
      orthopost batch samples/programs --json report.json --junit report.xml
      orthopost batch 'jobs/**/*.ngc' -j 2 --timeout 60 --post-dir out/
      orthopost batch jobs/ --scheduler tcp://127.0.0.1:8786 --sarif findings.sarif
    """
    from ..batch import start_workers, stop_workers

    if not scheduler:  # the workers' fork server starts up while this process does its own
        start_workers(post=bool(post_dir))
    try:
        _run(paths, jobs, scheduler, post_dir, timeout, machine_file, max_step, feed_mode,
             tool_table, block_delete, json_path, junit_path, sarif_path)
    finally:
        stop_workers()


def _run(paths, jobs, scheduler, post_dir, timeout, machine_file, max_step, feed_mode,
         tool_table, block_delete, json_path, junit_path, sarif_path):
    import os

    from ..batch import BatchOptions, collect, run_batch

    machine = load_machine_or_exit(machine_file)
    files, missing = collect(paths)
    print_diagnostics(missing)
    if post_dir:
        os.makedirs(post_dir, exist_ok=True)
    bo = BatchOptions(machine_file=machine_file, post_dir=post_dir, timeout=timeout, jobs=jobs,
                      scheduler=scheduler,
                      options=make_options(max_step, feed_mode, tool_table, block_delete))
    bar = None
    if sys.stderr.isatty() and not quiet() and files:
        from tqdm import tqdm

        bar = tqdm(total=len(files), unit="file", file=sys.stderr, dynamic_ncols=True)

    def progress(report):
        if bar is not None:
            bar.set_postfix_str(f"{os.path.basename(report['file'])}: {report['verdict']}")
            bar.update(1)

    try:
        reports = run_batch(files, bo, progress)
    except RuntimeError as exc:  # e.g. the Dask extra is missing
        click.echo(f"orthopost batch: {exc}", err=True)
        raise SystemExit(EXIT_INPUT)
    finally:
        if bar is not None:
            bar.close()
    _summary(reports)
    status = write_reports(reports, machine, json_path=json_path, junit_path=junit_path,
                           sarif_path=sarif_path, inputs=(*files, machine.source))
    verdicts = [r["verdict"] for r in reports] + (["invalid"] if missing else [])
    unwritten = any(d["code"] in ("IO004", "IO005") for r in reports for d in r["diagnostics"])
    raise SystemExit(status or (2 if unwritten else exit_code(verdicts)))


def _summary(reports) -> None:
    """Errors as compiler lines, then one table row per file, on stderr."""
    if not quiet():
        for r in reports:
            for d in r["diagnostics"]:
                if d["severity"] == "error":
                    loc = d["file"] + (f":{d['line']}:{d['column'] or 1}" if d["line"] else "")
                    click.echo(f"{loc}: error {d['code']}: {d['message']}", err=True)
    width = max([len(r["file"]) for r in reports] + [4])
    click.echo(f"{'file':<{width}}  verdict  errors  warnings  cycle time", err=True)
    for r in reports:
        ne = sum(d["severity"] == "error" for d in r["diagnostics"])
        nw = sum(d["severity"] == "warning" for d in r["diagnostics"])
        ct = f"{r['cycle_time']:.2f} s" if r["cycle_time"] is not None else "-"
        click.echo(f"{r['file']:<{width}}  {r['verdict']:<7}  {ne:>6}  {nw:>8}  {ct}", err=True)
    n = {v: sum(r["verdict"] == v for r in reports) for v in ("pass", "fail", "invalid", "error")}
    click.echo(f"{len(reports)} file(s): {n['pass']} passed, {n['fail']} failed, {n['invalid']} "
               f"invalid, {n['error']} not finished", err=True)
