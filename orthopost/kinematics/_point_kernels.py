"""Compiled forms of two building blocks that other stages call on every sample:
:func:`orthopost.kinematics.inverse` and :func:`orthopost.kinematics.leg_directions`.

The same operations as their numpy formulations (``orthoglide._inverse_soa``,
``orthoglide._legs_soa``), per point on the sample-first arrays, without the
component-first copies there and back.  Compiled by :func:`orthopost._jit.kernel`;
imported lazily by those two functions.
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel


@kernel
def inverse_into(p, L, rho, radicand):
    """``radicand_i = (L² - p_{i+1}²) - p_{i+2}²``, ``rho_i = p_i + sqrt(radicand_i)``
    (NaN where the radicand is negative); p, rho, radicand (n, 3), mm / mm²."""
    L2 = L * L
    for k in range(p.shape[0]):
        x, y, z = p[k, 0], p[k, 1], p[k, 2]
        xx, yy, zz = x * x, y * y, z * z
        rx, ry, rz = (L2 - yy) - zz, (L2 - zz) - xx, (L2 - xx) - yy
        radicand[k, 0], radicand[k, 1], radicand[k, 2] = rx, ry, rz
        rho[k, 0] = x + np.sqrt(rx)
        rho[k, 1] = y + np.sqrt(ry)
        rho[k, 2] = z + np.sqrt(rz)


@kernel
def legs_into(p, rho, inv_L, N):
    """``N[k, i, i] = (rho_i - p_i) / L``, ``N[k, i, j] = -p_j / L`` (j != i), as
    ``s * inv_L`` and ``p * -inv_L``; p, rho (n, 3) mm, N (n, 3, 3)."""
    neg = -inv_L
    for k in range(p.shape[0]):
        for i in range(3):
            for j in range(3):
                if i == j:
                    N[k, i, j] = (rho[k, i] - p[k, i]) * inv_L
                else:
                    N[k, i, j] = p[k, j] * neg


@kernel
def path_derivatives_into(N, t, c, L, d1, d2):
    """``rho'_i = (n_i . t) / (n_i . e_i)`` and
    ``rho''_i = (n_i . c - ((rho'_i - t_i)² + t_{i+1}² + t_{i+2}²) / L) / (n_i . e_i)``
    (orthoglide._joint_velocity_soa and _joint_acceleration_soa's operations);
    N (n, 3, 3), t, c, d1, d2 (n, 3)."""
    for k in range(N.shape[0]):
        t0, t1, t2 = t[k, 0], t[k, 1], t[k, 2]
        c0, c1, c2 = c[k, 0], c[k, 1], c[k, 2]
        s0, s1, s2 = t0 * t0, t1 * t1, t2 * t2
        for i in range(3):
            ne = N[k, i, i]
            g = ((N[k, i, 0] * t0 + N[k, i, 1] * t1) + N[k, i, 2] * t2) / ne
            d1[k, i] = g
            ti = t0 if i == 0 else (t1 if i == 1 else t2)
            if i == 0:
                a, b = s1, s2
            elif i == 1:
                a, b = s2, s0
            else:
                a, b = s0, s1
            w2 = ((g - ti) * (g - ti) + a) + b
            dot_c = (N[k, i, 0] * c0 + N[k, i, 1] * c1) + N[k, i, 2] * c2
            d2[k, i] = (dot_c - w2 / L) / ne
