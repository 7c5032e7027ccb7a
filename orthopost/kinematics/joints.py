"""The kinematics stage's output: :class:`JointSamples`, joint-space quantities per sample."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["JointSamples"]


@dataclass(frozen=True)
class JointSamples:
    """Joint-space quantities at every path sample (``n`` samples).

    Where a sample is unreachable (``reachable`` False) the float arrays hold
    NaN: there is no value; ``reachable`` is the signal, never the NaN.

    Attributes
    ----------
    p_k : (n, 3) float64, mm, platform reference point in the kinematic frame K
    reachable : (n,) bool, every leg's IK radicand >= 0
    radicand : (n, 3) float64, mm², L² - (the two other coordinates)², the IK
        domain margin of each leg (negative = unreachable)
    rho : (n, 3) float64, mm, actuator positions (rho_i = L at the isotropic point)
    ne : (n, 3) float64, n_i . e_i, the serial-singularity measure (0 = singular)
    det : (n,) float64, det N (rows n_i), the parallel-singularity measure
    psi : (n, 3) float64, velocity transmission factors (singular values of J), ascending
    kappa : (n,) float64, psi_max / psi_min
    alpha : (n, 3) float64, rad, parallelogram angle of each leg
    drho_ds : (n, 3) float64, mm/mm, rho'(s) = J⁻¹ t (t the unit tangent)
    d2rho_ds2 : (n, 3) float64, 1/mm, rho''(s)
    bar_force : (n, 3) float64, N, worst-case axial force in a bar of each leg
        (tool force of the machine's design magnitude in any direction, plus the
        design torque's couple)
    stress : (n, 3) float64, MPa, bar_force / section area
    buckling_margin : (n, 3) float64, Euler buckling load / bar_force (>= 1 is safe)
    """

    p_k: np.ndarray
    reachable: np.ndarray
    radicand: np.ndarray
    rho: np.ndarray
    ne: np.ndarray
    det: np.ndarray
    psi: np.ndarray
    kappa: np.ndarray
    alpha: np.ndarray
    drho_ds: np.ndarray
    d2rho_ds2: np.ndarray
    bar_force: np.ndarray
    stress: np.ndarray
    buckling_margin: np.ndarray

    def __len__(self) -> int:
        return len(self.reachable)
