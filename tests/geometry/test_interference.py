"""Legs, carriages and tool against a fixture: the known colliding line, depths in closed form."""

import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")
pytest.importorskip("scipy")

from orthopost.densify import densify
from orthopost.gcode.toolpath import SegmentKind, Source, toolpath_from_records
from orthopost.geometry.fixture import fixture_from_triangles, load_fixture
from orthopost.geometry.interference import (BODY_NAMES, body_poses, clearance, fixture_distance,
                                             interference)
from orthopost.kinematics import evaluate
from orthopost.machine import default_machine

from .oracles import box_sdf

# The default machine: tool direction +Z (machine), tool_length 60, tool_radius 5, bar_radius 8.5,
# d = 100, u_y = e_z: bar 2b's platform end hangs d/2 = 50 mm below the platform point.
TOP = -30.0  # the box fixture: x, y in [-40, 40], z in [-70, -30] (machine frame, mm)
Z = 40.0     # working height of the platform point: tool tip at Z - 60 = -20, 10 mm above the box


@pytest.fixture(scope="module")
def machine():
    return default_machine()


def _box_fixture(role="fixture"):
    box = trimesh.creation.box(bounds=[[-40, -40, -70], [40, 40, TOP]])
    return fixture_from_triangles(box.triangles, "box.stl", role=role)


def _run(machine, fixture, plunge):
    recs = [dict(kind=SegmentKind.RAPID, start=(-80, -80, 80), end=(-80, -80, Z), line=1),
            dict(kind=SegmentKind.LINE, start=(-80, -80, Z), end=(80, -80, Z), line=2, feed=900),
            dict(kind=SegmentKind.LINE, start=(80, -80, Z), end=(80, 80, Z), line=3, feed=900),
            dict(kind=SegmentKind.LINE, start=(80, 80, Z), end=(0, 0, Z), line=4, feed=900),
            dict(kind=SegmentKind.LINE, start=(0, 0, Z), end=(0, 0, plunge), line=5, feed=900),
            dict(kind=SegmentKind.LINE, start=(0, 0, plunge), end=(0, 0, 80), line=6, feed=300)]
    tp = toolpath_from_records(recs, Source("box.ngc", "", 6))
    samples = densify(tp)
    joints = evaluate(samples, machine)
    return tp, samples, joints, interference(tp, samples, joints, machine, fixture)


def test_the_plunge_line_is_the_first_contact_with_its_depth(machine):
    plunge = 25.0  # the tool tip goes to 25 - 60 = -35: 5 mm into the box's top
    tp, samples, joints, diags = _run(machine, _box_fixture(), plunge)
    assert [d.code for d in diags] == ["CL001"]
    d = diags[0]
    assert d.line == 5 and d.file == "box.ngc"
    assert d.value == pytest.approx(TOP - (plunge - 60.0), abs=0.05)
    assert "tool" in d.message and "bar 2b" in d.message
    # the run starts where the tip crosses the top (z = TOP + 60) and ends there on the way up
    zs = samples.p[:, 2]
    assert zs[d.first_sample] <= TOP + 60 + 1e-9 and zs[d.first_sample - 1] > TOP + 60 - 0.6
    assert samples.segment[d.last_sample] == 5 and zs[d.last_sample] < TOP + 60 + 1e-9
    assert np.allclose(samples.p[d.worst_sample], (0, 0, plunge))


def test_no_contact_when_the_program_stays_clear(machine):
    *_, diags = _run(machine, _box_fixture(), 45.0)  # tip at -15: 15 mm above the box
    assert diags == []


def test_stock_is_cut_by_the_tool_but_not_by_the_bars(machine):
    # as stock, the tool may cut it; the bar 2b still hangs 50 + 8.5 mm below the platform point
    *_, diags = _run(machine, _box_fixture("stock"), 25.0)
    assert [d.code for d in diags] == ["CL001"]
    assert "tool" not in diags[0].message and "bar 2b" in diags[0].message
    assert diags[0].value == pytest.approx(TOP - (25.0 - 50.0 - 8.5), abs=0.05)


def test_clearances_match_brute_force_distances(machine):
    # every body's clearance at some poses, against the closed-form box distance of dense points
    fixture = _box_fixture()
    grid = fixture_distance(fixture, machine, 2.0)
    p_machine = np.array([[0, 0, 45.0], [30, -50, 62], [-20, 45, 58], [0, 0, 25]])
    p_k = machine.machine_to_kinematic(p_machine)
    x, y, z = p_k.T
    L = machine.L
    rho = p_k + np.sqrt(L * L - np.stack((y * y + z * z, x * x + z * z, x * x + y * y), axis=1))
    poses = body_poses(p_k, rho, machine)
    got = clearance(poses, grid, within=np.inf)
    lo = machine.machine_to_kinematic(np.array([[-40, -40, -70]]))[0]
    hi = machine.machine_to_kinematic(np.array([[40, 40, TOP]]))[0]
    t = np.linspace(0, 1, 4001)
    for j in list(range(6)) + [9]:
        c = j if j < 6 else 6
        a, b = poses.capsule_a[:, c], poses.capsule_b[:, c]
        pts = a[:, None] + t[None, :, None] * (b - a)[:, None]
        want = box_sdf(pts, lo, hi).min(axis=1) - poses.capsule_r[c]
        near = want < 3.0  # exact band of the grid (beyond it, within a spacing or two)
        assert near.any() or j not in (3, 9)  # the low bar and the tool come close
        assert got[near, j] == pytest.approx(want[near], abs=0.1), BODY_NAMES[j]
        # farther, a lower bound (outside the grid: its padding plus the gap to it)
        assert np.all((got[~near, j] <= want[~near] + 0.1) & (got[~near, j] > 0)), BODY_NAMES[j]
    # carriages: the box surface against the box fixture's distance (far away here: a lower bound
    # of the carriages' true clearance computed from their corners' and faces' points)
    assert np.all(got[:, 6:9] > 100.0)


def test_load_fixture_units_and_placement(tmp_path, machine):
    box = trimesh.creation.box(bounds=[[0, 0, 0], [2, 1, 0.5]])  # inches
    path = tmp_path / "part.stl"
    box.export(path)
    fx, diags = load_fixture(path, units="in", rotate_z=90.0, offset=(10, 20, -30))
    assert diags == [] and fx.watertight
    # x' = -y, y' = x after 90 degrees about +Z, then the offset
    want = np.array([[10 - 25.4, 20, -30], [10, 20 + 50.8, -30 + 12.7]])
    assert fx.bounds == pytest.approx(want, abs=1e-9)


def test_unreadable_and_open_meshes_are_diagnostics(tmp_path):
    bad = tmp_path / "bad.stl"
    bad.write_bytes(b"solid nothing\nendsolid\n")
    fx, diags = load_fixture(bad)
    assert fx is None and [d.code for d in diags] == ["CL002"]
    open_mesh = trimesh.creation.box(bounds=[[0, 0, 0], [1, 1, 1]])
    open_mesh.update_faces(np.arange(len(open_mesh.faces)) != 0)  # drop one triangle
    path = tmp_path / "open.stl"
    open_mesh.export(path)
    fx, diags = load_fixture(path)
    assert fx is not None and not fx.watertight and [d.code for d in diags] == ["CL003"]


def test_an_open_table_surface_is_a_thin_shell(machine):
    # one square (two triangles) at z = TOP: open, so no inside; the plunge still touches it,
    # and the lines above it (which a parity test would call "inside") do not
    v = np.array([[-40, -40, TOP], [40, -40, TOP], [40, 40, TOP], [-40, 40, TOP]], float)
    sheet = fixture_from_triangles(v[[[0, 1, 2], [0, 2, 3]]], "sheet.stl")
    assert not sheet.watertight
    *_, diags = _run(machine, sheet, 25.0)
    assert [d.line for d in diags] == [5]
    assert diags[0].value == pytest.approx(TOP - (25.0 - 60.0), abs=0.05)  # distance past the sheet


def test_a_large_fixture_gets_a_coarser_grid(machine):
    from orthopost.geometry.interference import MAX_NODES, grid_spacing

    big = trimesh.creation.box(bounds=[[-1000, -1000, -400], [1000, 1000, -300]])
    fx = fixture_from_triangles(big.triangles, "floor.stl")
    h = grid_spacing(fx, machine, 2.0)
    assert h > 2.0
    size = np.ptp(fx.triangles.reshape(-1, 3), axis=0)
    assert np.prod(size / h) <= MAX_NODES
