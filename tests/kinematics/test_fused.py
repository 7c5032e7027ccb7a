"""The stage's fused kernel (closed forms on the leg structure) against numpy oracles.

evaluate() no longer builds the leg matrix N: det N, G = J⁻¹J⁻ᵀ, the leg
pairs' cross products and the path derivatives are short expressions in
p, s = sqrt(radicand) and rho (orthopost/kinematics/stage.py).  Here every
output is recomputed from N built by the oracle (tests/kinematics/_oracles.py)
with numpy's det, SVD, inv and einsum, including close to the serial and
parallel singularities and where two transmission factors coincide.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from orthopost.kinematics import evaluate, evaluate_points, sym3_eigvalsh
from orthopost.machine import default_machine, load_machine

from ._oracles import L, jacobian, legs

M = default_machine()
EPS = np.finfo(float).eps
RNG = np.random.default_rng(7)


def tilted_axes(a):
    """Revolute axes u_i in the plane normal to e_i, tilted by a from the cyclic choice."""
    c, s = math.cos(a), math.sin(a)
    return [[0.0, c, s], [s, 0.0, c], [c, s, 0.0]]


TILTED, _d = load_machine(text="[geometry]\nrevolute_axes = "
                          + str(tilted_axes(0.3)).replace("(", "[").replace(")", "]") + "\n")


def sample_points():
    """(n, 3) points in K: the cube, the isotropic point, the diagonal (two equal psi),
    close to the serial singularity (radicand -> 0) and to the parallel one (det N -> 0)."""
    lo, hi = M.prescribed_box
    cube = RNG.uniform(lo, hi, size=(3000, 3))
    iso = RNG.normal(size=(300, 3)) * 10.0 ** RNG.uniform(-12, -3, size=(300, 1))
    t = RNG.uniform(-130, 75, 500)
    diag = t[:, None] + RNG.normal(size=(500, 3)) * 10.0 ** RNG.uniform(-10, -2, size=(500, 1))
    # serial: leg x's radicand L² - y² - z² = L² eps, eps from 1e-2 down to 1e-10
    eps = 10.0 ** RNG.uniform(-10, -2, 500)
    phi = RNG.uniform(0, 2 * np.pi, 500)
    r = L * np.sqrt(1 - eps)
    serial = np.stack([RNG.uniform(-50, 50, 500), r * np.cos(phi), r * np.sin(phi)], axis=1)
    # parallel: the diagonal just short of (L/sqrt(6))(1, 1, 1), det N from 1e-2 to 1e-8
    gap = 10.0 ** RNG.uniform(-8, -2, 500)
    par = (L / math.sqrt(6) * (1 - gap))[:, None] * np.ones(3) + RNG.normal(size=(500, 3)) * 1e-3
    p = np.concatenate([cube, iso, diag, serial, par])
    # keep the reachable ones (the serial set's other legs may leave the domain)
    return p[np.all(L * L - (p**2).sum(1)[:, None] + p**2 >= 0, axis=1)]


@pytest.fixture(scope="module")
def case():
    p = sample_points()
    t = RNG.normal(size=p.shape)
    t /= np.linalg.norm(t, axis=1)[:, None]
    c = RNG.normal(size=p.shape) * 1e-2
    return p, t, c


@pytest.mark.parametrize("machine", [M, TILTED], ids=["cyclic-axes", "tilted-axes"])
def test_fused_kernel_equals_numpy_oracles(case, machine):
    p, t, c = case
    j = evaluate_points(p, machine, t, c, chunk=1000)
    assert j.reachable.all()
    N = legs(p)  # rows n_i, from the oracle IK
    ne = np.diagonal(N, axis1=1, axis2=2)
    # Error bounds: a few eps times each point's conditioning.  Both sides
    # round the radicand L² - y² - z² to eps L², so s_i = L ne_i carries a
    # relative error ~eps / ne_i²: `sens` (1 inside the cube's centre, 4 at
    # ne = 0.5, 1e10 at the serial samples); the SVD and inv oracles add
    # ~eps kappa and ~eps cond(N).
    sens = 1.0 / np.min(ne, axis=1) ** 2
    cond = np.linalg.cond(N)
    assert np.all(np.abs(j.ne - ne) <= 20 * EPS * sens[:, None] * ne)
    assert np.all(np.abs(j.det - np.linalg.det(N)) <= 20 * EPS * sens * cond)

    # transmission factors: numpy's SVD of J
    psi = np.linalg.svd(jacobian(p), compute_uv=False)[:, ::-1]
    kappa = psi[:, 2] / psi[:, 0]
    assert np.all(np.abs(j.psi / psi - 1) <= 1000 * EPS * (kappa * sens)[:, None])
    assert np.all(np.abs(j.kappa / kappa - 1) <= 1000 * EPS * kappa * sens)

    # alpha_i = asin(n_i . u_i) for the machine's axes (cyclic or not)
    U = machine.revolute_axes
    alpha = np.arcsin(np.einsum("nij,ij->ni", N, U))
    assert np.all(np.abs(j.alpha - alpha) <= 10 * EPS * sens[:, None])

    # bar loads: max|F_i| = |f| ||column i of N⁻¹||, couple C / (d cos alpha)
    bars = machine.bars
    col = np.linalg.norm(np.linalg.inv(N), axis=1)
    f_b = bars.design_torque / (machine.geometry.parallelogram_spacing * np.cos(alpha))
    force = 0.5 * bars.tool_force * col + np.abs(f_b)
    assert np.all(np.abs(j.bar_force / force - 1) <= 20 * EPS * (cond * sens)[:, None])
    np.testing.assert_allclose(j.stress, j.bar_force / bars.section_area, rtol=1e-15)
    np.testing.assert_allclose(j.buckling_margin * j.bar_force,
                               np.pi**2 * bars.youngs_modulus * bars.second_moment / L**2,
                               rtol=1e-14)

    # rho' = J⁻¹ t and rho'' from DESIGN §2's formula with p_dot = t, p_ddot = c
    jinv = N / ne[:, :, None]
    d1 = np.einsum("nij,nj->ni", jinv, t)
    w2 = np.linalg.norm(d1[:, :, None] * np.eye(3)[None] - t[:, None, :], axis=2) ** 2
    d2 = (np.einsum("nij,nj->ni", N, c) - w2 / L) / ne
    assert np.all(np.abs(j.drho_ds - d1) <= 10 * EPS * sens[:, None] * (1 + np.abs(d1)))
    assert np.all(np.abs(j.d2rho_ds2 - d2) <= 10 * EPS * sens[:, None] ** 1.5 * (1 + np.abs(d2)))
    # and the sample set does reach the hard cases
    assert sens.max() > 1e8 and kappa.max() > 1e6 and np.abs(np.diff(psi, axis=1)).min() < 1e-9


def test_fused_kernel_in_a_rotated_frame_equals_the_default_frame(case):
    # the same points given in a rotated and shifted machine frame give the same answers
    p, t, c = case
    rot = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    org = np.array([-10.0, -20.0, -30.0])
    machine, _ = load_machine(text="[frame]\nrotation = [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], "
                              "[0.0, 0.0, 1.0]]\norigin = [-10.0, -20.0, -30.0]\n")
    # well-conditioned points only: rounding of the frame change (1e-14 mm) is
    # amplified ~1/ne² near the serial singularity and ~kappa near the parallel one
    N = legs(p)
    keep = (np.min(np.diagonal(N, axis1=1, axis2=2), axis=1) > 0.3) & (np.linalg.det(N) > 0.1)
    assert keep.sum() > 3000
    p, t, c = p[keep], t[keep], c[keep]
    # machine coordinates whose image in K is p: p_m @ rot + org = p
    pm = (p - org) @ rot.T
    j = evaluate(SimpleNamespace(p=pm, tangent=t @ rot.T, curvature=c @ rot.T), machine)
    ref = evaluate_points(p, M, t, c)
    for name in ("p_k", "rho", "psi", "kappa", "det", "alpha", "drho_ds", "d2rho_ds2",
                 "bar_force"):
        np.testing.assert_allclose(getattr(j, name), getattr(ref, name), rtol=1e-11, atol=1e-11,
                                   err_msg=name)


def test_unreachable_rows_are_nan_in_every_chunk_position():
    p = RNG.uniform(-320, 320, size=(5000, 3))
    for chunk in (1, 64, 5000):
        j = evaluate_points(p, M, np.ones_like(p), np.ones_like(p), chunk=chunk)
        reach = np.all(L * L - (p**2).sum(1)[:, None] + p**2 >= 0, axis=1)
        assert 0 < reach.sum() < len(p)
        np.testing.assert_array_equal(j.reachable, reach)
        for name in ("rho", "ne", "psi", "alpha", "drho_ds", "d2rho_ds2", "bar_force", "stress",
                     "buckling_margin", "det", "kappa"):
            got = getattr(j, name)
            assert np.all(np.isnan(got[~reach])), (name, chunk)
            assert not np.any(np.isnan(got[reach])), (name, chunk)


def rotations(n):
    q, r = np.linalg.qr(RNG.normal(size=(n, 3, 3)))
    return q * np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]


@pytest.mark.parametrize("kind", ["distinct", "double", "near-double", "singular"])
def test_eigenvalues_with_det_match_numpy(kind):
    # the det path (smallest eigenvalue = det / (mid * max)), as the stage calls it
    n = 5000
    q = rotations(n)
    lam = np.sort(RNG.uniform(0.1, 10, size=(n, 3)), axis=1)
    if kind == "double":
        lam[:, 2] = lam[:, 1]
    elif kind == "near-double":
        lam[:, 2] = lam[:, 1] * (1 + 10.0 ** RNG.uniform(-12, -6, n))
    elif kind == "singular":
        lam[:, 0] = lam[:, 1] * 10.0 ** RNG.uniform(-12, -4, n)
    a = np.einsum("nij,nj,nkj->nik", q, lam, q)
    got = np.stack(sym3_eigvalsh(a[:, 0, 0], a[:, 1, 1], a[:, 2, 2], a[:, 0, 1], a[:, 0, 2],
                                 a[:, 1, 2], det=np.prod(lam, axis=1)), axis=1)
    ref = np.linalg.eigvalsh(a)
    scale = np.abs(a).max(axis=(1, 2))
    # the two larger: within ~eps |A| of numpy's
    assert np.all(np.abs(got[:, 1:] - ref[:, 1:]) <= 1e-14 * scale[:, None])
    # the smallest keeps its relative accuracy (det given exactly), even when ~1e-12 |A|
    np.testing.assert_allclose(got[:, 0], lam[:, 0], rtol=1e-13)
    assert np.all(np.diff(got, axis=1) >= 0)
