"""Independent references for the kinematics tests, written from the geometry.

Nothing here calls orthopost.kinematics: the IK is the sphere geometry written
out leg by leg, and J comes from numpy (inverse + SVD).
"""

import numpy as np

L = 310.0
E = np.eye(3)


def ik(p, L=L):
    """rho_i: the carriage on axis e_i at distance L from p, ahead of it (loop over legs)."""
    p = np.atleast_2d(np.asarray(p, dtype=float))
    rho = np.empty_like(p)
    for i in range(3):
        others = [j for j in range(3) if j != i]
        with np.errstate(invalid="ignore"):  # NaN outside the domain
            rho[:, i] = p[:, i] + np.sqrt(L**2 - (p[:, others] ** 2).sum(axis=1))
    return rho


def legs(p, L=L):
    """(n, 3, 3): rows (carriage_i - p) / L, carriages from :func:`ik`."""
    p = np.atleast_2d(np.asarray(p, dtype=float))
    rho = ik(p, L)
    return (rho[:, :, None] * E[None] - p[:, None, :]) / L


def jacobian(p, L=L):
    """J = (J⁻¹)⁻¹ with J⁻¹ = d rho / d p written as rows n_i / (n_i . e_i)."""
    N = legs(p, L)
    jinv = N / np.diagonal(N, axis1=1, axis2=2)[:, :, None]
    return np.linalg.inv(jinv)


def psi_svd(p, L=L):
    """Singular values of J, ascending, by numpy's SVD."""
    return np.linalg.svd(jacobian(p, L), compute_uv=False)[:, ::-1]
