"""The numpy formulation of the conditioning kernels, the oracle they equal bit for bit.

orthopost/kinematics/conditioning.py computed the eigenvalues of symmetric 3x3 matrices
(``sym3_eigvalsh``) and the transmission factors (``transmission_factors``) with these
numpy passes over component-first arrays before the compiled kernels of
``_stage_kernels`` (which do the same operations in the same order per matrix) replaced
them.  Kept here as the kernels' reference: test_conditioning.py compares them bit for bit
(and both with numpy's eigvalsh and SVD).
"""

import numpy as np

_TWO_THIRDS_PI = 2.0 * np.pi / 3.0
_DEFLATE_R = 0.99


class Scratch:
    """Named float64 work buffers of ``c`` columns (views of ``k <= c`` columns)."""

    def __init__(self, c):
        self.c = int(c)
        self._buf = {}

    def m(self, name, rows, k):
        if name not in self._buf:
            self._buf[name] = np.empty((rows, self.c))
        return self._buf[name][:, :k]

    def v(self, name, k):
        if name not in self._buf:
            self._buf[name] = np.empty(self.c)
        return self._buf[name][:k]

    def flags(self, name, k):
        if name not in self._buf:
            self._buf[name] = np.empty(self.c, dtype=bool)
        return self._buf[name][:k]


def _dot(a, b):
    """Dot products of (3, c) vectors -> (c,)."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def sym3_eigvalsh(a00, a11, a22, a01, a02, a12, det=None):
    """The numpy sym3_eigvalsh: (lam_min, lam_mid, lam_max) of 1-d entries."""
    D = np.stack([np.asarray(a, dtype=np.float64) for a in (a00, a11, a22)])
    O = np.stack([np.asarray(a, dtype=np.float64) for a in (a01, a12, a02)])
    n = D.shape[1]
    det = None if det is None else np.ascontiguousarray(det, dtype=np.float64)
    lam = np.empty((3, n))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        eigvalsh_into(D, O, det, lam, Scratch(n))
    return lam[0], lam[1], lam[2]


def eigvalsh_into(D, O, det, lam, ws) -> None:
    """sym3_eigvalsh in place, on component-first arrays of ``k`` matrices.

    D : (3, k) diagonals (a00, a11, a22); O : (3, k) off-diagonals in cyclic
    order (a01, a12, a20); det : (k,) or None; lam : (3, k) output, ascending
    rows; ws : :class:`Scratch` of >= k columns.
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
        lo, hi = deflated_pair(b00[close], b11[close], b22[close], a01[close], a02[close],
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


def deflated_pair(b00, b11, b22, a01, a02, a12, mu):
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


def psi_kappa_into(lam, psi, kappa) -> None:
    """psi = 1/sqrt(lambda) (ascending: lam is), kappa = sqrt(lam_max / lam_min), in place.

    lam : (3, k) ascending eigenvalues of G; psi : (3, k) out; kappa : (k,) out.
    """
    np.sqrt(lam[::-1], out=psi)
    np.divide(1.0, psi, out=psi)
    np.divide(lam[2], lam[0], out=kappa)
    np.sqrt(kappa, out=kappa)


def transmission_soa(N: np.ndarray, ne: np.ndarray, det: np.ndarray):
    """psi (3, c) ascending and kappa (c,) from a (3, 3, c) leg matrix (any rows n_i)."""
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
        eigvalsh_into(D, O, det_g, lam, ws)
        psi_kappa_into(lam, psi, kappa)
    return psi, kappa
