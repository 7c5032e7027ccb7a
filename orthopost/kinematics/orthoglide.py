"""Orthoglide position and velocity kinematics, vectorized over samples.

Array forms
-----------
Public functions take and return **sample-first** arrays: points ``(n, 3)``,
leg matrices ``N`` ``(n, 3, 3)`` with row ``i`` the unit leg vector ``n_i``.
Several have a private ``_*_soa`` twin that works on **component-first** arrays
(``(3, c)`` vectors, ``(3, 3, c)`` matrices: every component a contiguous ``(c,)``
array): the numpy formulation of the compiled kernel the public function runs
(``_point_kernels``), kept as its test reference.

All positions are in the kinematic frame K (origin at the isotropic point,
axes along the actuators e_x, e_y, e_z), in mm; ``L`` is the leg (bar) length
in mm.  The equations and their derivations are in docs/kinematics.md.
"""

from __future__ import annotations

import threading

import numpy as np

__all__ = [
    "inverse",
    "direct",
    "leg_directions",
    "inverse_jacobian",
    "serial_measure",
    "parallel_measure",
    "joint_velocity",
    "joint_acceleration",
    "path_derivatives",
]

#: Samples per kernel call in transmission_factors and sym3_eigvalsh: their
#: (11, CHUNK) scratch between the compiled parts (1.4 MB) stays in the L2 cache.
CHUNK = 16384

#: cyclic successor indices: leg i's two "other" axes are (i+1) % 3 and (i+2) % 3
_NEXT = (1, 2, 0)
_NEXT2 = (2, 0, 1)


_LOCAL = threading.local()


def scratch(rows: int, cols: int) -> np.ndarray:
    """The calling thread's (rows, cols) float64 work buffer, reused call after call (a
    fresh 1.4 MB buffer per call costs ~350 page faults on this kind of VM).  The caller
    must be done with it before it calls anything that could use it again."""
    buf = getattr(_LOCAL, "buf", None)
    if buf is None or buf.size < rows * cols:
        buf = _LOCAL.buf = np.empty(rows * cols)
    return buf[:rows * cols].reshape(rows, cols)


# -- input checking -------------------------------------------------------------
def _vectors(a, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must be an (n, 3) array, got shape {a.shape}")
    return a


def _matrices(a, name: str = "N") -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 3 or a.shape[1:] != (3, 3):
        raise ValueError(f"{name} must be an (n, 3, 3) array, got shape {a.shape}")
    return a


def _length(L) -> float:
    L = float(L)
    if not L > 0 or not np.isfinite(L):
        raise ValueError(f"leg length L must be a finite positive number, got {L}")
    return L


def _soa(a: np.ndarray) -> np.ndarray:
    """(n, 3) -> contiguous (3, n); (n, 3, 3) -> contiguous (3, 3, n)."""
    return np.ascontiguousarray(np.moveaxis(a, 0, -1))


def _sample_first(a: np.ndarray) -> np.ndarray:
    """Inverse of :func:`_soa`, C-contiguous."""
    return np.ascontiguousarray(np.moveaxis(a, -1, 0))


# -- component-first cores ---------------------------------------------------------
def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot products of (3, c) vectors -> (c,)."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products of (3, c) vectors -> (3, c)."""
    return np.stack((a[1] * b[2] - a[2] * b[1],
                     a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]))


def _inverse_soa(P: np.ndarray, L: float):
    """IK on (3, c) points: returns ``rho, radicand, s`` (each (3, c), mm / mm²).

    The numpy formulation of :func:`inverse`'s compiled kernel, kept as its reference
    (tests/kinematics/test_position.py compares them bit for bit).

    ``s_i = sqrt(radicand_i) = rho_i - p_i`` is the carriage's lead over the
    tool along e_i (``L * n_i . e_i``); NaN where the radicand is negative.
    """
    sq = P * P
    rad = np.empty_like(P)
    for i in range(3):
        rad[i] = (L * L - sq[_NEXT[i]]) - sq[_NEXT2[i]]
    with np.errstate(invalid="ignore"):
        s = np.sqrt(rad)
    return P + s, rad, s


def _direct_soa(R: np.ndarray, L: float):
    """DK on (3, c) joint coordinates: returns ``p`` (3, c), ``ok`` (c,), ``disc`` (c,).

    See :func:`direct` for the root choice.
    """
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r2 = R * R
        B = (0.25 / r2).sum(axis=0)
        A = 0.25 * r2.sum(axis=0)
        disc = 0.25 - 4.0 * B * (A - L * L)
        # both terms negative: no cancellation in the working-mode (smaller) root
        w = (-0.5 - np.sqrt(disc)) / (2.0 * B)
        P = (r2 + w) / (2.0 * R)
        ok = (disc >= 0) & (R > 0).all(axis=0)
    P[:, ~ok] = np.nan
    return P, ok, disc


def _legs_soa(P: np.ndarray, s: np.ndarray, L: float) -> np.ndarray:
    """Leg matrix (3, 3, c): row i is n_i = (rho_i e_i - p) / L, with s = rho - p.

    The numpy formulation of :func:`leg_directions`' compiled kernel (its test reference)."""
    N = np.empty((3, 3, P.shape[1]))
    inv_L = 1.0 / L
    for i in range(3):
        for j in range(3):
            N[i, j] = s[i] * inv_L if i == j else P[j] * -inv_L
    return N


def _diag_soa(N: np.ndarray) -> np.ndarray:
    """n_i . e_i, (3, c)."""
    return np.stack((N[0, 0], N[1, 1], N[2, 2]))


def _det_soa(N: np.ndarray) -> np.ndarray:
    """det N (c,) as the triple product n_0 . (n_1 x n_2)."""
    return _dot(N[0], _cross(N[1], N[2]))


def _joint_velocity_soa(N: np.ndarray, V: np.ndarray, ne: np.ndarray) -> np.ndarray:
    """rho_dot_i = (n_i . v) / (n_i . e_i); V (3, c) -> (3, c)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.stack([_dot(N[i], V) for i in range(3)]) / ne


def _joint_acceleration_soa(N, V, A, rd, ne, L: float) -> np.ndarray:
    """rho_ddot_i = (n_i . a - |rho_dot_i e_i - v|² / L) / (n_i . e_i), (3, c)."""
    out = np.empty_like(V)
    sq = V * V
    with np.errstate(divide="ignore", invalid="ignore"):
        for i in range(3):
            w2 = (rd[i] - V[i]) ** 2 + sq[_NEXT[i]] + sq[_NEXT2[i]]
            out[i] = (_dot(N[i], A) - w2 / L) / ne[i]
    return out


# -- public, sample-first -----------------------------------------------------------
def inverse(p, L):
    """Inverse kinematics (working mode: each carriage beyond the tool on its axis).

    ``rho_x = x + sqrt(L² - y² - z²)`` and cyclically.

    Parameters
    ----------
    p : (n, 3) float, mm, platform reference points in K
    L : float, mm, leg length

    Returns
    -------
    rho : (n, 3) float, mm, actuator coordinates (``rho_i = L`` at ``p = 0``);
        NaN for each leg whose radicand is negative
    radicand : (n, 3) float, mm², ``L² - (the two other coordinates)²``: the
        IK domain margin of each leg (negative = unreachable)
    """
    from ._point_kernels import inverse_into

    p = _vectors(p, "p")
    L = _length(L)
    rho, rad = np.empty(p.shape), np.empty(p.shape)
    with np.errstate(invalid="ignore"):
        inverse_into(p, L, rho, rad)  # _inverse_soa's operations, compiled
    return rho, rad


def direct(rho, L):
    """Direct kinematics in closed form (working assembly mode).

    The platform point is the intersection of the spheres of radius ``L``
    centred on the carriages ``rho_i e_i``.  Subtracting ``|p|²`` gives
    ``p_i = (rho_i² + w) / (2 rho_i)`` with ``w = |p|² - L²``; substituting into
    ``|p|² = w + L²`` gives ``B w² + w/2 + (A - L²) = 0`` with
    ``B = Σ 1/(4 rho_i²)``, ``A = Σ rho_i²/4``.  Since
    ``Σ p_i/rho_i = 3/2 + 2 B w``, the smaller root
    ``w = (-1/2 - sqrt(D)) / (2B)``, ``D = 1/4 - 4 B (A - L²)``, is the one with
    ``Σ p_i/rho_i = 1 - sqrt(D) < 1``: the platform on the origin side of the
    plane through the three carriages (the working mode; the other root is its
    mirror image in that plane).  ``D = 0`` is the parallel singularity.

    Parameters
    ----------
    rho : (n, 3) float, mm, actuator coordinates
    L : float, mm, leg length

    Returns
    -------
    p : (n, 3) float, mm, platform point in K; NaN where not ``ok``
    ok : (n,) bool, a working-mode pose exists: ``D >= 0`` and every
        ``rho_i > 0``.  Then :func:`inverse` maps ``p`` back onto ``rho``:
        the smaller root has ``w < 0`` (both terms of its numerator are
        negative, ``B > 0``), so ``rho_i - p_i = (rho_i² - w) / (2 rho_i) > 0``
        -- every carriage is ahead of the tool, the IK's working mode.
    """
    R = _soa(_vectors(rho, "rho"))
    P, ok, _ = _direct_soa(R, _length(L))
    return _sample_first(P), ok


def leg_directions(p, rho, L):
    """Leg unit vectors ``n_i = (rho_i e_i - p) / L`` (tool -> carriage).

    Parameters
    ----------
    p : (n, 3) float, mm, points in K
    rho : (n, 3) float, mm, actuator coordinates of ``p`` (from :func:`inverse`)
    L : float, mm

    Returns
    -------
    N : (n, 3, 3) float, row ``i`` is ``n_i`` (unit when ``rho = inverse(p)``)
    """
    from ._point_kernels import legs_into

    p, rho = _vectors(p, "p"), _vectors(rho, "rho")
    if p.shape != rho.shape:
        raise ValueError(f"p and rho must have the same shape, got {p.shape} and {rho.shape}")
    N = np.empty((len(p), 3, 3))
    legs_into(p, rho, 1.0 / _length(L), N)  # _legs_soa's operations, compiled
    return N


def serial_measure(N):
    """``n_i . e_i`` (n, 3): cosine of leg i to the plane normal to its axis; 0 = serial singularity."""
    N = _matrices(N)
    return np.ascontiguousarray(np.diagonal(N, axis1=1, axis2=2))


def parallel_measure(N):
    """``det N`` (n,): 0 = parallel singularity (legs coplanar); 1 at the isotropic point."""
    return _det_soa(_soa(_matrices(N)))


def inverse_jacobian(N):
    """``J⁻¹ = diag(1 / (n_i . e_i)) N`` (n, 3, 3), so that ``rho_dot = J⁻¹ p_dot``."""
    N = _matrices(N)
    with np.errstate(divide="ignore", invalid="ignore"):
        return N / serial_measure(N)[:, :, None]


def joint_velocity(N, p_dot):
    """Actuator velocities ``rho_dot_i = (n_i . p_dot) / (n_i . e_i)``.

    Parameters
    ----------
    N : (n, 3, 3) float, leg unit vectors (rows)
    p_dot : (n, 3) float, mm/s (or any length/time unit), tool velocity in K

    Returns
    -------
    rho_dot : (n, 3) float, same unit as ``p_dot``
    """
    Ns = _soa(_matrices(N))
    V = _soa(_vectors(p_dot, "p_dot"))
    return _sample_first(_joint_velocity_soa(Ns, V, _diag_soa(Ns)))


def joint_acceleration(N, p_dot, p_ddot, L, rho_dot=None):
    """Actuator accelerations
    ``rho_ddot_i = (n_i . p_ddot - |rho_dot_i e_i - p_dot|² / L) / (n_i . e_i)``.

    Derived by differentiating ``n_i . (rho_dot_i e_i - p_dot) = 0`` once more,
    with ``dn_i/dt = (rho_dot_i e_i - p_dot) / L``.

    Parameters
    ----------
    N : (n, 3, 3) float, leg unit vectors (rows)
    p_dot : (n, 3) float, mm/s, tool velocity in K
    p_ddot : (n, 3) float, mm/s², tool acceleration in K
    L : float, mm
    rho_dot : (n, 3) float, mm/s, optional (computed when not given)

    Returns
    -------
    rho_ddot : (n, 3) float, mm/s²
    """
    Ns = _soa(_matrices(N))
    V = _soa(_vectors(p_dot, "p_dot"))
    A = _soa(_vectors(p_ddot, "p_ddot"))
    ne = _diag_soa(Ns)
    rd = _joint_velocity_soa(Ns, V, ne) if rho_dot is None else _soa(_vectors(rho_dot, "rho_dot"))
    return _sample_first(_joint_acceleration_soa(Ns, V, A, rd, ne, _length(L)))


def path_derivatives(N, tangent, curvature, L):
    """Derivatives of the joint coordinates along the path length s.

    ``rho'(s) = J⁻¹ t`` and ``rho''(s)`` from :func:`joint_acceleration` with
    ``p_dot = t`` and ``p_ddot = d²p/ds²`` (time replaced by path length).

    Parameters
    ----------
    N : (n, 3, 3) float, leg unit vectors (rows)
    tangent : (n, 3) float, unit tangent dp/ds in K
    curvature : (n, 3) float, 1/mm, d²p/ds² in K
    L : float, mm

    Returns
    -------
    drho_ds : (n, 3) float, mm/mm
    d2rho_ds2 : (n, 3) float, 1/mm
    """
    from ._point_kernels import path_derivatives_into

    N = _matrices(N)
    T = _vectors(tangent, "tangent")
    C = _vectors(curvature, "curvature")
    if not len(N) == len(T) == len(C):
        raise ValueError(f"N, tangent and curvature need one row per sample, got {len(N)}, "
                         f"{len(T)} and {len(C)}")
    d1, d2 = np.empty(T.shape), np.empty(T.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        # _joint_velocity_soa's and _joint_acceleration_soa's operations, compiled
        path_derivatives_into(N, T, C, _length(L), d1, d2)
    return d1, d2
