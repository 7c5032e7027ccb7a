"""The time law's output: :class:`Plan`, machine time at every sample."""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from ..diagnostics import Diagnostic

__all__ = ["Plan", "Constraint"]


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

    def __len__(self) -> int:
        return len(self.t)
