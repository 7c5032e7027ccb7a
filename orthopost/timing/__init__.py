"""The time law: machine time along the samples (DESIGN.md §3, docs/time-law.md).

Entry function :func:`plan`; output :class:`~orthopost.timing.plan.Plan`.
Modes are registered in :data:`MODES` (name -> function of
``(toolpath, samples, joints, machine)``).
"""

from __future__ import annotations

from .constant_feed import constant_feed
from .laws import plan_programmed, plan_safe
from .plan import Constraint, Plan

__all__ = ["plan", "Plan", "Constraint", "MODES", "DEFAULT_MODE", "JERK_MODES"]

#: time-law name -> planner function
MODES = {
    "constant": constant_feed,
    "safe": plan_safe,  # fastest within every actuator limit (timing/laws.py)
    "programmed": plan_programmed,  # a Cartesian controller at the programmed feeds
}

DEFAULT_MODE = "safe"

#: laws that can also limit jerk (``plan(..., jerk=True)``)
JERK_MODES = ("safe", "programmed")


def plan(toolpath, samples, joints, machine, mode: str = DEFAULT_MODE, jerk: bool = False) -> Plan:
    """Plan machine time along ``samples`` with the law named ``mode`` (see :data:`MODES`);
    ``jerk`` (safe and programmed only): jerk-limited as well (timing/jerk.py)."""
    try:
        law = MODES[mode]
    except KeyError:
        raise ValueError(f"unknown time law {mode!r}; known: {', '.join(MODES)}") from None
    if not jerk:
        return law(toolpath, samples, joints, machine)
    if mode not in JERK_MODES:
        raise ValueError(f"the {mode!r} time law has no jerk limit; use one of {', '.join(JERK_MODES)}")
    return law(toolpath, samples, joints, machine, jerk=True)
