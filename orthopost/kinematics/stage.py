"""The kinematics stage: :func:`evaluate` maps PathSamples to JointSamples.

The work is one compiled pass per sample (``_stage_kernels.evaluate_into``, numba,
imported on the first call) over blocks of :data:`CHUNK` samples, writing every
result straight into the output storage: nothing but the outputs (35 float64
numbers per sample) and one block of scratch is ever in memory.  The output
arrays are ``(n, 3)`` views (transposes) of component-contiguous ``(3, n)``
storage: ``joints.rho[:, i]`` is contiguous.

The kernel uses the Orthoglide's leg structure instead of generic 3×3
algebra (docs/kinematics.md §7).  With ``s_i = sqrt(radicand_i) = rho_i - p_i``
the unscaled leg vectors are ``a_i = L n_i = s_i e_i - (p - p_i e_i)``, i.e.
``a_x = (s_x, -y, -z)`` and cyclically, so every product of legs is a short
expression in ``p``, ``s`` and ``rho``:

- ``a_{i+1} x a_{i+2}`` has component ``c_i = s_{i+1} s_{i+2} - x_{i+1} x_{i+2}``
  along e_i and ``x_i rho_{i+2}``, ``x_i rho_{i+1}`` along the two others, so
  ``det A = L³ det N = s_x c_x - x (y rho_z + z rho_y)`` and
  ``|a_{i+1} x a_{i+2}|² = c_i² + x_i² (rho_{i+1}² + rho_{i+2}²)``;
- ``G = J⁻¹ J⁻ᵀ``: ``G_ii = L² / s_i²``,
  ``G_{i,i+1} = (x_{i+2}² - s_i x_i - s_{i+1} x_{i+1}) / (s_i s_{i+1})``,
  ``det G = (det A / (s_x s_y s_z))²``; its eigenvalues by the closed form of
  :func:`orthopost.kinematics.sym3_eigvalsh` (with ``det``), psi = 1/sqrt of them;
- ``bar_force_i = (tool_force / 2) L |a_{i+1} x a_{i+2}| / |det A| + |C| / (d cos alpha_i)``
  with ``cos alpha_i = sqrt(1 - (n_i . u_i)²)`` (docs/kinematics.md §6);
- ``rho'_i = (a_i . t) / s_i`` and
  ``rho''_i = (a_i . C - (rho'_i - t_i)² - t_{i+1}² - t_{i+2}²) / s_i`` with
  ``a_i . v = s_i v_i - x_{i+1} v_{i+1} - x_{i+2} v_{i+2}`` (docs/kinematics.md §4).

The operations are those of the numpy implementation this kernel replaced, in
the same order, and its ``arcsin`` (alpha) and ``arccos`` (the eigenvalues' cubic)
are numpy's vectorized ones applied between the kernel's two parts, so the results
are the same bits (tests/kinematics check them against numpy's det, SVD and inv).
"""

from __future__ import annotations

import numpy as np

from .._buffers import Recycler
from .joints import JointSamples
from .orthoglide import _vectors, scratch
from .statics import euler_buckling_load

__all__ = ["evaluate", "evaluate_points", "CHUNK"]


#: Samples per call of the stage's kernels: the (11, CHUNK) scratch between the
#: kernel's two parts (1.4 MB) stays near the L2 cache, and the calls' fixed cost
#: (~10 us for four) stays below 1 ns a sample.
CHUNK = 16384

#: the (n, 3) fields that are NaN where unreachable, with det and kappa (the kernel sets them)
_VEC_FIELDS = ("rho", "ne", "psi", "alpha", "drho_ds", "d2rho_ds2", "bar_force", "stress",
               "buckling_margin")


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
        Samples per kernel call (speed only; the result does not depend on it).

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
    """Machine frame -> K: ``p_K = p @ rot + org`` (``identity``: the axis-aligned default
    frame, where the kernel adds ``org`` and multiplies nothing)."""

    def __init__(self, rotation, origin):
        self.rot = np.ascontiguousarray(rotation, dtype=np.float64)
        self.org = np.ascontiguousarray(origin, dtype=np.float64)
        self.identity = bool(np.array_equal(self.rot, np.eye(3)))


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
    (``x_{i+1}``, ``x_{i+2}``).  Shifts whose three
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


#: the stage's output storage, reused once a window's JointSamples are gone (orthopost._buffers)
_OUTPUTS = Recycler()


def _storage(n: int) -> dict:
    """The output arrays of ``n`` samples: (3, n) float64 per vector field, (n,) det and
    kappa, (n,) bool reachable, all views of one buffer of :data:`_OUTPUTS`."""
    vec = ("p_k", "radicand", *_VEC_FIELDS)
    k = 3 * n
    buf = _OUTPUTS.take(8 * (k * len(vec) + 2 * n) + n)
    store = {name: buf[i * k:(i + 1) * k].reshape(3, n) for i, name in enumerate(vec)}
    at = k * len(vec)
    store["det"] = buf[at:at + n]
    store["kappa"] = buf[at + n:at + 2 * n]
    store["reachable"] = buf[at + 2 * n:].view(np.bool_)[:n]
    return store


def _evaluate(p, tangent, curvature, machine, rotation, origin, chunk) -> JointSamples:
    from ._stage_kernels import eigen_finish, evaluate_into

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
    c = _Constants(machine)
    shifts = np.array([sh for sh, _ in c.alpha_terms], dtype=np.int64)
    coefs = np.array([np.ones(3) if co is None else co[:, 0] for _, co in c.alpha_terms],
                     dtype=np.float64).reshape(-1, 3)
    scaled = np.array([co is not None for _, co in c.alpha_terms], dtype=np.bool_)
    dummy = np.zeros((1, 3))

    store = _storage(n)
    names = ("p_k", "radicand", "rho", "ne", "psi", "alpha", "drho_ds", "d2rho_ds2",
             "bar_force", "stress", "buckling_margin", "det", "kappa", "reachable")
    E = scratch(11, min(chunk, max(n, 1)))  # the thread's, reused call after call
    with np.errstate(invalid="ignore"):
        for lo in range(0, n, chunk):
            hi = min(lo + chunk, n)
            out = {k: store[k][..., lo:hi] for k in names}
            e = E[:, :hi - lo]
            evaluate_into(p[lo:hi], dummy if tangent is None else tangent[lo:hi],
                          dummy if curvature is None else curvature[lo:hi],
                          tangent is not None, curvature is not None,
                          frame.rot, frame.org, frame.identity,
                          c.L2, c.inv_L, c.inv_L3, c.half_force_L, c.couple, c.section, c.euler,
                          shifts, coefs, scaled, *(out[k] for k in names), e)
            # the kernel left sin(alpha) and the cubic's argument r: numpy's vectorized
            # arcsin and arccos, then the eigenvalues, psi and kappa
            np.arcsin(out["alpha"], out=out["alpha"])
            np.arccos(e[9], out=e[10])
            eigen_finish(e, out["reachable"], out["psi"], out["kappa"])

    arrays = {name: (a.T if a.ndim == 2 else a) for name, a in store.items()}
    for a in arrays.values():
        a.setflags(write=False)  # a stage's output is shared by every later stage
    return JointSamples(**arrays)
