"""Workspace meshes and margins, against an SVD oracle and the prescribed cube."""

from types import SimpleNamespace

import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")
pytest.importorskip("skimage")

from orthopost.densify import densify
from orthopost.gcode.toolpath import SegmentKind, Source, toolpath_from_records
from orthopost.geometry.workspace import (boundary_margin, kinematic_to_machine_matrix, program_margin,
                                          refine_margin, workspace_meshes)
from orthopost.kinematics import evaluate
from orthopost.machine import default_machine

from .oracles import conditioned, fibonacci_sphere


@pytest.fixture(scope="module")
def machine():
    return default_machine()


@pytest.fixture(scope="module")
def meshes(machine):
    return {h: workspace_meshes(machine, h) for h in (10.0, 7.0, 5.0)}


def _oracle(machine, p):
    lim = machine.limits
    return conditioned(p, machine.L, machine.stroke, lim.psi_min, lim.psi_max, lim.kappa_max)


def _cube_points(box, shrink, n=9):
    """Points on the surface of the prescribed cube, shrunk about its centre."""
    c = box.mean(axis=0)
    t = np.linspace(0, 1, n)
    g = np.stack(np.meshgrid(t, t, t, indexing="ij"), -1).reshape(-1, 3)
    g = g[np.any((g == 0) | (g == 1), axis=1)]
    p = box[0] + g * (box[1] - box[0])
    return c + (1 - shrink) * (p - c)


def test_meshes_are_watertight_volumes(meshes):
    for env in meshes.values():
        for mesh in (env.reachable, env.conditioned):
            assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0


def test_conditioned_lies_within_reachable(meshes):
    env = meshes[7.0]
    assert env.conditioned.volume < env.reachable.volume
    v = env.conditioned.vertices[::400]
    inward = v - 7.0 * env.conditioned.vertex_normals[::400]
    assert env.reachable.contains(inward).mean() > 0.99


def test_prescribed_cube_is_inside_the_conditioned_mesh(machine, meshes):
    # the cube's corners are where psi reaches its bounds: its surface, shrunk by 2 %, is inside
    box = machine.prescribed_box  # in K, like the meshes
    pts = _cube_points(box, 0.02, n=5)
    assert _oracle(machine, pts).all()  # the oracle agrees the cube is conditioned
    for h in (10.0, 5.0):
        assert meshes[h].conditioned.contains(pts).all()
    # and in the machine frame, the cube is +-99.8 mm about machine zero
    mesh = meshes[5.0].conditioned.copy()
    mesh.apply_transform(kinematic_to_machine_matrix(machine))
    assert mesh.contains(_cube_points(np.array([[-99.8] * 3, [99.8] * 3]), 0.02, n=5)).all()


def test_volume_converges_as_the_grid_refines(meshes):
    for kind in ("reachable", "conditioned"):
        v = [getattr(meshes[h], kind).volume for h in (10.0, 7.0, 5.0)]
        assert abs(v[2] - v[1]) < abs(v[1] - v[0])
        assert abs(v[2] - v[1]) / v[2] < 2e-3


def test_mesh_surface_is_the_oracle_boundary(machine, meshes):
    h = 5.0
    mesh = meshes[h].conditioned
    idx = np.arange(0, len(mesh.vertices), 7)
    v, n = mesh.vertices[idx], mesh.vertex_normals[idx]
    inner, outer = _oracle(machine, v - h * n), _oracle(machine, v + h * n)
    # creases (where two constraints meet) blur a few normals; everywhere else the surface
    # separates conditioned from not within one grid step
    assert inner.mean() > 0.97 and (~outer).mean() > 0.97


def _inside_points(machine, n):
    rng = np.random.default_rng(7)
    box = machine.prescribed_box
    p = rng.uniform(box[0] - 40, box[1] + 40, size=(6 * n, 3))
    return p[_oracle(machine, p)][:n]


def _check_distance(machine, p, d, slack, under=None):
    """Nothing within ``under(d)`` is outside; the edge lies within (1 + slack) d + 0.05 for most points."""
    dirs = fibonacci_sphere(400)
    under = under or (lambda d: 0.98 * d)
    tight = 0
    for pi, di in zip(p, d):
        assert _oracle(machine, pi + under(di) * dirs).all()
        tight += not _oracle(machine, pi + ((1 + slack) * di + 0.05) * dirs).all()
    return tight


def test_first_order_margin_is_accurate_where_it_is_small(machine):
    p = _inside_points(machine, 600)
    d = boundary_margin(p, machine)
    assert np.all(d > 0)
    small = d < 12.0
    assert small.sum() >= 20
    # first order: off by about d² / (2 R) with R ~ 100 mm on this machine (docstring)
    under = lambda d: d - d * d / 150.0 - 0.02
    assert _check_distance(machine, p[small], d[small], 0.03, under) >= 0.9 * small.sum()


def test_refined_margin_is_the_distance_to_the_oracle_boundary(machine):
    p = _inside_points(machine, 25)
    d = refine_margin(p, machine)
    assert _check_distance(machine, p, d, 0.01) == len(p)


def test_margin_is_negative_outside(machine):
    p = np.array([[180.0, 180.0, 180.0], [-126.557 - 5, -126.557 - 5, -126.557 - 5]])
    assert not _oracle(machine, p).any()
    assert np.all(boundary_margin(p, machine) < 0)


def test_program_margin_names_the_worst_line(machine):
    # K (-180, 0, 0) is 3.45 mm from the stroke end rho_x = 126.55 (x_K = 126.55 - L = -183.45);
    # in machine coordinates (origin K = -26.75 on each axis) it is (-153.25, 26.75, 26.75)
    near = (-153.25, 26.75, 26.75)
    recs = [dict(kind=SegmentKind.LINE, start=(0, 0, 0), end=(10, 0, 0), line=3, feed=600),
            dict(kind=SegmentKind.LINE, start=(10, 0, 0), end=near, line=4, feed=600),
            dict(kind=SegmentKind.LINE, start=near, end=(0, 0, 0), line=5, feed=600)]
    tp = toolpath_from_records(recs, Source("m.ngc", "", 5))
    samples = densify(tp)
    joints = evaluate(samples, machine)
    result = SimpleNamespace(toolpath=tp, samples=samples, joints=joints, machine=machine)
    m = program_margin(result)
    assert m.line == 4 and m.file == "m.ngc"
    assert m.value == pytest.approx(3.45, abs=0.02)
    assert np.allclose(samples.p[m.sample], near)
    assert m.margins.shape == (len(samples),) and np.nanmin(m.margins) == m.value


def pruned_first(result):
    """Path length (mm) of the worst sample when every sample is measured."""
    m = boundary_margin(result.joints.p_k, result.machine)
    return float(result.samples.s[int(np.nanargmin(m))])


def _result_of(machine, recs, max_step=0.1):
    tp = toolpath_from_records(recs, Source("m.ngc", "", 9))
    samples = densify(tp, max_step)
    return SimpleNamespace(toolpath=tp, samples=samples, joints=evaluate(samples, machine),
                           machine=machine)


@pytest.mark.parametrize("case", ["hsm", "grazing line"])
def test_pruned_margin_equals_measuring_every_sample(machine, monkeypatch, case):
    """Pruning by path length (the distance to the edge changes no faster than the tool
    moves) measures a fraction of the samples and finds the same worst sample and value
    as measuring every one of them (PRUNE_STEP ~ 0)."""
    from orthopost.gcode import interpret
    from orthopost.geometry import workspace as ws
    from tests.conftest import gen_hsm

    if case == "hsm":
        tp = interpret(gen_hsm().generate(3000, seed=5), "hsm.ngc")
        samples = densify(tp, 0.1)
        result = SimpleNamespace(toolpath=tp, samples=samples, joints=evaluate(samples, machine),
                                 machine=machine)
    else:  # out to 2.45 mm from the stroke end and back: the closest sample lies between two
        # of those measured first (s = 54.25 mm, measured every 2 mm)
        start, near, back = (-100.0, 26.75, 26.75), (-154.25, 26.75, 26.75), (-100.0, 31.75, 26.75)
        result = _result_of(machine, [
            dict(kind=SegmentKind.LINE, start=start, end=near, line=3, feed=600),
            dict(kind=SegmentKind.LINE, start=near, end=back, line=4, feed=600)])
        assert pruned_first(result) % 2.0 != 0.0
    pruned = program_margin(result)
    measured = np.isfinite(pruned.margins)
    monkeypatch.setattr(ws, "PRUNE_STEP", 1e-12)
    every = program_margin(result)
    assert np.isfinite(every.margins).all()
    assert (pruned.sample, pruned.value, pruned.line) == (every.sample, every.value, every.line)
    assert measured.mean() < 0.5  # it did prune
    assert np.array_equal(pruned.margins[measured], every.margins[measured])
