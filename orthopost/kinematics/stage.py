"""The kinematics stage: :func:`evaluate` maps PathSamples to JointSamples.

Work is done in chunks of :data:`CHUNK` samples on component-first arrays
(every component a contiguous ``(c,)`` array), so the temporaries of one chunk
stay in cache and memory grows only with the outputs (35 float64 numbers per
sample).  The output arrays are ``(n, 3)`` views (transposes) of
component-contiguous ``(3, n)`` storage: ``joints.rho[:, i]`` is contiguous.
"""

from __future__ import annotations

import numpy as np

from .conditioning import _transmission_soa
from .joints import JointSamples
from .orthoglide import (CHUNK, _det_soa, _diag_soa, _inverse_soa, _joint_acceleration_soa,
                         _joint_velocity_soa, _legs_soa, _vectors)
from .statics import _alpha_soa, _bar_loads_soa

__all__ = ["evaluate", "evaluate_points", "CHUNK"]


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
    L = machine.L
    U = machine.revolute_axes
    rot = np.asarray(rotation, dtype=np.float64)
    org = np.asarray(origin, dtype=np.float64)[:, None]
    # the default frame is axis-aligned: skip the (c, 3) @ (3, 3) products,
    # which cost more than the rest of the stage's input handling together
    identity = bool(np.array_equal(rot, np.eye(3)))

    def to_k(a):  # (c, 3) machine-frame vectors -> contiguous (3, c) in K
        return np.ascontiguousarray(a.T) if identity else np.ascontiguousarray((a @ rot).T)

    store = {name: np.empty((3, n)) for name in ("p_k", "radicand", *_VEC_FIELDS)}
    det_all = np.empty(n)
    kappa_all = np.empty(n)
    reach_all = np.empty(n, dtype=bool)

    for lo in range(0, n, chunk):
        hi = min(lo + chunk, n)
        sl = slice(lo, hi)
        P = to_k(p[sl])
        P += org
        store["p_k"][:, sl] = P
        rho, rad, s = _inverse_soa(P, L)
        store["radicand"][:, sl] = rad
        ok = (rad >= 0).all(axis=0)
        reach_all[sl] = ok

        N = _legs_soa(P, s, L)
        ne = _diag_soa(N)
        det = _det_soa(N)
        psi, kappa = _transmission_soa(N, ne, det)
        alpha = _alpha_soa(N, U)
        T = np.zeros_like(P) if tangent is None else to_k(tangent[sl])
        C = np.zeros_like(P) if curvature is None else to_k(curvature[sl])
        d1 = _joint_velocity_soa(N, T, ne)
        d2 = _joint_acceleration_soa(N, T, C, d1, ne, L)
        force, stress, margin = _bar_loads_soa(N, det, alpha, machine)

        values = {"rho": rho, "ne": ne, "psi": psi, "alpha": alpha, "drho_ds": d1,
                  "d2rho_ds2": d2, "bar_force": force, "stress": stress,
                  "buckling_margin": margin}
        bad = ~ok
        any_bad = bool(bad.any())
        for name, v in values.items():
            if any_bad:
                v[:, bad] = np.nan
            store[name][:, sl] = v
        if any_bad:
            det[bad] = np.nan
            kappa[bad] = np.nan
        det_all[sl] = det
        kappa_all[sl] = kappa

    arrays = {"reachable": reach_all, "det": det_all, "kappa": kappa_all,
              **{name: a.T for name, a in store.items()}}
    for a in arrays.values():
        a.setflags(write=False)  # a stage's output is shared by every later stage
    return JointSamples(**arrays)
