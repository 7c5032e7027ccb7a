"""Outputs: the joint-space program, the MCAP trace, the JSON report, the joint trajectory.

Every writer is atomic (:mod:`orthopost.outputs.atomic`) and refuses to write
over an input file.  :func:`write_outputs` writes the set a ``post`` run asks
for and turns a refused or failed write into a diagnostic (``IO004`` /
``IO005``) on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import sys

__all__ = ["write_outputs", "write_guarded"]


def write_guarded(path, job) -> int:
    """Run ``job(path)``; a refused or failed write becomes a diagnostic on stderr and 2."""
    from ..diagnostics import make
    from .atomic import OutputRefused

    try:
        job(path)
    except OutputRefused as exc:
        print(make("IO004", str(exc), file=str(path)).format(), file=sys.stderr)
        return 2
    except OSError as exc:
        print(make("IO005", f"cannot write {path}: {exc.strerror or exc}", file=str(path)).format(),
              file=sys.stderr)
        return 2
    return 0


def write_outputs(result, *, program=None, trace=None, report=None, samples=None,
                  trace_rate=1000.0, trace_topics=None, chord_tolerance=None, comments=False,
                  inputs=()) -> int:
    """Write the requested outputs of one pipeline Result; return 0, or 2 if a write failed."""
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
    return max([write_guarded(path, job) for path, job in jobs], default=0)
