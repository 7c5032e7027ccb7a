"""The kinematics stage's compiled kernel: every JointSamples field in one pass per sample.

:func:`evaluate_into` is the fused closed forms of :mod:`orthopost.kinematics.stage`
(docs/kinematics.md §7) written per sample instead of as ~270 numpy passes over
chunks: the same expressions, in the same order of operations (so the arithmetic
gives the same bits; only ``acos``, ``asin`` and ``cos`` come from the C library
instead of numpy's loops, a last-ulp matter), with one loop over the samples and
nothing but the outputs in memory.  Compiled by :func:`orthopost._jit.kernel`
(no fastmath, numpy's division semantics, GIL released); imported lazily by the stage.
"""

from __future__ import annotations

import numpy as np

from .._jit import kernel

_TWO_THIRDS_PI = 2.0 * np.pi / 3.0

#: |r| above which the two close eigenvalues are recomputed by deflation
#: (conditioning._DEFLATE_R, repeated here as a compile-time constant)
_DEFLATE_R = 0.99


@kernel
def _nmax(a, b):
    """np.maximum of two floats: NaN if either is NaN."""
    if a != a or b != b:
        return a + b
    return a if a >= b else b


@kernel
def _nmin(a, b):
    """np.minimum of two floats: NaN if either is NaN."""
    if a != a or b != b:
        return a + b
    return a if a <= b else b


@kernel
def _deflated_pair(b00, b11, b22, a01, a02, a12, mu):
    """The deviator's two eigenvalues other than its eigenvalue ``mu``, ascending (NaN
    where no eigenvector of ``mu`` can be formed): the rows of (B - mu I) give three cross
    products parallel to the eigenvector, added with aligned signs (no cancellation, a zero
    one drops out); the pair are the eigenvalues of B on an orthonormal basis of its
    orthogonal plane (Duff et al. 2017's branch-free basis), ``m +- hypot(d, m01)``."""
    c00, c11, c22 = b00 - mu, b11 - mu, b22 - mu
    x0, x1, x2 = a01 * a12 - a02 * c11, a02 * a01 - c00 * a12, c00 * c11 - a01 * a01
    y0, y1, y2 = a01 * c22 - a02 * a12, a02 * a02 - c00 * c22, c00 * a12 - a01 * a02
    z0, z1, z2 = c11 * c22 - a12 * a12, a12 * a02 - a01 * c22, a01 * a12 - c11 * a02
    sy = np.copysign(1.0, x0 * y0 + x1 * y1 + x2 * y2)
    u0, u1, u2 = x0 + sy * y0, x1 + sy * y1, x2 + sy * y2
    sz = np.copysign(1.0, u0 * z0 + u1 * z1 + u2 * z2)
    u0, u1, u2 = u0 + sz * z0, u1 + sz * z1, u2 + sz * z2
    inv = 1.0 / np.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    v0, v1, v2 = u0 * inv, u1 * inv, u2 * inv
    sg = np.copysign(1.0, v2)
    h = -1.0 / (sg + v2)
    k = v0 * v1 * h
    e0, e1, e2 = 1.0 + sg * v0 * v0 * h, sg * k, -sg * v0
    f0, f1, f2 = k, sg + v1 * v1 * h, -v1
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


@kernel
def evaluate_into(p, tangent, curvature, has_t, has_c, rot, org, identity,
                  L2, inv_L, inv_L3, half_force_L, couple, section, euler,
                  shifts, coefs, scaled,
                  p_k, radicand, rho, ne, psi, alpha, drho_ds, d2rho_ds2, bar_force, stress,
                  buckling_margin, det, kappa, reachable, E):
    """Fill the component-first outputs for samples ``0 .. n-1``, but for three steps:
    ``alpha`` holds the clipped ``n_i . u_i`` (``np.arcsin`` of it is alpha), ``E[9]``
    the clipped cubic argument ``r`` (``np.arccos`` of it into ``E[10]``, then
    :func:`eigen_finish` gives psi and kappa).  numpy's arcsin and arccos are vectorized (~2 ns a value
    against ~20 for the C library's, and the same bits as the numpy stage had).

    Parameters
    ----------
    p, tangent, curvature : (n, 3) float64, mm / unit / 1/mm, machine frame
        (``tangent``/``curvature`` ignored, taken as 0, unless ``has_t``/``has_c``)
    rot : (3, 3), org : (3,) : ``p_K = p @ rot + org`` (``identity``: rot is I)
    L2, inv_L, inv_L3, half_force_L, couple, section, euler : float, the machine's
        scalars (stage._Constants)
    shifts : (q,) int64, coefs : (q, 3) float64, scaled : (q,) bool : the terms of
        ``n_i . u_i`` (stage._alpha_terms; a term's coefficients are applied if scaled)
    p_k ... buckling_margin : (3, n) float64 outputs; det, kappa : (n,); reachable : (n,) bool
    E : (11, n) float64 scratch: per sample the deviator of G (b00, b11, b22, a01, a12,
        a02), q = tr(G)/3, 2p, det G and r (sym3_eigvalsh's names); row 10
        is left for ``acos(r)``
    """
    n = p.shape[0]
    nan = np.nan
    for k in range(n):
        # -- the point in K
        x, y, z = _to_k(p[k, 0], p[k, 1], p[k, 2], rot, identity)
        x, y, z = x + org[0], y + org[1], z + org[2]
        p_k[0, k], p_k[1, k], p_k[2, k] = x, y, z
        # -- pose: radicands, reachability, s = sqrt(radicand), rho = x + s
        xx, yy, zz = x * x, y * y, z * z
        rad_x, rad_y, rad_z = (L2 - yy) - zz, (L2 - zz) - xx, (L2 - xx) - yy
        radicand[0, k], radicand[1, k], radicand[2, k] = rad_x, rad_y, rad_z
        ok = rad_x >= 0.0 and rad_y >= 0.0 and rad_z >= 0.0
        reachable[k] = ok
        if not ok:
            for i in range(3):
                rho[i, k] = nan
                ne[i, k] = nan
                psi[i, k] = nan
                alpha[i, k] = nan
                drho_ds[i, k] = nan
                d2rho_ds2[i, k] = nan
                bar_force[i, k] = nan
                stress[i, k] = nan
                buckling_margin[i, k] = nan
            det[k] = nan
            kappa[k] = nan
            E[9, k] = 0.0
            continue
        sx, sy, sz = np.sqrt(rad_x), np.sqrt(rad_y), np.sqrt(rad_z)
        rx, ry, rz = x + sx, y + sy, z + sz
        rho[0, k], rho[1, k], rho[2, k] = rx, ry, rz
        ne[0, k], ne[1, k], ne[2, k] = sx * inv_L, sy * inv_L, sz * inv_L
        # -- leg products: c_i, det A, |a_{i+1} x a_{i+2}|
        c0, c1, c2 = sy * sz - y * z, sz * sx - z * x, sx * sy - x * y
        dA = sx * c0 - (y * rz + z * ry) * x
        det[k] = dA * inv_L3
        rxx, ryy, rzz = rx * rx, ry * ry, rz * rz
        cr0 = np.sqrt((ryy + rzz) * xx + c0 * c0)
        cr1 = np.sqrt((rzz + rxx) * yy + c1 * c1)
        cr2 = np.sqrt((rxx + ryy) * zz + c2 * c2)
        # -- conditioning: G = J^-1 J^-T, up to the cubic's argument r
        i0, i1, i2 = 1.0 / sx, 1.0 / sy, 1.0 / sz
        d0, d1, d2 = (i0 * i0) * L2, (i1 * i1) * L2, (i2 * i2) * L2
        kx0, kx1, kx2 = sx * x, sy * y, sz * z
        a01 = ((zz - kx0) - kx1) * (i0 * i1)
        a12 = ((xx - kx1) - kx2) * (i1 * i2)
        a02 = ((yy - kx2) - kx0) * (i2 * i0)
        det_g = ((i0 * i1) * i2) * dA
        _eig_prepare(d0, d1, d2, a01, a12, a02, det_g * det_g, E, k)
        # -- bar loads: sin alpha_i = n_i . u_i, worst bar force, stress, buckling
        half_over = half_force_L / abs(dA)
        for i in range(3):
            if i == 0:
                s_i, n1, n2, cr = sx, y, z, cr0
            elif i == 1:
                s_i, n1, n2, cr = sy, z, x, cr1
            else:
                s_i, n1, n2, cr = sz, x, y, cr2
            a = 0.0
            for j in range(shifts.shape[0]):
                sh = shifts[j]
                term = s_i * inv_L if sh == 0 else (n1 if sh == 1 else n2) * (-inv_L)
                if scaled[j]:
                    term = term * coefs[j, i]
                a = term if j == 0 else a + term
            if a < -1.0:
                a = -1.0
            elif a > 1.0:
                a = 1.0
            alpha[i, k] = a  # its arcsin: numpy's, after the kernel
            force = cr * half_over + couple / np.sqrt(1.0 - a * a)
            bar_force[i, k] = force
            stress[i, k] = force / section
            buckling_margin[i, k] = euler / force
        # -- path derivatives: rho' = (a_i . t) / s_i, rho'' = (a_i . C - |rho' e_i - t|²) / s_i
        tx = ty = tz = 0.0
        if has_t:
            tx, ty, tz = _to_k(tangent[k, 0], tangent[k, 1], tangent[k, 2], rot, identity)
        g0 = ((sx * tx - y * ty) - z * tz) / sx
        g1 = ((sy * ty - z * tz) - x * tx) / sy
        g2 = ((sz * tz - x * tx) - y * ty) / sz
        drho_ds[0, k], drho_ds[1, k], drho_ds[2, k] = g0, g1, g2
        w0 = ((g0 - tx) * (g0 - tx) + ty * ty) + tz * tz
        w1 = ((g1 - ty) * (g1 - ty) + tz * tz) + tx * tx
        w2 = ((g2 - tz) * (g2 - tz) + tx * tx) + ty * ty
        cx = cy = cz = 0.0
        if has_c:
            cx, cy, cz = _to_k(curvature[k, 0], curvature[k, 1], curvature[k, 2], rot, identity)
        d2rho_ds2[0, k] = (((sx * cx - y * cy) - z * cz) - w0) / sx
        d2rho_ds2[1, k] = (((sy * cy - z * cz) - x * cx) - w1) / sy
        d2rho_ds2[2, k] = (((sz * cz - x * cx) - y * cy) - w2) / sz


@kernel
def _eig_prepare(d0, d1, d2, a01, a12, a02, det_g, E, k):
    """Column ``k`` of ``E`` for the symmetric matrix with diagonal (d0, d1, d2) and
    off-diagonals a01, a12, a02 (a20), of determinant ``det_g``: its deviator, q, 2p,
    det and the cubic's argument r, clipped (sym3_eigvalsh's closed form up to acos)."""
    q = ((d0 + d1) + d2) * (1.0 / 3.0)
    b00, b11, b22 = d0 - q, d1 - q, d2 - q
    t = ((a01 * a01 + a02 * a02) + a12 * a12) * 2.0
    pp = np.sqrt(((((b00 * b00 + b11 * b11) + b22 * b22) + t) * (1.0 / 6.0)))
    db = (b11 * b22 - a12 * a12) * b00 - (a01 * b22 - a12 * a02) * a01
    db = db + (a01 * a12 - b11 * a02) * a02
    two_p = pp * 2.0
    r = db / ((two_p * pp) * pp)
    if r < -1.0:
        r = -1.0
    elif r > 1.0:
        r = 1.0
    if not pp > 0.0:
        r = 0.0
    E[0, k], E[1, k], E[2, k] = b00, b11, b22
    E[3, k], E[4, k], E[5, k] = a01, a12, a02
    E[6, k], E[7, k], E[8, k], E[9, k] = q, two_p, det_g, r


@kernel
def transmission_prepare(N, E):
    """transmission_factors up to acos, for leg matrices N (n, 3, 3) (rows n_i):
    ``G_ij = (n_i . n_j) / ((n_i . e_i)(n_j . e_j))`` and ``det G = (det N / prod n_i . e_i)²``
    into E (11, n) as :func:`evaluate_into` leaves it."""
    for k in range(N.shape[0]):
        i0, i1, i2 = 1.0 / N[k, 0, 0], 1.0 / N[k, 1, 1], 1.0 / N[k, 2, 2]
        d0 = _dot(N, k, 0, 0) * (i0 * i0)
        d1 = _dot(N, k, 1, 1) * (i1 * i1)
        d2 = _dot(N, k, 2, 2) * (i2 * i2)
        a01 = _dot(N, k, 0, 1) * (i0 * i1)
        a12 = _dot(N, k, 1, 2) * (i1 * i2)
        a02 = _dot(N, k, 0, 2) * (i0 * i2)
        c0 = N[k, 1, 1] * N[k, 2, 2] - N[k, 1, 2] * N[k, 2, 1]
        c1 = N[k, 1, 2] * N[k, 2, 0] - N[k, 1, 0] * N[k, 2, 2]
        c2 = N[k, 1, 0] * N[k, 2, 1] - N[k, 1, 1] * N[k, 2, 0]
        det = (N[k, 0, 0] * c0 + N[k, 0, 1] * c1) + N[k, 0, 2] * c2
        det_g = ((det * i0) * i1) * i2
        _eig_prepare(d0, d1, d2, a01, a12, a02, det_g * det_g, E, k)


@kernel
def _dot(N, k, i, j):
    """n_i . n_j of sample k, summed as orthoglide._dot sums."""
    return (N[k, i, 0] * N[k, j, 0] + N[k, i, 1] * N[k, j, 1]) + N[k, i, 2] * N[k, j, 2]


@kernel
def _to_k(a0, a1, a2, rot, identity):
    """A machine-frame vector's components in K, ``a @ rot`` (itself if ``identity``)."""
    if identity:
        return a0, a1, a2
    return ((a0 * rot[0, 0] + a1 * rot[1, 0]) + a2 * rot[2, 0],
            (a0 * rot[0, 1] + a1 * rot[1, 1]) + a2 * rot[2, 1],
            (a0 * rot[0, 2] + a1 * rot[1, 2]) + a2 * rot[2, 2])


@kernel
def _eig3(b00, b11, b22, a01, a12, a02, q, two_p, det, r, acos_r, has_det):
    """The ascending eigenvalues (lam_min, lam_mid, lam_max) of one symmetric 3x3 matrix
    from :func:`_eig_prepare`'s terms and ``acos(r)``: the trigonometric solution, the
    close pair deflated where ``|r| > _DEFLATE_R``, and with ``has_det`` the smallest as
    ``det / (lam_mid lam_max)`` (conditioning.sym3_eigvalsh; scalars only)."""
    phi = acos_r * (1.0 / 3.0)
    mu_max = two_p * np.cos(phi)
    mu_mid = two_p * np.cos(phi - _TWO_THIRDS_PI)
    mu_min = 0.0
    if not has_det:
        mu_min = two_p * np.cos(phi + _TWO_THIRDS_PI)
    if abs(r) > _DEFLATE_R:
        top = r > 0.0
        iso = mu_max if top else (mu_min if not has_det
                                  else two_p * np.cos(phi + _TWO_THIRDS_PI))
        lo, hi = _deflated_pair(b00, b11, b22, a01, a02, a12, iso)
        if np.isfinite(lo) and np.isfinite(hi):  # else no eigenvector: keep trig values
            if top:  # sort: the isolated value may be overtaken by the pair by rounding
                mu_max, mu_mid = _nmax(iso, hi), _nmin(iso, hi)
                if not has_det:
                    mu_min = lo
            else:
                mu_max, mu_mid = hi, _nmax(iso, lo)
                if not has_det:
                    mu_min = _nmin(iso, lo)
    lam2 = mu_max + q
    lam1 = mu_mid + q
    if not has_det:
        return mu_min + q, lam1, lam2
    lam0 = det / (lam2 * lam1)
    return _nmin(lam0, lam1), _nmax(lam0, lam1), lam2


@kernel
def eigvalsh_prepare(D, O, det, has_det, E):
    """:func:`_eig_prepare` for ``k`` matrices: D (3, k) diagonals, O (3, k) off-diagonals
    (a01, a12, a20), det (k,) read if ``has_det``; into E (11, k)."""
    for k in range(D.shape[1]):
        _eig_prepare(D[0, k], D[1, k], D[2, k], O[0, k], O[1, k], O[2, k],
                     det[k] if has_det else 0.0, E, k)


@kernel
def eigvalsh_finish(E, has_det, lam):
    """lam (3, k) ascending from :func:`eigvalsh_prepare`'s ``E``, its row 10 filled with
    ``acos(r)``."""
    for k in range(E.shape[1]):
        lam[0, k], lam[1, k], lam[2, k] = _eig3(
            E[0, k], E[1, k], E[2, k], E[3, k], E[4, k], E[5, k], E[6, k], E[7, k], E[8, k],
            E[9, k], E[10, k], has_det)


@kernel
def eigen_finish(E, reachable, psi, kappa):
    """psi (3, n) and kappa (n,) from :func:`evaluate_into`'s (or
    :func:`transmission_prepare`'s) ``E`` (11, n), its row 10 filled with ``acos(r)``:
    the eigenvalues of G with its det, ``psi = 1 / sqrt(lambda)`` descending,
    ``kappa = sqrt(lam_max / lam_min)``."""
    for k in range(E.shape[1]):
        if not reachable[k]:
            continue
        lam0, lam1, lam2 = _eig3(E[0, k], E[1, k], E[2, k], E[3, k], E[4, k], E[5, k],
                                 E[6, k], E[7, k], E[8, k], E[9, k], E[10, k], True)
        psi[0, k] = 1.0 / np.sqrt(lam2)
        psi[1, k] = 1.0 / np.sqrt(lam1)
        psi[2, k] = 1.0 / np.sqrt(lam0)
        kappa[k] = np.sqrt(lam2 / lam0)


# -- workspace fields (orthopost.geometry.workspace) -------------------------------------
@kernel
def field_prepare(P, L, lo, hi, F, ok, E):
    """The reach part of ``geometry.workspace.constraint_margins`` and transmission_factors
    up to acos, per point, with the operations of :func:`orthopost.kinematics.inverse`,
    :func:`~orthopost.kinematics.leg_directions` and :func:`transmission_prepare`.

    P : (n, 3) float64, mm, points in K; L mm; lo, hi (3,) mm, the strokes' ends.
    F : (6, n) float64 out: ``L - sqrt(max(L² - radicand_i, 0))`` (rows 0-2) and
    ``min(rho_i - lo_i, hi_i - rho_i)`` (rows 3-5, NaN where not ``ok``); ok : (n,) bool
    out, every radicand >= 0; E : (11, n) as :func:`evaluate_into` leaves it (``E[9] = 0``
    where not ``ok``)."""
    L2 = L * L
    inv_L = 1.0 / L
    neg = -inv_L
    nan = np.nan
    for k in range(P.shape[0]):
        x, y, z = P[k, 0], P[k, 1], P[k, 2]
        xx, yy, zz = x * x, y * y, z * z
        rx, ry, rz = (L2 - yy) - zz, (L2 - zz) - xx, (L2 - xx) - yy
        F[0, k] = L - np.sqrt(_nmax(L2 - rx, 0.0))
        F[1, k] = L - np.sqrt(_nmax(L2 - ry, 0.0))
        F[2, k] = L - np.sqrt(_nmax(L2 - rz, 0.0))
        good = rx >= 0.0 and ry >= 0.0 and rz >= 0.0
        ok[k] = good
        if not good:
            F[3, k] = nan
            F[4, k] = nan
            F[5, k] = nan
            E[9, k] = 0.0
            continue
        hx, hy, hz = x + np.sqrt(rx), y + np.sqrt(ry), z + np.sqrt(rz)
        F[3, k] = _nmin(hx - lo[0], hi[0] - hx)
        F[4, k] = _nmin(hy - lo[1], hi[1] - hy)
        F[5, k] = _nmin(hz - lo[2], hi[2] - hz)
        # leg_directions: N_ii = (rho_i - p_i) / L, N_ij = -p_j / L
        n00, n01, n02 = (hx - x) * inv_L, y * neg, z * neg
        n10, n11, n12 = x * neg, (hy - y) * inv_L, z * neg
        n20, n21, n22 = x * neg, y * neg, (hz - z) * inv_L
        # transmission_prepare
        i0, i1, i2 = 1.0 / n00, 1.0 / n11, 1.0 / n22
        d0 = ((n00 * n00 + n01 * n01) + n02 * n02) * (i0 * i0)
        d1 = ((n10 * n10 + n11 * n11) + n12 * n12) * (i1 * i1)
        d2 = ((n20 * n20 + n21 * n21) + n22 * n22) * (i2 * i2)
        a01 = ((n00 * n10 + n01 * n11) + n02 * n12) * (i0 * i1)
        a12 = ((n10 * n20 + n11 * n21) + n12 * n22) * (i1 * i2)
        a02 = ((n00 * n20 + n01 * n21) + n02 * n22) * (i0 * i2)
        c0 = n11 * n22 - n12 * n21
        c1 = n12 * n20 - n10 * n22
        c2 = n10 * n21 - n11 * n20
        det = (n00 * c0 + n01 * c1) + n02 * c2
        det_g = ((det * i0) * i1) * i2
        _eig_prepare(d0, d1, d2, a01, a12, a02, det_g * det_g, E, k)


@kernel
def field_finish(E, ok, lo_psi, hi_psi, kappa_max, keep, psi, kappa, R):
    """After :func:`field_prepare` and ``acos(E[9])`` into ``E[10]``: the transmission
    factors as :func:`eigen_finish` makes them and the conditioning ratios
    ``R = (psi_1 / lo_psi, hi_psi / psi_3, kappa_max / kappa)`` (3, n) (NaN where not
    ``ok``), whose logarithms are the conditioning margins; with ``keep`` also psi (3, n)
    and kappa (n,) (NaN where not ``ok``)."""
    nan = np.nan
    for k in range(E.shape[1]):
        if not ok[k]:
            R[0, k] = nan
            R[1, k] = nan
            R[2, k] = nan
            if keep:
                psi[0, k] = nan
                psi[1, k] = nan
                psi[2, k] = nan
                kappa[k] = nan
            continue
        lam0, lam1, lam2 = _eig3(E[0, k], E[1, k], E[2, k], E[3, k], E[4, k], E[5, k],
                                 E[6, k], E[7, k], E[8, k], E[9, k], E[10, k], True)
        p0 = 1.0 / np.sqrt(lam2)
        p2 = 1.0 / np.sqrt(lam0)
        ka = np.sqrt(lam2 / lam0)
        R[0, k] = p0 / lo_psi
        R[1, k] = hi_psi / p2
        R[2, k] = kappa_max / ka
        if keep:
            psi[0, k] = p0
            psi[1, k] = 1.0 / np.sqrt(lam1)
            psi[2, k] = p2
            kappa[k] = ka
