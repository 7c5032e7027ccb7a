"""Parallelogram angles and bar loads (seed paper §4), vectorized over samples.

Each leg is a parallelogram: two bars of length L, ``d`` apart along the
revolute axis ``u_i`` (the short sides).  Forces on one bar:

* the leg's share of the tool force: the axial leg forces ``F`` solve
  ``Σ F_i n_i = f`` (``F = N⁻ᵀ f``), split equally between the two bars;
* the couple of a torque ``C`` about the parallelogram's normal, carried as
  opposite axial forces ``±F_b``, ``F_b = C / (d cos alpha)`` (the bars'
  perpendicular distance is ``d cos alpha``).

The design case is a tool force of magnitude ``|f|`` in the worst direction:
``max |F_i| = |f| · ‖column i of N⁻¹‖ = |f| · |n_{i+1} × n_{i+2}| / |det N|``,
so the worst bar carries ``max |F_i| / 2 + |F_b|`` (tension or, with ``-f``,
compression).  Units: N, mm, MPa (N/mm²), N·mm for torques.
"""

from __future__ import annotations

import numpy as np

from .orthoglide import _NEXT, _NEXT2, _cross, _det_soa, _dot, _matrices, _soa, _vectors

__all__ = [
    "parallelogram_angles",
    "couple_force",
    "leg_forces",
    "worst_leg_force",
    "euler_buckling_load",
    "bar_loads",
]


def _alpha_soa(N: np.ndarray, U: np.ndarray) -> np.ndarray:
    """alpha_i = asin(n_i . u_i), (3, c) rad; U (3, 3) rows u_i."""
    c = np.stack([N[i, 0] * U[i, 0] + N[i, 1] * U[i, 1] + N[i, 2] * U[i, 2] for i in range(3)])
    return np.arcsin(np.clip(c, -1.0, 1.0))


def _worst_leg_force_soa(N: np.ndarray, det: np.ndarray, magnitude: float) -> np.ndarray:
    out = np.empty((3, N.shape[2]))
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = magnitude / np.abs(det)
        for i in range(3):
            c = _cross(N[_NEXT[i]], N[_NEXT2[i]])
            out[i] = np.sqrt(_dot(c, c)) * scale
    return out


def _bar_loads_soa(N, det, alpha, machine):
    bars = machine.bars
    with np.errstate(divide="ignore", invalid="ignore"):
        f_b = np.abs(couple_force(alpha, bars.design_torque, machine.geometry.parallelogram_spacing))
        force = 0.5 * _worst_leg_force_soa(N, det, bars.tool_force) + f_b
        stress = force / bars.section_area
        margin = euler_buckling_load(bars.youngs_modulus, bars.second_moment, machine.L) / force
    return force, stress, margin


def parallelogram_angles(N, axes):
    """Parallelogram angle of every leg, ``alpha_i = asin(n_i . u_i)``.

    Parameters
    ----------
    N : (n, 3, 3) float, leg unit vectors n_i as rows
    axes : (3, 3) float, row i is the revolute axis u_i (unit, ⊥ e_i), e.g.
        ``machine.revolute_axes``

    Returns
    -------
    alpha : (n, 3) float, rad (0 at the isotropic point, ±π/2 = the
        parallelogram folds flat)
    """
    U = np.asarray(axes, dtype=np.float64)
    if U.shape != (3, 3):
        raise ValueError(f"axes must be (3, 3), got shape {U.shape}")
    return np.ascontiguousarray(_alpha_soa(_soa(_matrices(N)), U).T)


def couple_force(alpha, torque, spacing):
    """Axial bar force of a torque's couple, ``F_b = C / (d cos alpha)``.

    Parameters
    ----------
    alpha : array_like, rad, parallelogram angle
    torque : float, N·mm, torque C about the parallelogram's normal
    spacing : float, mm, distance d between the two bars

    Returns
    -------
    F_b : array of alpha's shape, N (same sign as C)
    """
    return torque / (spacing * np.cos(alpha))


def leg_forces(N, f):
    """Axial leg forces ``F`` with ``Σ F_i n_i = f`` (positive: leg pulled toward its carriage).

    Parameters
    ----------
    N : (n, 3, 3) float, leg unit vectors n_i as rows
    f : (n, 3) float, N, force the legs exert on the platform, in K

    Returns
    -------
    F : (n, 3) float, N
    """
    N = _matrices(N)
    f = _vectors(f, "f")
    return np.linalg.solve(np.swapaxes(N, 1, 2), f[:, :, None])[:, :, 0]


def worst_leg_force(N, magnitude):
    """Largest ``|F_i|`` over every direction of a tool force of given magnitude.

    ``F = N⁻ᵀ f``, so ``max_{|f| = m} |F_i| = m · ‖column i of N⁻¹‖`` and
    column i of ``N⁻¹`` is ``(n_{i+1} × n_{i+2}) / det N``.

    Parameters
    ----------
    N : (n, 3, 3) float, leg unit vectors n_i as rows
    magnitude : float, N, |f|

    Returns
    -------
    (n, 3) float, N (inf at a parallel singularity)
    """
    Ns = _soa(_matrices(N))
    return np.ascontiguousarray(_worst_leg_force_soa(Ns, _det_soa(Ns), float(magnitude)).T)


def euler_buckling_load(youngs_modulus, second_moment, length):
    """Euler critical load of a pin-ended bar, ``π² E I / L²``.

    Parameters
    ----------
    youngs_modulus : float, MPa (N/mm²)
    second_moment : float, mm⁴
    length : float, mm

    Returns
    -------
    float, N
    """
    return np.pi**2 * youngs_modulus * second_moment / length**2


def bar_loads(N, alpha, machine):
    """Worst-case bar force, stress and buckling margin of every leg.

    ``bar_force_i = max|F_i| / 2 + |F_b,i|`` for the machine's design tool force
    (``machine.bars.tool_force``, any direction) and design torque
    (``machine.bars.design_torque``).

    Parameters
    ----------
    N : (n, 3, 3) float, leg unit vectors n_i as rows
    alpha : (n, 3) float, rad, parallelogram angles (:func:`parallelogram_angles`)
    machine : orthopost.machine.Machine

    Returns
    -------
    bar_force : (n, 3) float, N
    stress : (n, 3) float, MPa, ``bar_force / section_area``
    buckling_margin : (n, 3) float, Euler load / bar_force (>= 1 is safe)
    """
    Ns = _soa(_matrices(N))
    a = _soa(_vectors(alpha, "alpha"))
    out = _bar_loads_soa(Ns, _det_soa(Ns), a, machine)
    return tuple(np.ascontiguousarray(x.T) for x in out)
