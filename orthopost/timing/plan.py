"""The time law's output: :class:`Plan`, machine time at every sample."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from ..diagnostics import Diagnostic

__all__ = ["Plan", "Constraint", "ToolTime", "Utilisation"]


class Constraint(enum.IntEnum):
    """What limited a block's speed (``Plan.limiting``)."""

    FEED = 0  # the programmed F
    RAPID = 1  # the machine's rapid feed
    VELOCITY_1 = 2  # actuator 1 velocity limit (2, 3, 4 = actuators 1..3)
    VELOCITY_2 = 3
    VELOCITY_3 = 4
    ACCELERATION_1 = 5
    ACCELERATION_2 = 6
    ACCELERATION_3 = 7
    JERK_1 = 8
    JERK_2 = 9
    JERK_3 = 10
    CARTESIAN_ACCELERATION = 11
    CORNER = 12
    NONE = 13  # dwell or zero-length block

    @property
    def label(self) -> str:
        return self.name.lower().replace("_", " ")


@dataclass(frozen=True)
class ToolTime:
    """Machine time of one run of consecutive segments with the same tool in the spindle."""

    tool: int  # tool number (0 = none)
    line: int  # source line of the run's first segment
    start: float  # s, planned machine time at the run's start
    duration: float  # s, dwells included


@dataclass(frozen=True)
class Utilisation:
    """Peak actuator rates of a plan, re-derived by finite differences of rho(t).

    Each field is (3,) float64: peak |rate| / limit per actuator (1.0 = at the
    limit); ``jerk_checked`` says whether the plan promised to respect jerk.
    """

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    jerk_checked: bool = False


@dataclass(frozen=True)
class Plan:
    """Planned motion along the samples (``n`` samples, ``m`` segments).

    Attributes
    ----------
    mode : str, the law that made it ("constant-feed", "safe", "programmed")
    t : (n,) float64, s, machine time of arrival at each sample (t[0] = 0),
        never decreasing; dwells are included
    speed : (n,) float64, mm/s, tool speed at each sample
    rho_dot : (n, 3) float64, mm/s, actuator velocities at each sample
    rho_ddot : (n, 3) float64, mm/s², actuator accelerations at each sample
    seg_time : (m,) float64, s, duration of each segment (dwells included)
    limiting : (m,) int8, :class:`Constraint` that bound each segment
    cycle_time : float, s
    diagnostics : tuple of Diagnostic (feed reductions, verification failures)
    feed_planned : (m,) float64, mm/min, highest planned tool speed in each
        segment (NaN for dwells and zero-length moves); compare with
        ``Toolpath.feed``.  None for laws that do not fill it.
    tool_times : tuple of ToolTime, cycle time per tool change
    utilisation : Utilisation or None, peak actuator rates re-derived from the plan
    """

    mode: str
    t: np.ndarray
    speed: np.ndarray
    rho_dot: np.ndarray
    rho_ddot: np.ndarray
    seg_time: np.ndarray
    limiting: np.ndarray
    cycle_time: float
    diagnostics: tuple[Diagnostic, ...] = ()
    feed_planned: np.ndarray | None = None
    tool_times: tuple[ToolTime, ...] = ()
    utilisation: Utilisation | None = None

    def __len__(self) -> int:
        return len(self.t)
