"""Velocity transmission factors and the condition number, in closed form.

The transmission factors ``psi_k`` are the singular values of the Jacobian J
(``p_dot = J rho_dot``), i.e. ``1 / sqrt(lambda_k)`` with ``lambda_k`` the
eigenvalues of ``G = J⁻¹ J⁻ᵀ`` (the same as those of ``J⁻ᵀ J⁻¹``).  With
``J⁻¹ = D N``, ``D = diag(1 / (n_i . e_i))``, G's entries are
``G_ij = (n_i . n_j) / ((n_i . e_i)(n_j . e_j))``: six numbers per sample.

Its eigenvalues come from the trigonometric (Smith 1961) solution of the
characteristic cubic, completed by a deflation where two eigenvalues nearly
coincide, evaluated component-wise on ``(c,)`` arrays: ~100 ns/sample
against ~1.4 µs for a batched ``np.linalg.svd`` (bench/bench_kinematics.py).
numpy's SVD is the tests' oracle.
"""

from __future__ import annotations

import numpy as np

from .orthoglide import CHUNK, Scratch, _det_soa, _diag_soa, _dot, _matrices, _soa

__all__ = ["sym3_eigvalsh", "transmission_factors"]

_TWO_THIRDS_PI = 2.0 * np.pi / 3.0


#: Above this |r| two eigenvalues are close enough for the trigonometric
#: formula's error, ~eps / sqrt(1 - |r|), to exceed a few ulps: those samples
#: are deflated instead (at 0.99 the plain formula is still within ~10 eps).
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
    entries = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64)
                                    for a in (a00, a11, a22, a01, a02, a12)))
    shape = entries[0].shape
    flat = [a.reshape(-1) for a in entries]
    n = flat[0].size
    D = np.stack(flat[:3])
    O = np.stack((flat[3], flat[5], flat[4]))  # (a01, a12, a20): cyclic order
    if det is not None:
        det = np.ascontiguousarray(np.broadcast_to(np.asarray(det, dtype=np.float64),
                                                   shape).reshape(-1))
    lam = np.empty((3, n))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        _eigvalsh_into(D, O, det, lam, Scratch(n))
    return lam[0].reshape(shape), lam[1].reshape(shape), lam[2].reshape(shape)


def _eigvalsh_into(D, O, det, lam, ws) -> None:
    """:func:`sym3_eigvalsh` in place, on component-first arrays of ``k`` matrices.

    D : (3, k) diagonals (a00, a11, a22); O : (3, k) off-diagonals in cyclic
    order (a01, a12, a20); det : (k,) or None; lam : (3, k) output, ascending
    rows; ws : :class:`~orthopost.kinematics.orthoglide.Scratch` of >= k columns.
    Every operation writes into ``lam`` or ``ws`` (no temporaries of size k
    except on the rows that are deflated).  Call under ``np.errstate``
    ignoring divide/invalid/over.
    """
    k = D.shape[1]
    q, p, t, u, db, r, two_p, phi = (ws.v(name, k) for name in
                                     ("e_q", "e_p", "e_t", "e_u", "e_db", "e_r", "e_2p", "e_phi"))
    B, B2, O2 = ws.m("e_B", 3, k), ws.m("e_B2", 3, k), ws.m("e_O2", 3, k)
    np.add(D[0], D[1], out=q)
    np.add(q, D[2], out=q)
    np.multiply(q, 1.0 / 3.0, out=q)
    np.subtract(D, q, out=B)  # the deviator's diagonal
    b00, b11, b22 = B
    a01, a12, a02 = O
    np.multiply(O, O, out=O2)
    np.multiply(B, B, out=B2)
    # p = sqrt((b00² + b11² + b22² + 2 (a01² + a02² + a12²)) / 6)
    np.add(O2[0], O2[2], out=t)
    np.add(t, O2[1], out=t)
    np.multiply(t, 2.0, out=t)
    np.add(B2[0], B2[1], out=p)
    np.add(p, B2[2], out=p)
    np.add(p, t, out=p)
    np.multiply(p, 1.0 / 6.0, out=p)
    np.sqrt(p, out=p)
    # det(B) = b00 (b11 b22 - a12²) - a01 (a01 b22 - a12 a02) + a02 (a01 a12 - b11 a02)
    np.multiply(b11, b22, out=db)
    np.subtract(db, O2[1], out=db)
    np.multiply(db, b00, out=db)
    np.multiply(a01, b22, out=t)
    np.multiply(a12, a02, out=u)
    np.subtract(t, u, out=t)
    np.multiply(t, a01, out=t)
    np.subtract(db, t, out=db)
    np.multiply(a01, a12, out=t)
    np.multiply(b11, a02, out=u)
    np.subtract(t, u, out=t)
    np.multiply(t, a02, out=t)
    np.add(db, t, out=db)
    # r = det(B) / (2 p³), clipped; 0 where p = 0 (or NaN)
    np.multiply(p, 2.0, out=two_p)
    np.multiply(two_p, p, out=t)
    np.multiply(t, p, out=t)
    np.divide(db, t, out=r)
    np.clip(r, -1.0, 1.0, out=r)
    flag = ws.flags("e_flag", k)
    np.greater(p, 0.0, out=flag)
    if not flag.all():
        np.logical_not(flag, out=flag)
        r[flag] = 0.0
    np.arccos(r, out=phi)
    np.multiply(phi, 1.0 / 3.0, out=phi)
    # deviatoric eigenvalues mu = lambda - q, in lam's rows (max, mid; min if needed)
    mu_min, mu_mid, mu_max = lam
    np.cos(phi, out=t)
    np.multiply(two_p, t, out=mu_max)
    np.subtract(phi, _TWO_THIRDS_PI, out=t)
    np.cos(t, out=t)
    np.multiply(two_p, t, out=mu_mid)
    if det is None:
        np.add(phi, _TWO_THIRDS_PI, out=t)
        np.cos(t, out=t)
        np.multiply(two_p, t, out=mu_min)
    np.abs(r, out=t)
    np.greater(t, _DEFLATE_R, out=flag)
    close = np.flatnonzero(flag)
    if close.size:
        top = r[close] > 0
        low = (mu_min[close] if det is None
               else two_p[close] * np.cos(phi[close] + _TWO_THIRDS_PI))
        iso = np.where(top, mu_max[close], low)
        lo, hi = _deflated_pair(b00[close], b11[close], b22[close], a01[close], a02[close],
                                a12[close], iso)
        ok = np.isfinite(lo) & np.isfinite(hi)  # else no eigenvector: keep trig values
        sel, top, iso, lo, hi = close[ok], top[ok], iso[ok], lo[ok], hi[ok]
        # sort: the isolated value may be overtaken by the pair by rounding
        mu_max[sel] = np.where(top, np.maximum(iso, hi), hi)
        mu_mid[sel] = np.where(top, np.minimum(iso, hi), np.maximum(iso, lo))
        if det is None:
            mu_min[sel] = np.where(top, lo, np.minimum(iso, lo))
    np.add(mu_max, q, out=mu_max)  # now lam_max
    np.add(mu_mid, q, out=mu_mid)
    if det is None:
        np.add(mu_min, q, out=mu_min)
        return
    np.multiply(mu_max, mu_mid, out=t)
    np.divide(det, t, out=mu_min)
    np.minimum(mu_min, mu_mid, out=t)
    np.maximum(mu_min, mu_mid, out=mu_mid)
    np.copyto(mu_min, t)


def _deflated_pair(b00, b11, b22, a01, a02, a12, mu):
    """The two eigenvalues of the deviator B other than its eigenvalue ``mu`` (ascending).

    NaN where no eigenvector of ``mu`` can be formed (B = 0 to rounding).
    """
    # rows of (B - mu I): their three cross products are parallel to the
    # eigenvector; add them with aligned signs (no cancellation, and any zero
    # one drops out) instead of choosing the longest by a branch
    c00, c11, c22 = b00 - mu, b11 - mu, b22 - mu
    x = (a01 * a12 - a02 * c11, a02 * a01 - c00 * a12, c00 * c11 - a01 * a01)
    y = (a01 * c22 - a02 * a12, a02 * a02 - c00 * c22, c00 * a12 - a01 * a02)
    z = (c11 * c22 - a12 * a12, a12 * a02 - a01 * c22, a01 * a12 - c11 * a02)
    sy = np.copysign(1.0, x[0] * y[0] + x[1] * y[1] + x[2] * y[2])
    u = (x[0] + sy * y[0], x[1] + sy * y[1], x[2] + sy * y[2])
    sz = np.copysign(1.0, u[0] * z[0] + u[1] * z[1] + u[2] * z[2])
    u = (u[0] + sz * z[0], u[1] + sz * z[1], u[2] + sz * z[2])
    inv = 1.0 / np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    v0, v1, v2 = u[0] * inv, u[1] * inv, u[2] * inv

    # branch-free orthonormal basis (e, f) of v-perp (Duff et al. 2017)
    sg = np.copysign(1.0, v2)
    h = -1.0 / (sg + v2)
    k = v0 * v1 * h
    e0, e1, e2 = 1.0 + sg * v0 * v0 * h, sg * k, -sg * v0
    f0, f1, f2 = k, sg + v1 * v1 * h, -v1

    # 2x2 projection of B on (e, f)
    be0 = b00 * e0 + a01 * e1 + a02 * e2
    be1 = a01 * e0 + b11 * e1 + a12 * e2
    be2 = a02 * e0 + a12 * e1 + b22 * e2
    m_ee = e0 * be0 + e1 * be1 + e2 * be2
    m_ef = f0 * be0 + f1 * be1 + f2 * be2
    m_ff = (f0 * (b00 * f0 + a01 * f1 + a02 * f2) + f1 * (a01 * f0 + b11 * f1 + a12 * f2)
            + f2 * (a02 * f0 + a12 * f1 + b22 * f2))
    half = np.hypot(0.5 * (m_ee - m_ff), m_ef)
    mean = 0.5 * (m_ee + m_ff)
    return mean - half, mean + half


def _psi_kappa_into(lam, psi, kappa) -> None:
    """psi = 1/sqrt(lambda) (ascending: lam is), kappa = sqrt(lam_max / lam_min), in place.

    lam : (3, k) ascending eigenvalues of G; psi : (3, k) out; kappa : (k,) out.
    """
    np.sqrt(lam[::-1], out=psi)
    np.divide(1.0, psi, out=psi)
    np.divide(lam[2], lam[0], out=kappa)
    np.sqrt(kappa, out=kappa)


def _transmission_soa(N: np.ndarray, ne: np.ndarray, det: np.ndarray):
    """psi (3, c) ascending and kappa (c,) from a (3, 3, c) leg matrix (any rows n_i).

    The numpy formulation of :func:`transmission_factors`' compiled kernels, kept as
    their reference (tests/kinematics/test_conditioning.py compares them bit for bit)."""
    k = N.shape[2]
    ws = Scratch(k)
    D, O, lam = ws.m("g_D", 3, k), ws.m("g_O", 3, k), ws.m("g_lam", 3, k)
    psi, kappa = np.empty((3, k)), np.empty(k)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inv = 1.0 / ne
        for i in range(3):
            D[i] = _dot(N[i], N[i]) * (inv[i] * inv[i])
        for row, (i, j) in enumerate(((0, 1), (1, 2), (0, 2))):
            O[row] = _dot(N[i], N[j]) * (inv[i] * inv[j])
        det_g = (det * inv[0] * inv[1] * inv[2]) ** 2
        _eigvalsh_into(D, O, det_g, lam, ws)
        _psi_kappa_into(lam, psi, kappa)
    return psi, kappa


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
    and the cubic per sample, numpy's ``arccos``, then the eigenvalues), the same
    operations as :func:`_transmission_soa` on CHUNK samples at a time.
    """
    from ._stage_kernels import eigen_finish, transmission_prepare

    N = _matrices(N)
    n = len(N)
    psi, kappa = np.empty((n, 3)), np.empty(n)
    E = np.empty((11, min(CHUNK, max(n, 1))))
    every = np.ones(min(CHUNK, max(n, 1)), dtype=bool)
    with np.errstate(invalid="ignore"):
        for lo in range(0, n, CHUNK):
            hi = min(lo + CHUNK, n)
            e = E[:, :hi - lo]
            transmission_prepare(N[lo:hi], e)
            np.arccos(e[9], out=e[10])
            eigen_finish(e, every[:hi - lo], psi[lo:hi].T, kappa[lo:hi])
    return psi, kappa
