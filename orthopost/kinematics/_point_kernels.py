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
