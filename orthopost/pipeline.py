"""The whole chain, in one place: source text to checked, planned samples.

This is the only module that knows every stage (docs/architecture.md).  The
CLI and the library API (:func:`orthopost.check`) are built on :func:`run`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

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

__all__ = ["Options", "Result", "run"]


@dataclass(frozen=True)
class Options:
    """Everything a run can be told besides the program and the machine."""

    max_step: float = tolerances.MAX_STEP  # mm, densify step
    chord_tolerance: float = tolerances.ARC_CHORD  # mm, arc sampling
    feed_mode: str = "constant"  # time law: see orthopost.timing.MODES
    gcode: GcodeOptions = field(default_factory=GcodeOptions)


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

    @property
    def passed(self) -> bool:
        return not has_errors(self.diagnostics)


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
    toolpath = read_program(path, options.gcode, text=text)
    samples = densify(toolpath, options.max_step, options.chord_tolerance)
    joints = evaluate(samples, machine)
    planned = plan(toolpath, samples, joints, machine, mode=options.feed_mode)
    checks = run_checks(toolpath, samples, joints, planned, machine)
    diags = [*toolpath.diagnostics, *planned.diagnostics]
    for c in checks:
        diags.extend(c.diagnostics)
    if planned.t.size:
        diags = [d if d.worst_sample is None or d.time is not None
                 else d.with_(time=float(planned.t[d.worst_sample])) for d in diags]
    return Result(toolpath.source, machine, options, toolpath, samples, joints, planned, checks,
                  tuple(sorted(diags, key=sort_key)))
