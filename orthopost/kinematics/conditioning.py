"""Velocity transmission factors and the condition number, in closed form.

The transmission factors ``psi_k`` are the singular values of the Jacobian J
(``p_dot = J rho_dot``), i.e. ``1 / sqrt(lambda_k)`` with ``lambda_k`` the
eigenvalues of ``G = J⁻¹ J⁻ᵀ`` (the same as those of ``J⁻ᵀ J⁻¹``).  With
``J⁻¹ = D N``, ``D = diag(1 / (n_i . e_i))``, G's entries are
``G_ij = (n_i . n_j) / ((n_i . e_i)(n_j . e_j))``: six numbers per sample.

Its eigenvalues come from the trigonometric (Smith 1961) solution of the
characteristic cubic, completed by a deflation where two eigenvalues nearly
coincide, evaluated per matrix by the kinematics stage's compiled kernels
(``_stage_kernels``: the cubic's terms, numpy's vectorized ``arccos``, then the
eigenvalues): ~55 ns/sample against ~1.4 µs for a batched ``np.linalg.svd``
(bench/bench_kinematics.py).  numpy's SVD and eigvalsh are the tests' oracles;
tests/kinematics/_eig_reference.py keeps the numpy formulation these kernels
replaced, which they equal bit for bit.
"""

from __future__ import annotations

import numpy as np

from .orthoglide import CHUNK, _matrices, scratch

__all__ = ["sym3_eigvalsh", "transmission_factors"]

#: Above this |r| two eigenvalues are close enough for the trigonometric
#: formula's error, ~eps / sqrt(1 - |r|), to exceed a few ulps: those samples
#: are deflated instead (at 0.99 the plain formula is still within ~10 eps).
#: The kernels repeat it as a compile-time constant (``_stage_kernels._DEFLATE_R``).
_DEFLATE_R = 0.99


def sym3_eigvalsh(a00, a11, a22, a01, a02, a12, det=None):
    """Eigenvalues of real symmetric 3×3 matrices, given component-wise.

    Closed form, accurate to a few ulps of ``|A|`` everywhere, including
    repeated and nearly repeated eigenvalues:

    1. Trigonometric solution of the characteristic cubic: with
       ``q = tr(A)/3``, ``p = sqrt(tr((A - qI)²)/6)`` and
       ``r = det((A - qI)/p)/2``, the eigenvalues are
       ``q + 2p cos(acos(r)/3 + 2πk/3)``.  Where two eigenvalues nearly
       coincide, ``|r| -> 1`` and ``acos`` turns an ``eps`` error of ``r``
       into ``sqrt(eps)`` errors of both of them (1e-8 relative on the
       Orthoglide's diagonal x = y = z, where two transmission factors are
       equal by symmetry).  The third, *isolated* eigenvalue (the largest if
       ``r > 0``, else the smallest) only moves by ``O(eps)``.
    2. So where ``|r| > 0.99`` the pair is recomputed by deflation: the
       isolated eigenvalue's eigenvector ``v`` is parallel to the cross
       products of any two rows of ``A - lambda I`` (well conditioned: its gap
       to the pair is at least ``sqrt(3) p``); the pair are the eigenvalues of
       the 2×2 matrix of ``A - qI`` on an orthonormal basis of ``v⊥``,
       ``m ± hypot(d, m01)``, which has no cancellation even for equal
       eigenvalues.  Branch-free: the three cross products are summed with
       aligned signs, the basis is Duff et al.'s (2017).

    ``p = 0`` (a multiple of the identity, e.g. the isotropic point) gives
    three times ``q`` exactly; where no eigenvector can be formed (``A`` equal
    to ``qI`` up to rounding) the trigonometric values are kept, which are
    within ``~p`` of ``q`` and so exact to rounding.

    Parameters
    ----------
    a00, a11, a22, a01, a02, a12 : array_like, same shape
        The six independent entries of each matrix.
    det : array_like, optional
        ``det(A)`` when known more accurately than from the entries (e.g. as a
        square of a product).  The smallest eigenvalue is then
        ``det / (lambda_mid * lambda_max)``, which keeps its *relative*
        accuracy when it tends to 0 (near a singularity); without it the
        smallest eigenvalue is only accurate to ``eps * |A|``.

    Returns
    -------
    lam_min, lam_mid, lam_max : arrays of the input shape, ascending
    """
    from ._stage_kernels import eigvalsh_finish, eigvalsh_prepare

    entries = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64)
                                    for a in (a00, a11, a22, a01, a02, a12)))
    shape = entries[0].shape
    flat = [a.reshape(-1) for a in entries]
    n = flat[0].size
    D = np.stack(flat[:3])
    O = np.stack((flat[3], flat[5], flat[4]))  # (a01, a12, a20): cyclic order
    has_det = det is not None
    det = (np.ascontiguousarray(np.broadcast_to(np.asarray(det, dtype=np.float64),
                                                shape).reshape(-1))
           if has_det else np.zeros(1))
    lam = np.empty((3, n))
    E = scratch(11, min(CHUNK, max(n, 1)))
    with np.errstate(invalid="ignore"):
        for lo in range(0, n, CHUNK):
            hi = min(lo + CHUNK, n)
            e = E[:, :hi - lo]
            eigvalsh_prepare(D[:, lo:hi], O[:, lo:hi], det[lo:hi] if has_det else det,
                             has_det, e)
            np.arccos(e[9], out=e[10])
            eigvalsh_finish(e, has_det, lam[:, lo:hi])
    return lam[0].reshape(shape), lam[1].reshape(shape), lam[2].reshape(shape)


def transmission_factors(N):
    """Velocity transmission factors and condition number.

    Parameters
    ----------
    N : (n, 3, 3) float, leg unit vectors n_i as rows (see
        :func:`orthopost.kinematics.leg_directions`)

    Returns
    -------
    psi : (n, 3) float, singular values of J, ascending (1 at the isotropic
        point; ``psi_max`` -> inf at a parallel singularity, ``psi_min`` -> 0 at
        a serial one)
    kappa : (n,) float, ``psi_max / psi_min`` (1 = isotropic, inf = singular)

    Computed by the kinematics stage's compiled kernels (``_stage_kernels``: G's entries
    and the cubic per sample, numpy's ``arccos``, then the eigenvalues of
    :func:`sym3_eigvalsh` with det), CHUNK samples at a time.
    """
    from ._stage_kernels import eigen_finish, transmission_prepare

    N = _matrices(N)
    n = len(N)
    psi, kappa = np.empty((n, 3)), np.empty(n)
    E = scratch(11, min(CHUNK, max(n, 1)))
    every = np.ones(min(CHUNK, max(n, 1)), dtype=bool)
    with np.errstate(invalid="ignore"):
        for lo in range(0, n, CHUNK):
            hi = min(lo + CHUNK, n)
            e = E[:, :hi - lo]
            transmission_prepare(N[lo:hi], e)
            np.arccos(e[9], out=e[10])
            eigen_finish(e, every[:hi - lo], psi[lo:hi].T, kappa[lo:hi])
    return psi, kappa
