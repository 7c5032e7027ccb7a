"""The numpy meshes and GLB writer behind ``machine_parts`` against trimesh, the oracle.

``orthopost.geometry._glb`` replaces trimesh at the close of every trace; these tests
build the same parts with trimesh (``creation.box`` / ``creation.cylinder``,
``apply_transform``, ``Scene.export(file_type="glb")``) and demand the same bits:
vertices, triangles and the whole GLB file, for the default machine and for machine
files that change every size, the revolute axes (left-handed carriage frames) and the
tool direction.
"""

import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")

from orthopost.geometry import _glb
from orthopost.geometry.interference import body_poses
from orthopost.geometry.machine_model import _COLORS, machine_parts, machine_scene
from orthopost.machine import default_machine, load_machine

VARIANTS = [
    "",
    """[geometry]
leg_length = 287.3
parallelogram_spacing = 83.1
[body]
bar_radius = 6.25
carriage_size = [91.0, 133.7, 47.3]
tool_length = 71.9
tool_radius = 3.3
""",
    """[geometry]
revolute_axes = [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
[joints]
stroke_min = [120.0, 131.5, 125.25]
stroke_max = [390.0, 377.7, 383.0]
""",
    """[frame]
tool_direction = [0.280219217175287, -0.17013309614213853, 0.9447390750481104]
[body]
bar_radius = 8
""",
]


def _machine(text):
    if not text:
        return default_machine()
    m, diags = load_machine(text=text)
    assert m is not None, diags
    return m


def _oracle_parts(machine, scale=0.001):
    """machine_parts as trimesh makes it (the construction _glb replaced)."""
    scene = machine_scene(machine)
    poses = body_poses(np.zeros((1, 3)), np.full((1, 3), machine.L), machine)
    S = np.diag([scale, scale, scale, 1.0])

    def glb(meshes):
        sc = trimesh.Scene()
        for name, mesh in meshes:
            m = mesh.copy()
            m.apply_transform(S)
            sc.add_geometry(m, node_name=name, geom_name=name)
        return sc.export(file_type="glb")

    out = {"rails": ("K", glb([(f"rail {i}", scene.geometry[f"rail {i}"]) for i in (1, 2, 3)]))}
    half_d = 0.5 * machine.geometry.parallelogram_spacing
    for i in range(3):
        box = scene.geometry[f"carriage {i + 1}"].copy()
        box.apply_translation(-poses.box_center[0, i])
        out[f"carriage_{i + 1}"] = (f"carriage_{i + 1}", glb([(f"carriage {i + 1}", box)]))
        bars = []
        for side, sign in (("a", 1.0), ("b", -1.0)):
            bar = trimesh.creation.cylinder(radius=machine.body.bar_radius, sections=24, segment=np.array(
                [[0.0, sign * half_d, 0.0], [machine.L, sign * half_d, 0.0]]))
            bar.visual.face_colors = _COLORS["bar"]
            bars.append((f"bar {i + 1}{side}", bar))
        out[f"leg_{i + 1}"] = (f"leg_{i + 1}", glb(bars))
    out["platform"] = ("platform", glb([("platform", scene.geometry["platform"]), ("tool", scene.geometry["tool"])]))
    return out


@pytest.mark.parametrize("text", VARIANTS, ids=["default", "sizes", "axes-strokes", "tilted-tool"])
def test_machine_parts_are_trimesh_s_bytes(text):
    m = _machine(text)
    want = _oracle_parts(m)
    got = machine_parts(m)
    assert list(got) == list(want)
    for name in want:
        assert got[name][0] == want[name][0]
        assert got[name][1] == want[name][1], name


def test_machine_parts_do_not_import_trimesh():
    # (numba loads the top-level scipy package, a few ms; trimesh pulled in scipy.spatial etc.)
    import subprocess
    import sys

    code = ("import sys; from orthopost.machine import default_machine;"
            "from orthopost.geometry.machine_model import machine_parts; machine_parts(default_machine());"
            "print(sorted(m for m in ('trimesh', 'scipy.spatial', 'scipy.sparse', 'scipy.ndimage') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def _rotation(rng, flip):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if (np.linalg.det(q) < 0) != flip:
        q[:, 0] *= -1.0
    return q


@pytest.mark.parametrize("seed", range(6))
def test_box_and_cylinder_are_trimesh_s_bits(seed):
    rng = np.random.default_rng(seed)
    extents = rng.uniform(1.0, 300.0, 3)
    T = np.eye(4)
    T[:3, :3] = _rotation(rng, flip=seed % 2 == 1)
    T[:3, 3] = rng.uniform(-200.0, 200.0, 3)
    ref = trimesh.creation.box(extents=extents, transform=T)
    v, f, meta = _glb.box(extents, T)
    assert v.tobytes() == ref.vertices.tobytes() and np.array_equal(f, ref.faces)
    assert meta["extents"].tolist() == ref.metadata["extents"].tolist()

    a, b = rng.uniform(-300.0, 300.0, (2, 3))
    if seed == 0:
        b = a + np.array([0.0, 0.0, -40.0])  # along -z: the rotation's degenerate case
    r = float(rng.uniform(0.5, 20.0))
    ref = trimesh.creation.cylinder(radius=r, segment=np.stack((a, b)), sections=24)
    v, f, meta = _glb.cylinder(a, b, r)
    assert v.tobytes() == ref.vertices.tobytes() and np.array_equal(f, ref.faces)
    assert (len(v), len(f)) == (50, 96)
    # an independent check of the geometry: every vertex at distance r (rim) or 0 (centres) of
    # the axis, and between the end planes
    axis = (b - a) / np.linalg.norm(b - a)
    w = v - a
    along = w @ axis
    radial = np.linalg.norm(w - np.outer(along, axis), axis=1)
    assert np.allclose(np.minimum(radial, abs(radial - r)), 0.0, atol=1e-9)
    assert along.min() == pytest.approx(0.0, abs=1e-9) and along.max() == pytest.approx(np.linalg.norm(b - a))


def test_glb_file_is_trimesh_s_export():
    rng = np.random.default_rng(7)
    sc = trimesh.Scene()
    meshes = []
    for k in range(4):
        T = np.eye(4)
        T[:3, :3] = _rotation(rng, flip=False)
        T[:3, 3] = rng.uniform(-1, 1, 3)
        color = tuple(int(c) for c in rng.integers(0, 256, 4))
        if k % 2:
            mesh = trimesh.creation.box(extents=rng.uniform(0.1, 1.0, 3), transform=T)
            ours = _glb.box(mesh.metadata["extents"], T)
        else:
            a, b = rng.uniform(-1, 1, (2, 3))
            mesh = trimesh.creation.cylinder(radius=0.05, segment=np.stack((a, b)), sections=24)
            ours = _glb.cylinder(a, b, 0.05)
        mesh.visual.face_colors = color
        sc.add_geometry(mesh, node_name=f"m{k}", geom_name=f"m{k}")
        meshes.append((f"m{k}", ours, color))
    # a repeated mesh shares its accessors
    again = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    again.visual.face_colors = meshes[1][2]
    sc.add_geometry(again, node_name="m4", geom_name="m4")
    sc.add_geometry(again.copy(), node_name="m5", geom_name="m5")
    meshes += [("m4", _glb.box((1.0, 2.0, 3.0)), meshes[1][2]), ("m5", _glb.box((1.0, 2.0, 3.0)), meshes[1][2])]
    assert _glb.glb(meshes) == sc.export(file_type="glb")


def test_help_does_not_import_trimesh():
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-X", "importtime", "-m", "orthopost", "--help"],
                       capture_output=True, text=True, check=True)
    imported = {line.rsplit("|", 1)[-1].strip() for line in p.stderr.splitlines() if "|" in line}
    assert "orthopost.cli" in imported or "orthopost" in imported  # the list is read right
    assert not {m for m in imported if m.split(".")[0] == "trimesh"}
