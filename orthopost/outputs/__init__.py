"""Outputs: the joint-space program, the MCAP trace, the JSON report, the joint trajectory.

Every writer is atomic (:mod:`orthopost.outputs.atomic`) and refuses to write
over an input file.  :func:`write_outputs` writes the set a ``post`` run asks
for and turns a refused or failed write into a diagnostic (``IO004`` /
``IO005``), never a traceback.
"""

from __future__ import annotations

__all__ = ["write_outputs", "write_guarded"]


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
                  trace_rate=1000.0, trace_topics=None, chord_tolerance=None, comments=False,
                  inputs=()) -> dict:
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

