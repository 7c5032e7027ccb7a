"""Running the pipeline for the CLI: options from flags, per-file summaries on stderr."""

from __future__ import annotations

import logging
import traceback

import click

from ..diagnostics import Severity
from ._options import EXIT_FAIL, EXIT_INPUT, EXIT_OK, print_diagnostics, quiet

log = logging.getLogger("orthopost")


def pipeline_options(f):
    """--max-step, --feed-mode, --block-delete, --tool-table shared by check and post."""
    from ..timing import MODES, DEFAULT_MODE
    from .. import tolerances

    f = click.option("--max-step", type=click.FloatRange(min=1e-4), default=tolerances.MAX_STEP,
                     show_default=True, help="Largest sampling step along the path, mm.")(f)
    f = click.option("--feed-mode", type=click.Choice(sorted(MODES)), default=DEFAULT_MODE,
                     show_default=True, help="Time law used to plan the motion.")(f)
    f = click.option("--tool-table", type=click.Path(dir_okay=False), default=None,
                     help="LinuxCNC tool table (.tbl) for G43 H offsets.")(f)
    f = click.option("--block-delete", is_flag=True, help="Skip lines starting with '/'.")(f)
    return f


def make_options(max_step, feed_mode, tool_table, block_delete, *, fixtures=(), margin=False):
    """pipeline.Options from the shared flags (``fixtures``: loaded meshes)."""
    from dataclasses import replace

    from ..gcode import GcodeOptions
    from ..pipeline import Options

    gcode = replace(GcodeOptions(), tool_table=tool_table, block_delete=block_delete)
    return Options(max_step=max_step, feed_mode=feed_mode, gcode=gcode, fixtures=tuple(fixtures),
                   workspace_margin=margin)


def guarded(call, path):
    """Run ``call()`` (an api.check / api.post); an internal error becomes an RN003 Report."""
    from ..api import Report
    from ..diagnostics import make

    try:
        return call()
    except Exception as exc:  # a bug in orthopost: say so plainly, keep going
        if log.isEnabledFor(logging.DEBUG):
            traceback.print_exc()
        d = make("RN003", f"internal error: {type(exc).__name__}: {exc} (run with -vv for the "
                          "traceback; please report it)", file=str(path))
        return Report(str(path), "error", (d,))


def summarize(rep) -> None:
    """Human summary of one file's Report on stderr."""
    print_diagnostics(rep.diagnostics)
    result = rep.summary  # orthopost.stream.Summary: streamed or not
    if quiet() or result is None:
        return
    nerr = sum(d.severity >= Severity.ERROR for d in rep.diagnostics)
    nwarn = sum(d.severity == Severity.WARNING for d in rep.diagnostics)
    word = {"pass": "PASS", "fail": "FAIL", "invalid": "INVALID", "error": "ERROR"}[rep.verdict]
    click.echo(f"{rep.file}: {word}  {nerr} error(s), {nwarn} warning(s); "
               f"{result.segments} segments, {result.n_samples} samples, "
               f"cycle time {result.cycle_time:.2f} s ({result.mode} feed law)", err=True)
    for c in result.checks:
        codes = {}
        for d in c.diagnostics:
            codes[d.code] = codes.get(d.code, 0) + 1
        detail = ", ".join(f"{k} x{n}" for k, n in sorted(codes.items()))
        state = "n/a " if not c.applicable else "pass" if c.passed else "FAIL"
        click.echo(f"  {c.name:<22} {state}  {detail}", err=True)


def exit_code(verdicts) -> int:
    """2 if any file is bad input, else 1 if any failed or could not be finished, else 0."""
    verdicts = set(verdicts)
    if "invalid" in verdicts:
        return EXIT_INPUT
    return EXIT_FAIL if verdicts & {"fail", "error"} else EXIT_OK


def report_options(f):
    """--json, --junit, --sarif: machine-readable reports (docs/reports.md)."""
    path = click.Path(dir_okay=False)
    f = click.option("--sarif", "sarif_path", type=path, default=None,
                     help="Write a SARIF 2.1.0 report (findings at G-code lines).")(f)
    f = click.option("--junit", "junit_path", type=path, default=None,
                     help="Write a JUnit XML report (a testsuite per file, a testcase per check).")(f)
    f = click.option("--json", "json_path", type=path, default=None,
                     help="Write the JSON report (docs/reports.md).")(f)
    return f


def write_reports(reports, machine, *, json_path=None, junit_path=None, sarif_path=None,
                  inputs=()) -> int:
    """Write the requested report formats atomically; 0, or 2 if a write failed."""
    from ..outputs import write_guarded
    from ..outputs.atomic import atomic_write

    jobs = []
    if json_path:
        from ..outputs.report import report_bytes, run_report

        jobs.append((json_path, lambda: report_bytes(run_report(reports, machine))))
    if junit_path:
        from ..outputs.junit import junit_bytes

        jobs.append((junit_path, lambda: junit_bytes(reports)))
    if sarif_path:
        from ..outputs.sarif import sarif_bytes

        jobs.append((sarif_path, lambda: sarif_bytes(reports)))
    failed = [d for p, make in jobs
              for d in write_guarded(p, lambda p, make=make: atomic_write(p, make(), inputs=inputs))]
    print_diagnostics(failed)
    return 2 if failed else 0


class LineProgress:
    """A progress bar on stderr for one streamed program, by source line: advanced to the
    line of each chunk's last move (``on_chunk``), filled at :meth:`close`.

    Shown only on a terminal and without ``-q``, and only once a program has run for a
    second (tqdm's ``delay``): short programs print nothing.  ``stream`` (a file object)
    forces it on, and ``ncols`` fixes its width, for tests (by default it follows the
    terminal's width).
    """

    def __init__(self, path: str, *, stream=None, ncols: int | None = None):
        import sys

        self._bar = None
        out = stream if stream is not None else sys.stderr
        if stream is None and (not out.isatty() or quiet()):
            return
        from tqdm import tqdm

        self._bar = tqdm(total=None, unit="line", desc=str(path), file=out, delay=1.0,
                         ncols=ncols, dynamic_ncols=ncols is None, leave=False)

    def __call__(self, chunk) -> None:
        if self._bar is None:
            return
        self._bar.total = chunk.source.n_lines
        if len(chunk.toolpath):
            self._bar.update(max(int(chunk.toolpath.line[-1]) - self._bar.n, 0))

    def close(self) -> None:
        if self._bar is not None:
            if self._bar.total:
                self._bar.update(self._bar.total - self._bar.n)
            self._bar.close()
