"""orthopost.kinematics: the Orthoglide's kinematics, vectorized (docs/kinematics.md).

Entry function :func:`evaluate` (PathSamples -> :class:`JointSamples`); the
building blocks below are public for the other stages (time law, workspace
maps, joint-space program).  Positions are in the kinematic frame K, mm.

Position kinematics: :func:`inverse`, :func:`direct`.
Velocity: :func:`leg_directions`, :func:`inverse_jacobian`, :func:`serial_measure`,
:func:`parallel_measure`, :func:`joint_velocity`, :func:`joint_acceleration`,
:func:`path_derivatives`.
Conditioning: :func:`transmission_factors`, :func:`sym3_eigvalsh`.
Statics: :func:`parallelogram_angles`, :func:`couple_force`, :func:`leg_forces`,
:func:`worst_leg_force`, :func:`euler_buckling_load`, :func:`bar_loads`.
"""

from . import conditioning, orthoglide, statics
from .conditioning import sym3_eigvalsh, transmission_factors
from .joints import JointSamples
from .orthoglide import (direct, inverse, inverse_jacobian, joint_acceleration, joint_velocity,
                         leg_directions, parallel_measure, path_derivatives, serial_measure)
from .stage import evaluate, evaluate_points
from .statics import (bar_loads, couple_force, euler_buckling_load, leg_forces,
                      parallelogram_angles, worst_leg_force)

__all__ = ["evaluate", "evaluate_points", "JointSamples",
           *orthoglide.__all__, *conditioning.__all__, *statics.__all__]
