"""Checks: functions over the samples that yield diagnostics.

Entry function :func:`run_checks`; one :class:`CheckResult` per check (the
JUnit test case of a file).  Every check is registered in :data:`CHECKS`.
"""

from __future__ import annotations

from .base import CheckContext, CheckResult
from .conditioning import check_conditioning
from .reach import check_reach
from .actuators import check_actuators
from .stress import check_stress
from .geometry import check_collision, check_margin

__all__ = ["CheckResult", "CheckContext", "CHECKS", "run_checks"]

#: check name -> (title, function(ctx) -> list of Diagnostic)
CHECKS = {
    "reach": ("Reachability: IK domain, actuator strokes, singularities", check_reach),
    "conditioning": ("Conditioning: transmission factors, condition number, parallelogram angle",
                     check_conditioning),
    "actuator-velocity": ("Actuator velocity limits", lambda c: check_actuators(c, "velocity")),
    "actuator-acceleration": ("Actuator acceleration limits",
                              lambda c: check_actuators(c, "acceleration")),
    "bar-stress": ("Parallelogram bar stress and buckling", check_stress),
    "collision": ("Bars, carriages and tool against fixture and stock meshes", check_collision),
    "workspace-margin": ("Smallest margin to the well-conditioned workspace edge", check_margin),
}


def run_checks(toolpath, samples, joints, plan, machine, only=None, *, fixtures=(),
               margin=False, margin_to_beat=None, room=None) -> tuple[CheckResult, ...]:
    """Run every check (or those named in ``only``) and return their results in order.

    ``fixtures`` (orthopost.geometry.fixture.Fixture objects) enable the
    collision check; ``margin`` the workspace-margin measurement;
    ``margin_to_beat`` (mm), the smallest margin of the program's other chunks so far;
    ``room`` ({(code, unit): n}), how many more diagnostics of each kind the program may
    list (a streamed run's per-program cap: the compiled screens then list at most that
    many, at least one, the last with the "(N more ...)" count of the rest).
    """
    ctx = CheckContext(toolpath, samples, joints, plan, machine, tuple(fixtures), margin,
                       margin_to_beat, room)
    out = []
    for name, (title, fn) in CHECKS.items():
        if only is not None and name not in only:
            continue
        found = fn(ctx)
        out.append(CheckResult(name, title, tuple(found or ()), applicable=found is not None))
    return tuple(out)
