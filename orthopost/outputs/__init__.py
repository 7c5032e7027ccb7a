"""Outputs: the joint-space program, the MCAP trace, the JSON report, the joint trajectory.

Every writer is atomic (:mod:`orthopost.outputs.atomic`) and refuses to write
over an input file.  :func:`write_outputs` writes the set a ``post`` run asks
for and turns a refused or failed write into a diagnostic (``IO004`` /
``IO005``), never a traceback.
"""

from __future__ import annotations

from .trace import DEFAULT_ENCODING, DEFAULT_RATE_HZ, DEFAULT_TRANSFORM_RATE_HZ

__all__ = ["write_outputs", "write_guarded"]


def _name_os_thread() -> None:
    """The writer thread's Python name in the system too (``_stream_exec.name_os_thread``)."""
    import threading

    from .._stream_exec import name_os_thread

    name_os_thread(threading.current_thread().name)


def write_guarded(path, job) -> list:
    """Run ``job(path)``; return the diagnostics it reported (its return value's
    ``diagnostics``, e.g. short blocks), or that of a refused or failed write."""
    from ..diagnostics import make
    from .atomic import OutputRefused

    try:
        done = job(path)
    except OutputRefused as exc:
        return [make("IO004", str(exc), file=str(path))]
    except OSError as exc:
        return [make("IO005", f"cannot write {path}: {exc.strerror or exc}", file=str(path))]
    return list(getattr(done, "diagnostics", ()) or ())


def write_outputs(result, *, program=None, trace=None, report=None, samples=None,
                  trace_rate=DEFAULT_RATE_HZ, trace_topics=None, chord_tolerance=None, comments=False,
                  inputs=(), transform_rate=DEFAULT_TRANSFORM_RATE_HZ,
                  trace_encoding=DEFAULT_ENCODING) -> dict:
    """Write the requested outputs of one pipeline Result.

    Returns ``{path: diagnostics}`` for every output asked for: what writing it
    reported (e.g. short blocks), and an error diagnostic when it was not
    written (refused, failed, or the joint-space program could not meet its
    chord tolerance).
    """
    from .report import file_report, report_bytes, run_report

    report_json = report_bytes(run_report([file_report(result)], result.machine))
    jobs = []
    if report:
        from .atomic import atomic_write

        jobs.append((report, lambda p: atomic_write(p, report_json, inputs=inputs)))
    if program:
        from .program import write_joint_program

        jobs.append((program, lambda p: write_joint_program(
            p, result, chord_tolerance=chord_tolerance, comments=comments, inputs=inputs)))
    if trace:
        from .trace import write_trace

        jobs.append((trace, lambda p: write_trace(p, result, rate_hz=trace_rate, topics=trace_topics,
                                                  transform_rate_hz=transform_rate, encoding=trace_encoding,
                                                  report_json=report_json, inputs=inputs)))
    if samples:
        from .trajectory import write_trajectory

        jobs.append((samples, lambda p: write_trajectory(p, result, inputs=inputs)))
    from .atomic import check_not_input

    def refuse_inputs_first(job):  # IO004 before any other objection to the path (e.g. its suffix)
        def run(p):
            check_not_input(p, inputs)
            return job(p)
        return run

    return {str(path): write_guarded(path, refuse_inputs_first(job)) for path, job in jobs}



class OutputSet:
    """The incremental writers of one streamed ``post``: ``add(chunk)`` for every chunk,
    then ``close(summary, program_ok)`` (see ``orthopost.stream`` for chunks).

    The same outputs as :func:`write_outputs`, written chunk by chunk: the
    joint-space program (:class:`~orthopost.outputs.program.JointProgramWriter`),
    the MCAP trace (:class:`~orthopost.outputs.trace.TraceWriter`), the joint
    trajectory (:class:`~orthopost.outputs.trajectory.TrajectoryWriter`) and the
    JSON report (from the Summary, at the close).  A refused or failed output is an
    ``IO004`` / ``IO005`` diagnostic of its path and the others go on; ``close``
    returns ``{path: diagnostics}`` in :func:`write_outputs`' order.
    """

    def __init__(self, *, program=None, trace=None, report=None, samples=None,
                 trace_rate=DEFAULT_RATE_HZ, trace_topics=None, chord_tolerance=None, comments=False,
                 inputs=(), transform_rate=DEFAULT_TRANSFORM_RATE_HZ, trace_encoding=DEFAULT_ENCODING):
        from .atomic import check_not_input

        self.inputs = tuple(inputs)
        self.order = [str(p) for p in (report, program, trace, samples) if p]
        self.found: dict = {}
        self.writers: dict = {}
        self._pools: dict = {}  # path -> the one-thread executor of its writer (see add)
        self.report = report and str(report)
        self.program = program and str(program)
        self.trace = trace and str(trace)
        makers = []
        if program:
            from .program import JointProgramWriter

            makers.append((program, lambda p: JointProgramWriter(
                p, chord_tolerance=chord_tolerance, comments=comments, inputs=inputs)))
        if trace:
            from .trace import TraceWriter

            makers.append((trace, lambda p: TraceWriter(p, rate_hz=trace_rate, topics=trace_topics,
                                                        transform_rate_hz=transform_rate, encoding=trace_encoding,
                                                        inputs=inputs)))
        if samples:
            from .trajectory import TrajectoryWriter

            makers.append((samples, lambda p: TrajectoryWriter(p, inputs=inputs)))
        if report:
            self.found[str(report)] = write_guarded(report, lambda p: check_not_input(p, inputs))
        for path, make in makers:
            box = []
            self.found[str(path)] = write_guarded(path, lambda p, make=make: box.append(make(p)))
            if box:
                self.writers[str(path)] = box[0]

    def _guard(self, path, call) -> None:
        """Run ``call()`` on ``path``'s writer; a refused or failed write drops that output."""
        diags = write_guarded(path, lambda p: call())
        if diags and any(d.severity >= 2 for d in diags):
            w = self.writers.pop(path, None)
            if w is not None:
                w.abort()
        self.found[path] = self.found.get(path, []) + diags

    def add(self, chunk) -> None:
        """Hand ``chunk`` to every writer, the writers at the same time.

        Each writer but the last runs on a thread of its own (always the same one, so it
        sees the chunks in order, as alone); the last runs on the caller's.  ``add``
        returns when every writer is done with the chunk, so a writer never runs behind
        the caller (``drop_program``, ``abort`` and ``close`` find them idle) and the bytes
        do not depend on the threads.  The writers' compiled kernels release the GIL, so
        the joint program and the trace overlap on two cores.
        """
        items = list(self.writers.items())
        futures = []
        try:
            for path, w in items[:-1]:
                futures.append(self._thread(path).submit(
                    self._guard, path, lambda w=w: w.add(chunk)))
            for path, w in items[-1:]:
                self._guard(path, lambda w=w: w.add(chunk))
        finally:
            for f in futures:  # even on an interrupt: no writer is left running
                try:
                    f.exception()
                except BaseException:  # a second interrupt while waiting
                    pass
        for f in futures:
            f.result()

    def _thread(self, path):
        """The one-thread executor of ``path``'s writer (made on first use)."""
        from concurrent.futures import ThreadPoolExecutor

        if path not in self._pools:
            self._pools[path] = ThreadPoolExecutor(1, thread_name_prefix="orthopost-writer",
                                                   initializer=_name_os_thread)
        return self._pools[path]

    def _stop_threads(self) -> None:
        pools, self._pools = self._pools, {}
        for pool in pools.values():
            pool.shutdown(wait=True)

    def drop_program(self) -> None:
        """The joint-space program will not be written (a check failed): stop it now."""
        w = self.writers.pop(self.program, None) if self.program else None
        if w is not None:
            w.abort()
            self.order.remove(self.program)
            self.found.pop(self.program, None)

    def close(self, summary) -> dict:
        from .atomic import atomic_write
        from .report import file_report, report_bytes, run_report

        report_json = report_bytes(run_report([file_report(summary)], summary.machine))
        if self.report and not self.found.get(self.report):
            self._guard(self.report, lambda: atomic_write(self.report, report_json,
                                                          inputs=self.inputs))
        for path, w in list(self.writers.items()):
            if path == self.trace:
                self._guard(path, lambda w=w: w.close(summary, report_json=report_json))
            else:
                self._guard(path, lambda w=w: w.close(summary))
        self._stop_threads()
        return {p: self.found.get(p, []) for p in self.order}

    def abort(self) -> None:
        self._stop_threads()
        for w in self.writers.values():
            w.abort()
        self.writers = {}
