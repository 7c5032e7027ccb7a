"""Independent closed forms for the geometry tests (written here, not taken from orthopost).

Inverse kinematics from DESIGN.md §2 written out per leg, the Jacobian from its
definition, psi as numpy's singular values, the box's signed distance by hand.
"""

from __future__ import annotations

import numpy as np


def conditioned(p_k, L, stroke, psi_lo, psi_hi, kappa_max):
    """(n,) bool: inside the conditioned workspace, by SVD (numpy) of J."""
    p = np.asarray(p_k, float).reshape(-1, 3)
    x, y, z = p.T
    rad = np.stack((L * L - y * y - z * z, L * L - x * x - z * z, L * L - x * x - y * y), axis=1)
    ok = (rad >= 0).all(axis=1)
    rho = np.where(ok[:, None], p + np.sqrt(np.maximum(rad, 0)), np.nan)
    ok &= ((rho >= stroke[0]) & (rho <= stroke[1])).all(axis=1)
    out = np.zeros(len(p), bool)
    idx = np.nonzero(ok)[0]
    if len(idx):
        N = (rho[idx, :, None] * np.eye(3)[None] - p[idx, None, :]) / L  # rows n_i
        Jinv = N / np.einsum("nii->ni", N)[:, :, None]
        s = np.linalg.svd(np.linalg.inv(Jinv), compute_uv=False)
        out[idx] = (s.min(axis=1) >= psi_lo) & (s.max(axis=1) <= psi_hi) & (s.max(axis=1) / s.min(axis=1) <= kappa_max)
    return out


def box_sdf(p, lo, hi):
    """Signed distance to an axis-aligned box (+ outside), closed form."""
    p = np.asarray(p, float)
    c, h = (np.asarray(lo) + hi) / 2, (np.asarray(hi) - lo) / 2
    q = np.abs(p - c) - h
    return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(axis=-1), 0)


def fibonacci_sphere(n):
    """(n, 3) nearly uniform unit vectors."""
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    th = np.pi * (1 + 5 ** 0.5) * i
    return np.stack((np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)), axis=1)
