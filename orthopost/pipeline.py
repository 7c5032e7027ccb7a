"""The whole chain, in one place: source text to checked, planned samples.

This is the only module that knows every stage (docs/architecture.md).  The
CLI and the library API (:func:`orthopost.check`) are built on :func:`run`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from . import tolerances
from .densify import PathSamples, densify
from .diagnostics import Diagnostic, has_errors, sort_key
from .gcode import GcodeOptions, read_program
from .gcode.toolpath import Source, Toolpath
from .kinematics import evaluate
from .kinematics.joints import JointSamples
from .machine import Machine, default_machine
from .timing import plan
from .timing.plan import Plan
from .checks import CheckResult, run_checks

if TYPE_CHECKING:
    from .stream import Span

__all__ = ["Options", "Result", "run", "run_toolpath", "sample_counts"]


@dataclass(frozen=True)
class Options:
    """Everything a run can be told besides the program and the machine."""

    max_step: float = tolerances.MAX_STEP  # mm, densify step
    chord_tolerance: float = tolerances.ARC_CHORD  # mm, arc sampling
    feed_mode: str = "safe"  # time law: see orthopost.timing.MODES
    gcode: GcodeOptions = field(default_factory=GcodeOptions)
    #: most path samples one program may need (~0.6 kB of memory each in ``check``); a program
    #: above it is not sampled (GC023) instead of exhausting memory (docs/reliability.md)
    max_samples: int = 5_000_000
    #: loaded fixture / stock meshes (orthopost.geometry.fixture.load_fixture): the
    #: collision check runs against each
    fixtures: tuple = ()
    #: measure the smallest margin to the well-conditioned workspace edge (WS001)
    workspace_margin: bool = False
    #: jerk-limited time law (safe and programmed laws; timing/jerk.py): slower, off by default
    jerk: bool = False
    #: about how many samples one chunk of a streamed run holds (orthopost.stream;
    #: peak memory grows with it, not with the program's length)
    chunk_samples: int = 200_000
    #: chunks a streamed run makes ahead of its consumer (the writers), on the threads of
    #: its two stages (orthopost._stream_run: sample; plan and check; one chunk apart);
    #: 0 makes them in the caller's thread, > 1 lets that many finished chunks wait
    prefetch: int = 1
    #: most path samples a streamed run may need (memory stays bounded by ``chunk_samples``;
    #: this bounds the time an absurd coordinate could cost); one move may still need at
    #: most ``max_samples`` (a chunk holds whole moves)
    max_streamed_samples: int = 1_000_000_000


@dataclass(frozen=True)
class Result:
    """Everything one run produced, stage by stage.

    ``diagnostics`` holds every diagnostic of every stage, sorted by source
    position; ``passed`` is False when any of them is an error.
    """

    source: Source
    machine: Machine
    options: Options
    toolpath: Toolpath
    samples: PathSamples
    joints: JointSamples
    plan: Plan
    checks: tuple[CheckResult, ...]
    diagnostics: tuple[Diagnostic, ...]
    #: None for a whole program; where a chunk sits in its program (orthopost.stream)
    span: "Span | None" = None

    @property
    def passed(self) -> bool:
        return not has_errors(self.diagnostics)


def sample_counts(toolpath: Toolpath, length: np.ndarray, options: Options) -> np.ndarray:
    """(n,) float: the samples densify takes for each segment (``length`` (n,) mm, the
    toolpath's), inf where an absurd length overflows the count."""
    from .densify import _counts

    with np.errstate(invalid="ignore", over="ignore"):
        count = _counts(toolpath, length, options.max_step, options.chord_tolerance).astype(float)
    count[(count < 0) | ~np.isfinite(length)] = np.inf  # int64 overflow of an absurd length
    return count


def _within_sample_limit(toolpath: Toolpath, options: Options, limit: int | None = None,
                         per_segment: int | None = None) -> Toolpath:
    """``toolpath``, or an empty one with a GC023 error when sampling it would take more
    than ``limit`` samples (default ``options.max_samples``), or one segment more than
    ``per_segment`` (counted as densify counts them, before any is made)."""
    if not len(toolpath):
        return toolpath
    count = sample_counts(toolpath, toolpath.length, options)
    total = float(count.sum())
    limit = options.max_samples if limit is None else limit
    worst = int(np.argmax(count))
    if total <= limit and (per_segment is None or count[worst] <= per_segment):
        return toolpath
    return gc023_toolpath(toolpath.source, toolpath.diagnostics, total, float(count[worst]),
                          int(toolpath.line[worst]), int(toolpath.column[worst]), options,
                          limit=limit, per_segment=per_segment)


def gc023_toolpath(source: Source, diagnostics, total: float, worst: float, line: int,
                   column: int, options: Options, *, limit: int,
                   per_segment: int | None) -> Toolpath:
    """The empty Toolpath with a GC023 error after ``diagnostics`` of a program whose
    sampling would take ``total`` samples, ``worst`` of them for the move at ``line``,
    ``column`` (:func:`_within_sample_limit`; a streamed run counts them piece by piece)."""
    from .diagnostics import make
    from .gcode.toolpath import toolpath_from_records

    d = make("GC023", f"the path needs {total:.3g} samples at a {options.max_step:g} mm step, above "
                      f"the limit of {limit}"
                      + ("" if per_segment is None else f" or of {per_segment} for one move")
                      + f"; this move alone needs {worst:.3g} "
                      "(is a coordinate far too large?)",
             file=source.path, line=line, column=column or None)
    return toolpath_from_records([], source, diagnostics=(*diagnostics, d))


def run(path: str, machine: Machine | None = None, options: Options = Options(), *,
        text: str | None = None) -> Result:
    """Run the chain on one program.

    Parameters
    ----------
    path : str
        Program file (``"-"`` reads standard input).  With ``text``, only its name.
    machine : Machine, optional
        Defaults to the embedded ``orthoglide``.
    text : str, optional
        Program text to use instead of reading ``path``.
    """
    machine = machine or default_machine()
    toolpath = _within_sample_limit(read_program(path, options.gcode, text=text), options)
    return run_toolpath(toolpath, machine, options)


def run_toolpath(toolpath: Toolpath, machine: Machine, options: Options = Options()) -> Result:
    """The chain after the interpreter: densify, kinematics, time law and checks on ``toolpath``."""
    samples = densify(toolpath, options.max_step, options.chord_tolerance)
    joints = evaluate(samples, machine)
    planned = plan(toolpath, samples, joints, machine, mode=options.feed_mode, jerk=options.jerk)
    checks = run_checks(toolpath, samples, joints, planned, machine, fixtures=options.fixtures,
                        margin=options.workspace_margin)
    diags = [*toolpath.diagnostics, *planned.diagnostics]
    for c in checks:
        diags.extend(c.diagnostics)
    if planned.t.size:
        diags = [d if d.worst_sample is None or d.time is not None
                 else d.with_(time=float(planned.t[d.worst_sample])) for d in diags]
    return Result(toolpath.source, machine, options, toolpath, samples, joints, planned, checks,
                  tuple(sorted(diags, key=sort_key)))
