"""The workspace margin's compiled passes against its numpy formulation
(tests/geometry/_margin_reference.py, the code they replaced): the same bits for every
constraint column, transmission factor and first-order margin, and the same
program margin (worst sample, value, refined candidates)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from orthopost.densify import densify
from orthopost.geometry import workspace as ws
from orthopost.kinematics import evaluate
from orthopost.machine import default_machine

from . import _margin_reference as ref


@pytest.fixture(scope="module")
def machine():
    return default_machine()


def _points(machine, n=3000, seed=4):
    """Points all over and around the workspace: inside the cube, near its corners and the
    strokes' ends, on the diagonal (close eigenvalues), unreachable, and exact zeros."""
    rng = np.random.default_rng(seed)
    L = machine.L
    lo, hi = machine.prescribed_box
    parts = [rng.uniform(lo, hi, (n, 3)),
             rng.uniform(-1.2 * L, 1.2 * L, (n, 3)),  # many unreachable
             rng.uniform(-190, 110, (n, 3)),
             np.linspace(-140, 90, 200)[:, None] * np.ones(3),  # the diagonal x = y = z
             np.array([[0.0, 0.0, 0.0], [-0.0, 0.0, -0.0], [-183.45, 0.0, 0.0],
                       [73.06770, 73.06770, 73.06770], [-126.55697, -126.55697, -126.55697],
                       [L, 0.0, 0.0], [0.0, L, 0.0]])]
    return np.concatenate(parts)


def _same(a, b):
    return np.array_equal(a, b, equal_nan=True)


def test_constraint_margins_are_the_numpy_bits(machine):
    p = _points(machine)
    got, psi, kappa = ws.constraint_margins(p, machine)
    want, psi_r, kappa_r = ref.constraint_margins(p, machine)
    assert np.isnan(want).any() and (want[:, 6:] == -machine.L).any()  # the cases are there
    assert _same(got, want) and _same(psi, psi_r) and _same(kappa, kappa_r)
    got, _, _ = ws.constraint_margins(p, machine, (0.6, 1.7), 3.0)
    assert _same(got, ref.constraint_margins(p, machine, (0.6, 1.7), 3.0)[0])


@pytest.mark.parametrize("step", [1e-3, 0.25, -0.25])
def test_boundary_margin_is_the_numpy_bits(machine, step):
    p = _points(machine)
    got = ws.boundary_margin(p, machine, step=step)
    want = ref.boundary_margin(p, machine, step=step)
    assert (want > 0).any() and (want < 0).any() and _same(got, want)
    # in pieces of any size (the kernels' chunks): the same bits
    assert _same(ws.boundary_margin(p[:777], machine, step=step), want[:777])


def _hsm(machine, lines=2500, seed=3):
    from orthopost.gcode import interpret
    from tests.conftest import gen_hsm

    tp = interpret(gen_hsm().generate(lines, seed=seed), "hsm.ngc")
    samples = densify(tp, 0.1)
    return SimpleNamespace(toolpath=tp, samples=samples, joints=evaluate(samples, machine),
                           machine=machine)


def test_program_margin_is_the_numpy_one(machine):
    result = _hsm(machine)
    want = ref.program_margin(result)
    got = ws.program_margin(result)
    assert np.isfinite(want.margins).mean() < 0.5  # pruned
    assert (got.value, got.sample, got.segment, got.line, got.column) == (
        want.value, want.sample, want.segment, want.line, want.column)
    assert _same(got.margins, want.margins)
    assert _same(ws._pruned_margins(result.joints.p_k, result.samples.s, machine),
                 ref._pruned_margins(result.joints.p_k, result.samples.s, machine))
    # the check's form: the same worst, no (n,) array
    lean = ws._program_margin(result, None, False)
    assert (lean.value, lean.sample) == (want.value, want.sample) and lean.margins is None
    # beat: a part that cannot win returns its first-order worst without ray casting
    for beat in (want.value - 5.0, want.value + 50.0):
        w, g = ref.program_margin(result, beat=beat), ws._program_margin(result, beat, False)
        assert (g.value, g.sample) == (w.value, w.sample)


def test_program_margin_outside_and_grazing(machine):
    """A path leaving the conditioned workspace (negative margins, unreachable samples)
    and one grazing the stroke end between the samples measured first."""
    from orthopost.gcode.toolpath import SegmentKind, Source
    from tests.geometry.test_workspace import _result_of

    for recs in (
            [dict(kind=SegmentKind.LINE, start=(-100.0, 26.75, 26.75), end=(-154.25, 26.75, 26.75),
                  line=3, feed=600),
             dict(kind=SegmentKind.LINE, start=(-154.25, 26.75, 26.75), end=(-100.0, 31.75, 26.75),
                  line=4, feed=600)],
            [dict(kind=SegmentKind.LINE, start=(0.0, 0.0, 0.0), end=(300.0, 300.0, 0.0),
                  line=3, feed=600)]):
        result = _result_of(machine, recs)
        want, got = ref.program_margin(result), ws.program_margin(result)
        assert (got.value, got.sample) == (want.value, want.sample)
        assert _same(got.margins, want.margins)
    assert not result.joints.reachable.all() and want.value < 0
    del Source


def test_refined_margin_is_the_numpy_one(machine):
    """The ray casting, every candidate's rays at once: the same radii as the numpy
    formulation's one point at a time (points inside, on the diagonal, outside)."""
    rng = np.random.default_rng(8)
    lo, hi = machine.prescribed_box
    p = np.concatenate((rng.uniform(lo, hi, (5, 3)), [[0.0, 0.0, 0.0], [50.0, 50.0, 50.0],
                                                      [180.0, 180.0, 180.0]]))
    est = ref.boundary_margin(p, machine)
    assert (est <= 0).any() and (est > 0).sum() >= 6
    assert _same(ws.refine_margin(p, machine, estimate=est), ref.refine_margin(p, machine, estimate=est))
    assert _same(ws.refine_margin(p[:3], machine, directions=50, steps=8),
                 ref.refine_margin(p[:3], machine, directions=50, steps=8))
