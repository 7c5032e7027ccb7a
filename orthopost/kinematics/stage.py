"""The kinematics stage: :func:`evaluate` maps PathSamples to JointSamples.

Work is done in chunks of :data:`CHUNK` samples by a fused kernel that writes
every intermediate into preallocated buffers (:class:`~.orthoglide.Scratch`)
and every result straight into the output storage, so a chunk's working set
stays in the L2 cache and memory grows only with the outputs (35 float64
numbers per sample).  The output arrays are ``(n, 3)`` views (transposes) of
component-contiguous ``(3, n)`` storage: ``joints.rho[:, i]`` is contiguous.

The kernel uses the Orthoglide's leg structure instead of generic 3×3
algebra (docs/kinematics.md §7).  With ``s_i = sqrt(radicand_i) = rho_i - p_i``
the unscaled leg vectors are ``a_i = L n_i = s_i e_i - (p - p_i e_i)``, i.e.
``a_x = (s_x, -y, -z)`` and cyclically, so every product of legs is a short
expression in ``p``, ``s`` and ``rho``.  Per-leg quantities are computed for
the three legs at once on ``(3, c)`` blocks; their cyclic neighbours
(``i + 1``, ``i + 2`` mod 3) are the row slices ``[1:4]`` and ``[2:5]`` of
``(5, c)`` buffers holding the rows ``x, y, z, x, y``.
"""

from __future__ import annotations

import numpy as np

from .conditioning import _eigvalsh_into, _psi_kappa_into
from .joints import JointSamples
from .orthoglide import Scratch, _vectors
from .statics import euler_buckling_load

__all__ = ["evaluate", "evaluate_points", "CHUNK"]


#: Samples per chunk of the stage's kernel: its ~85 buffer rows of CHUNK
#: float64 (2.8 MB) stay near the L2 cache; measured best among 4 k-32 k
#: (bench/bench_kinematics.py, docs/kinematics.md §7).
CHUNK = 4096

_VEC_FIELDS = ("rho", "ne", "psi", "alpha", "drho_ds", "d2rho_ds2", "bar_force", "stress",
               "buckling_margin")
_NAN_FIELDS = _VEC_FIELDS  # set to NaN where unreachable (with det and kappa)


def evaluate(samples, machine, *, chunk: int = CHUNK) -> JointSamples:
    """Joint-space quantities at every path sample.

    Parameters
    ----------
    samples : orthopost.densify.PathSamples
        ``p`` (n, 3) mm, ``tangent`` (n, 3) unit and ``curvature`` (n, 3) 1/mm,
        all in machine coordinates.
    machine : orthopost.machine.Machine
        Positions map into K by ``p_K = p @ rotation + origin``
        (:meth:`~orthopost.machine.Machine.machine_to_kinematic`); tangent and
        curvature by ``v_K = v @ rotation``.
    chunk : int
        Samples per internal chunk (memory/speed trade-off only).

    Returns
    -------
    JointSamples
        Every field filled, read-only; on rows where ``reachable`` is False
        every float field except ``p_k`` and ``radicand`` is NaN.
    """
    return _evaluate(samples.p, samples.tangent, samples.curvature, machine,
                     machine.rotation, machine.origin, chunk)


def evaluate_points(p_k, machine, tangent=None, curvature=None, *, chunk: int = CHUNK
                    ) -> JointSamples:
    """:func:`evaluate` on bare points already in the kinematic frame K.

    For workspace maps and grids.  ``tangent`` and ``curvature`` ((n, 3), in
    K) default to zero, which makes ``drho_ds`` and ``d2rho_ds2`` zero.
    """
    return _evaluate(p_k, tangent, curvature, machine, np.eye(3), np.zeros(3), chunk)


class _Frame:
    """Machine frame -> K for (k, 3) sample-first rows, written as (3, k) blocks."""

    def __init__(self, rotation, origin):
        self.rot = np.asarray(rotation, dtype=np.float64)
        self.org = np.asarray(origin, dtype=np.float64)[:, None]
        # the default frame is axis-aligned: no (3, 3) product at all
        self.identity = bool(np.array_equal(self.rot, np.eye(3)))
        self.rot_t = np.ascontiguousarray(self.rot.T)

    def points(self, src: np.ndarray, out: np.ndarray) -> None:
        if self.identity:
            np.add(src.T, self.org, out=out)
        else:
            np.matmul(self.rot_t, src.T, out=out)
            np.add(out, self.org, out=out)

    def vectors(self, src, out: np.ndarray) -> None:
        if src is None:
            out[...] = 0.0
        elif self.identity:
            np.copyto(out, src.T)
        else:
            np.matmul(self.rot_t, src.T, out=out)


class _Constants:
    """Per-machine scalars of the kernel."""

    def __init__(self, machine):
        L = float(machine.L)
        bars = machine.bars
        self.L = L
        self.L2 = L * L
        self.inv_L = 1.0 / L
        self.inv_L3 = 1.0 / L**3
        # max|F_i| / 2 = (tool_force / 2) L |a_{i+1} x a_{i+2}| / |det A|
        self.half_force_L = 0.5 * float(bars.tool_force) * L
        self.couple = abs(float(bars.design_torque)) / float(machine.geometry.parallelogram_spacing)
        self.section = float(bars.section_area)
        self.euler = float(euler_buckling_load(bars.youngs_modulus, bars.second_moment, L))
        self.alpha_terms = _alpha_terms(np.asarray(machine.revolute_axes, dtype=np.float64))


def _alpha_terms(U: np.ndarray):
    """How n_i . u_i is assembled: [(shift, coefficients (3, 1) or None)].

    ``n_i . u_i = sum_j N_ij U_ij``; grouped by the cyclic shift ``j - i``:
    shift 0 takes ``N_ii = s_i / L``, shifts 1 and 2 take ``N_ij = -x_j / L``
    (rows ``[1:4]``, ``[2:5]`` of the cyclic buffers).  Shifts whose three
    coefficients are 0 are left out and coefficients of 1 are not multiplied
    (the default cyclic axes need one product in all).
    """
    if U.shape != (3, 3):
        raise ValueError(f"revolute_axes must be (3, 3), got shape {U.shape}")
    terms = []
    for shift in range(3):
        coef = np.array([U[i, (i + shift) % 3] for i in range(3)])
        if np.all(coef == 0):
            continue
        terms.append((shift, None if np.all(coef == 1) else coef[:, None]))
    return terms


def _evaluate(p, tangent, curvature, machine, rotation, origin, chunk) -> JointSamples:
    p = _vectors(p, "p")
    n = len(p)
    tangent = None if tangent is None else _vectors(tangent, "tangent")
    curvature = None if curvature is None else _vectors(curvature, "curvature")
    for name, a in (("tangent", tangent), ("curvature", curvature)):
        if a is not None and len(a) != n:
            raise ValueError(f"{name} must be ({n}, 3) like p, got shape {a.shape}")
    if int(chunk) < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    chunk = int(chunk)
    frame = _Frame(rotation, origin)
    const = _Constants(machine)

    store = {name: np.empty((3, n)) for name in ("p_k", "radicand", *_VEC_FIELDS)}
    store["det"] = np.empty(n)
    store["kappa"] = np.empty(n)
    store["reachable"] = np.empty(n, dtype=bool)
    ws = Scratch(min(chunk, max(n, 1)))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for lo in range(0, n, chunk):
            hi = min(lo + chunk, n)
            out = {name: a[..., lo:hi] for name, a in store.items()}
            _chunk(p[lo:hi], None if tangent is None else tangent[lo:hi],
                   None if curvature is None else curvature[lo:hi], out, frame, const, ws)

    arrays = {name: (a.T if a.ndim == 2 else a) for name, a in store.items()}
    for a in arrays.values():
        a.setflags(write=False)  # a stage's output is shared by every later stage
    return JointSamples(**arrays)


def _chunk(p, tangent, curvature, out, frame, c, ws) -> None:
    """Every JointSamples field of one chunk of k samples, written into ``out``'s views."""
    k = len(p)
    X = ws.m("X", 5, k)  # p in K: rows x, y, z, x, y
    frame.points(p, X[:3])
    X[3:] = X[:2]
    out["p_k"][...] = X[:3]
    S, R = _pose(X, out, c, ws)
    dA = _leg_products(X, S, R, out, c, ws)
    _conditioning(X, S, dA, out, c, ws)
    _bar_loads(X, S, dA, out, c, ws)
    _path_derivatives(X, S, tangent, curvature, out, frame, ws)

    ok = out["reachable"]
    if not ok.all():
        bad = np.flatnonzero(~ok)
        for name in _NAN_FIELDS:
            out[name][:, bad] = np.nan
        out["det"][bad] = np.nan
        out["kappa"][bad] = np.nan


def _pose(X, out, c, ws):
    """Radicands, reachability, rho and n_i.e_i; returns the cyclic buffers S = s, R = rho.

    ``radicand_i = (L² - x_{i+1}²) - x_{i+2}²``, ``s_i = sqrt(radicand_i)`` (NaN
    where negative), ``rho_i = x_i + s_i``, ``n_i . e_i = s_i / L``.
    """
    k = X.shape[1]
    SQ = ws.m("SQ", 5, k)
    np.multiply(X, X, out=SQ)
    rad = out["radicand"]
    np.subtract(c.L2, SQ[1:4], out=rad)
    np.subtract(rad, SQ[2:5], out=rad)
    t = ws.v("t", k)
    np.minimum(rad[0], rad[1], out=t)  # NaN propagates: not reachable
    np.minimum(t, rad[2], out=t)
    np.greater_equal(t, 0.0, out=out["reachable"])
    S = ws.m("S", 5, k)
    np.sqrt(rad, out=S[:3])
    S[3:] = S[:2]
    R = ws.m("R", 5, k)
    np.add(X, S, out=R)
    out["rho"][...] = R[:3]
    np.multiply(S[:3], c.inv_L, out=out["ne"])
    return S, R


def _leg_products(X, S, R, out, c, ws):
    """det N and the norms of the leg pairs' cross products; returns det A = L³ det N (k,).

    ``a_{i+1} x a_{i+2}`` has component ``c_i = s_{i+1} s_{i+2} - x_{i+1} x_{i+2}``
    along e_i and ``x_i rho_{i+2}``, ``x_i rho_{i+1}`` along the two others
    (e.g. ``a_y x a_z = (s_y s_z - y z, x rho_z, x rho_y)``), so
    ``det A = s_x c_x - x (y rho_z + z rho_y)`` and
    ``|a_{i+1} x a_{i+2}|² = c_i² + x_i² (rho_{i+1}² + rho_{i+2}²)``.  The norms
    are left in the buffer ``"cross"`` for :func:`_bar_loads`.
    """
    k = X.shape[1]
    C, T3 = ws.m("C", 3, k), ws.m("T3", 3, k)
    np.multiply(S[1:4], S[2:5], out=C)
    np.multiply(X[1:4], X[2:5], out=T3)
    np.subtract(C, T3, out=C)
    dA, t = ws.v("dA", k), ws.v("t", k)
    np.multiply(X[1], R[2], out=dA)
    np.multiply(X[2], R[1], out=t)
    np.add(dA, t, out=dA)
    np.multiply(dA, X[0], out=dA)
    np.multiply(S[0], C[0], out=t)
    np.subtract(t, dA, out=dA)
    np.multiply(dA, c.inv_L3, out=out["det"])
    RR, cross = ws.m("RR", 5, k), ws.m("cross", 3, k)
    np.multiply(R[1:5], R[1:5], out=RR[1:5])
    np.add(RR[1:4], RR[2:5], out=cross)
    np.multiply(cross, ws.m("SQ", 5, k)[:3], out=cross)  # x_i², from _pose
    np.multiply(C, C, out=T3)
    np.add(cross, T3, out=cross)
    np.sqrt(cross, out=cross)
    return dA


def _conditioning(X, S, dA, out, c, ws) -> None:
    """psi and kappa from G = J⁻¹ J⁻ᵀ written on the leg structure (closed-form eigenvalues).

    ``G_ij = (a_i . a_j) / (s_i s_j)``: ``G_ii = L² / s_i²`` and
    ``G_{i,i+1} = (x_{i+2}² - s_i x_i - s_{i+1} x_{i+1}) / (s_i s_{i+1})``;
    ``det G = (det A / (s_x s_y s_z))²``.
    """
    k = X.shape[1]
    SQ = ws.m("SQ", 5, k)  # x_i², from _pose
    INV, KX = ws.m("INV", 4, k), ws.m("KX", 4, k)
    D, O, T3 = ws.m("D", 3, k), ws.m("O", 3, k), ws.m("T3", 3, k)
    np.divide(1.0, S[:4], out=INV)
    np.multiply(INV[:3], INV[:3], out=D)
    np.multiply(D, c.L2, out=D)
    np.multiply(S[:4], X[:4], out=KX)
    np.subtract(SQ[2:5], KX[0:3], out=O)  # rows G_xy, G_yz, G_zx
    np.subtract(O, KX[1:4], out=O)
    np.multiply(INV[0:3], INV[1:4], out=T3)
    np.multiply(O, T3, out=O)
    det_g = ws.v("det_g", k)
    np.multiply(INV[0], INV[1], out=det_g)
    np.multiply(det_g, INV[2], out=det_g)
    np.multiply(det_g, dA, out=det_g)
    np.multiply(det_g, det_g, out=det_g)
    lam = ws.m("lam", 3, k)
    _eigvalsh_into(D, O, det_g, lam, ws)
    _psi_kappa_into(lam, out["psi"], out["kappa"])


def _bar_loads(X, S, dA, out, c, ws) -> None:
    """alpha_i = asin(n_i . u_i) and the worst bar force, stress and buckling margin.

    ``bar_force_i = (tool_force / 2) L |a_{i+1} x a_{i+2}| / |det A| + |C| / (d cos alpha_i)``
    with ``cos alpha_i = sqrt(1 - (n_i . u_i)²)`` (docs/kinematics.md §6).
    """
    k = X.shape[1]
    A, T3 = ws.m("A", 3, k), ws.m("T3", 3, k)
    if not c.alpha_terms:
        A[...] = 0.0
    for i, (shift, coef) in enumerate(c.alpha_terms):
        dst = A if i == 0 else T3
        if shift == 0:
            np.multiply(S[:3], c.inv_L, out=dst)
        else:
            np.multiply(X[shift:shift + 3], -c.inv_L, out=dst)
        if coef is not None:
            np.multiply(dst, coef, out=dst)
        if i:
            np.add(A, T3, out=A)
    np.clip(A, -1.0, 1.0, out=A)
    np.arcsin(A, out=out["alpha"])
    np.multiply(A, A, out=T3)
    np.subtract(1.0, T3, out=T3)
    np.sqrt(T3, out=T3)
    np.divide(c.couple, T3, out=T3)  # |F_b|
    t = ws.v("t", k)
    np.abs(dA, out=t)
    np.divide(c.half_force_L, t, out=t)
    force = out["bar_force"]
    np.multiply(ws.m("cross", 3, k), t, out=force)
    np.add(force, T3, out=force)
    np.divide(force, c.section, out=out["stress"])
    np.divide(c.euler, force, out=out["buckling_margin"])


def _path_derivatives(X, S, tangent, curvature, out, frame, ws) -> None:
    """rho'(s) and rho''(s) (docs/kinematics.md §4) on the unscaled legs.

    ``rho'_i = (a_i . t) / s_i`` and
    ``rho''_i = (a_i . C - (rho'_i - t_i)² - t_{i+1}² - t_{i+2}²) / s_i``,
    with ``a_i . v = s_i v_i - x_{i+1} v_{i+1} - x_{i+2} v_{i+2}``.
    """
    k = X.shape[1]
    V, XV = ws.m("V", 5, k), ws.m("XV", 5, k)
    d1 = out["drho_ds"]
    _legs_dot(X, S, frame, tangent, V, XV, d1)  # a_i . t
    np.divide(d1, S[:3], out=d1)
    W = ws.m("T3", 3, k)  # |rho'_i e_i - t|²
    np.subtract(d1, V[:3], out=W)
    np.multiply(W, W, out=W)
    np.multiply(V[1:5], V[1:5], out=XV[1:5])
    np.add(W, XV[1:4], out=W)
    np.add(W, XV[2:5], out=W)
    d2 = out["d2rho_ds2"]
    _legs_dot(X, S, frame, curvature, V, XV, d2)  # a_i . C
    np.subtract(d2, W, out=d2)
    np.divide(d2, S[:3], out=d2)


def _legs_dot(X, S, frame, vectors, V, XV, dst) -> None:
    """``a_i . v = s_i v_i - x_{i+1} v_{i+1} - x_{i+2} v_{i+2}`` (3, k) into ``dst``, with ``v``
    the kinematic-frame components of ``vectors``, left (cyclically extended) in ``V`` (5, k)."""
    frame.vectors(vectors, V[:3])
    V[3:] = V[:2]
    np.multiply(X[1:5], V[1:5], out=XV[1:5])
    np.multiply(S[:3], V[:3], out=dst)
    np.subtract(dst, XV[1:4], out=dst)
    np.subtract(dst, XV[2:5], out=dst)
