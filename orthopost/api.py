"""The library API: :func:`check` and :func:`post` over a path or text (docs/api.md).

The CLI's ``check`` and ``post`` are built on these two calls.  Neither raises
on bad input: an unreadable program, a bad machine file or a G-code error is a
diagnostic in the returned :class:`Report` (``verdict == "invalid"``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from os import PathLike

from .diagnostics import Diagnostic, sort_key
from .machine import Machine, load_machine
from .outputs.trace import DEFAULT_ENCODING, DEFAULT_RATE_HZ, DEFAULT_TRANSFORM_RATE_HZ
from .pipeline import Options, Result, run
from .stream import Restart, Summary, run_chunks, summary_of

__all__ = ["Report", "check", "post"]


@dataclass(frozen=True)
class Report:
    """The outcome of checking (and posting) one program.

    Attributes
    ----------
    file : str, the program's name
    verdict : str, "pass", "fail" (a check failed), "invalid" (bad input)
    diagnostics : tuple of Diagnostic, every finding, sorted by position
    result : Result or None, every stage's output (None when the machine
        file was invalid and nothing ran, and for a streamed run, which keeps
        no whole-program arrays)
    written : tuple of str, output files written by :func:`post`
    summary : orthopost.stream.Summary or None, the whole-program figures
        (toolpath, sample count, cycle time, checks, extrema), whether the
        run was streamed or not (None when nothing ran)
    """

    file: str
    verdict: str
    diagnostics: tuple[Diagnostic, ...]
    result: Result | None = None
    written: tuple[str, ...] = field(default=())
    summary: Summary | None = None

    @property
    def passed(self) -> bool:
        return self.verdict == "pass"

    @property
    def cycle_time(self) -> float | None:
        """Planned machine time, s."""
        if self.summary is not None:
            return float(self.summary.cycle_time)
        return None if self.result is None else float(self.result.plan.cycle_time)

    def to_dict(self) -> dict:
        """The JSON report's object for this file (docs/reports.md)."""
        from .outputs.report import file_report, invalid_file_report

        ran = self.summary if self.summary is not None else self.result
        if ran is None:
            return invalid_file_report(self.file, list(self.diagnostics))
        return file_report(ran)


def _machine(machine) -> tuple[Machine | None, list[Diagnostic]]:
    if isinstance(machine, Machine):
        return machine, []
    return load_machine(machine)


def _options(options: Options | None, overrides: dict) -> Options:
    options = options or Options()
    return replace(options, **overrides) if overrides else options


def check(program: str | PathLike, *, machine: Machine | str | PathLike | None = None,
          text: str | None = None, options: Options | None = None, stream: bool = False,
          on_chunk=None, on_restart=None, **overrides) -> Report:
    """Check one program against the machine.

    Parameters
    ----------
    program : path of the NC program (``"-"`` for standard input); with
        ``text``, only its name in diagnostics
    machine : a Machine, a machine-file path, or None for the embedded default
    text : program text to check instead of reading ``program``
    options : pipeline Options; keyword ``overrides`` replace single fields
        (``max_step=0.2``, ``feed_mode="safe"``, ``chunk_samples=200_000``)
    stream : run in chunks of about ``options.chunk_samples`` samples
        (:func:`orthopost.stream.run_chunks`): peak memory no longer grows with
        the program's length, the verdict and diagnostics are the same, and
        ``Report.result`` is None (``Report.summary`` has the figures)
    on_chunk : with ``stream``, called with every chunk (a ``pipeline.Result``) in order
    on_restart : with ``stream``, called with the :class:`orthopost.stream.Restart` item
        when the chunks so far are void (the fast path refused a piece of the program
        after chunks went out): ``on_chunk`` then gets the chunks again from the first

    Examples
    --------
    >>> import orthopost
    >>> r = orthopost.check("samples/programs/stroke.ngc")   # doctest: +SKIP
    >>> r.verdict, [d.line for d in r.diagnostics if d.code == "RC002"]   # doctest: +SKIP
    ('fail', [7, 8])
    """
    from .outputs.report import verdict

    name = str(program)
    m, mdiags = _machine(machine)
    if m is None:
        diags = tuple(sorted(mdiags, key=sort_key))
        return Report(name, verdict(diags), diags)
    opts = _options(options, overrides)
    if stream:
        summary = None
        for item in run_chunks(name, m, opts, text=text):
            if isinstance(item, Summary):
                summary = item
            elif isinstance(item, Restart):
                if on_restart is not None:
                    on_restart(item)
            elif on_chunk is not None:
                on_chunk(item)
        diags = tuple(sorted((*mdiags, *summary.diagnostics), key=sort_key))
        return Report(summary.source.path, verdict(diags), diags, None, summary=summary)
    result = run(name, m, opts, text=text)
    diags = tuple(sorted((*mdiags, *result.diagnostics), key=sort_key))
    return Report(result.source.path, verdict(diags), diags, result, summary=summary_of(result))


def post(program: str | PathLike, output: str | PathLike | None, *,
         machine: Machine | str | PathLike | None = None, text: str | None = None,
         trace: str | PathLike | None = None, report: str | PathLike | None = None,
         samples: str | PathLike | None = None, trace_rate: float = DEFAULT_RATE_HZ,
         transform_rate: float = DEFAULT_TRANSFORM_RATE_HZ, trace_topics=None, chord_tolerance: float | None = None, comments: bool = False,
         force: bool = False, options: Options | None = None, stream: bool = False,
         on_chunk=None, trace_encoding: str = DEFAULT_ENCODING, **overrides) -> Report:
    """Check one program and write its outputs.

    The joint-space program (``output``) is written only when every check
    passes, or with ``force=True`` when only checks failed (never on bad
    input); ``trace``, ``report`` (JSON) and ``samples`` (.csv / .npz joint
    trajectory) are written in any case, for review.  Every file is written
    atomically and never over an input.  Returns the :class:`Report` with
    ``written`` listing what was written; a refused or failed write is an
    ``IO004`` / ``IO005`` diagnostic in it.  ``trace_rate`` and ``transform_rate`` (Hz of
    machine time) decimate the trace's per-sample topics and its ``/tf`` (docs/trace.md);
    ``trace_encoding`` is its message encoding, ``"protobuf"`` or ``"json"``.

    With ``stream`` the program runs in chunks (:func:`check`'s ``stream``) and
    every output is written chunk by chunk (:class:`orthopost.outputs.OutputSet`):
    the same files, with memory bounded by ``options.chunk_samples``;
    ``Report.result`` is then None, and ``on_chunk`` is called with every chunk
    once the writers have it (e.g. for a progress bar).
    """
    from .outputs import write_outputs
    from .outputs.report import verdict

    if stream:
        return _post_streamed(program, output, machine=machine, text=text, trace=trace,
                              report=report, samples=samples, trace_rate=trace_rate,
                              transform_rate=transform_rate, trace_topics=trace_topics, chord_tolerance=chord_tolerance,
                              comments=comments, force=force,
                              options=_options(options, overrides), on_chunk=on_chunk,
                              trace_encoding=trace_encoding)
    rep = check(program, machine=machine, text=text, options=options, **overrides)
    if rep.result is None:
        return rep
    want_program = output is not None and (rep.verdict == "pass" or (force and rep.verdict == "fail"))
    targets = {"program": str(output) if want_program else None,
               "trace": trace and str(trace), "report": report and str(report),
               "samples": samples and str(samples)}
    found = write_outputs(rep.result, **targets, trace_rate=trace_rate, transform_rate=transform_rate,
                          trace_topics=trace_topics, trace_encoding=trace_encoding,
                          chord_tolerance=chord_tolerance, comments=comments,
                          inputs=(str(program), rep.result.machine.source))
    written = tuple(p for p, ds in found.items() if not any(d.severity >= 2 for d in ds))
    diags = tuple(sorted((*rep.diagnostics, *(d for ds in found.values() for d in ds)), key=sort_key))
    return replace(rep, written=written, diagnostics=diags, verdict=verdict(diags))


def _post_streamed(program, output, *, machine, text, trace, report, samples, trace_rate,
                   transform_rate, trace_topics, chord_tolerance, comments, force, options,
                   on_chunk=None, trace_encoding=DEFAULT_ENCODING) -> Report:
    """:func:`post` in chunks: every chunk goes to every writer as it comes."""
    from .diagnostics import Severity
    from .outputs import OutputSet
    from .outputs.report import verdict

    name = str(program)
    m, mdiags = _machine(machine)
    if m is None:
        diags = tuple(sorted(mdiags, key=sort_key))
        return Report(name, verdict(diags), diags)

    def outputs():
        return OutputSet(program=output, trace=trace, report=report, samples=samples,
                         trace_rate=trace_rate, transform_rate=transform_rate,
                         trace_topics=trace_topics, trace_encoding=trace_encoding,
                         chord_tolerance=chord_tolerance, comments=comments,
                         inputs=(name, m.source))

    outs = [outputs()]

    def each(chunk):
        if output is not None and not force and any(
                d.severity >= Severity.ERROR for d in chunk.diagnostics):
            outs[0].drop_program()  # a check failed: the program will not be written
        outs[0].add(chunk)
        if on_chunk is not None:
            on_chunk(chunk)

    def restart(_):  # the chunks so far are void: the outputs start again
        outs[0].abort()
        outs[0] = outputs()

    try:
        rep = check(program, machine=m, text=text, options=options, stream=True, on_chunk=each,
                    on_restart=restart)
        rep = replace(rep, diagnostics=tuple(sorted((*mdiags, *rep.diagnostics), key=sort_key)))
        rep = replace(rep, verdict=verdict(rep.diagnostics))
        if output is not None and not (rep.verdict == "pass" or (force and rep.verdict == "fail")):
            outs[0].drop_program()
        found = outs[0].close(rep.summary)
    except BaseException:
        outs[0].abort()
        raise
    written = tuple(p for p, ds in found.items() if not any(d.severity >= 2 for d in ds))
    diags = tuple(sorted((*rep.diagnostics, *(d for ds in found.values() for d in ds)),
                         key=sort_key))
    return replace(rep, written=written, diagnostics=diags, verdict=verdict(diags))
