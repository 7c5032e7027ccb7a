"""The machine's own geometry as a glTF binary (GLB), for Foxglove's 3D panel.

Parts (sizes from the machine file; names are the glTF node names):

* ``rail 1..3``: 30 x 30 mm bars along e_i covering the stroke (static);
* ``carriage 1..3``: the collision boxes of :mod:`.interference`;
* ``bar 1a .. bar 3b``: cylinders of radius ``bar_radius`` (the capsules' axes);
* ``platform``: a cube of side d centred on the platform point (the bars end
  on its faces);
* ``tool``: a cylinder of ``tool_radius`` from the platform point down to the
  tool tip.

glTF's unit is the metre, Foxglove's too: the model is written in metres by
default (``scale=0.001`` per mm), in the kinematic frame K (origin at the
isotropic point) or, with ``frame="machine"``, in machine coordinates.

Embedding in an MCAP trace: put the bytes in a ``foxglove.SceneUpdate`` entity
as a ``ModelPrimitive`` with ``media_type = "model/gltf-binary"``, ``data`` = the
bytes (base64 in the JSON encoding), ``url = ""``, ``scale = {1, 1, 1}``,
``override_color = false`` and an identity pose in the entity's frame
(``frame_id`` the frame named by ``frame``).

For a trace whose carriages and legs move by transforms (the frames of
``orthopost.outputs._trace_scene``: ``carriage_i`` translated by rho_i e_i,
``leg_i`` rotated so +x runs from the carriage to the tool and +y is u_i made
orthogonal to it, ``platform`` translated to p), :func:`machine_parts` gives
one GLB per frame, each to be put in a ``frame_locked`` entity of that frame.
"""

from __future__ import annotations

import numpy as np

from .interference import BODY_NAMES, body_poses

__all__ = ["MEDIA_TYPE", "machine_scene", "machine_glb", "machine_parts"]

#: glTF binary media type, as Foxglove's ModelPrimitive wants it.
MEDIA_TYPE = "model/gltf-binary"

_RAIL = 30.0  # mm, rail section (display only)
_COLORS = {"rail": (120, 120, 130, 255), "carriage": (40, 110, 200, 255), "bar": (200, 200, 205, 255),
           "platform": (230, 150, 30, 255), "tool": (200, 40, 40, 255)}


def _box(center, axes, size):
    import trimesh

    T = np.eye(4)
    T[:3, :3] = np.asarray(axes).T  # columns: the box's local axes
    T[:3, 3] = center
    return trimesh.creation.box(extents=size, transform=T)


def _cylinder(a, b, radius):
    import trimesh

    return trimesh.creation.cylinder(radius=radius, segment=np.stack((a, b)), sections=24)


def machine_scene(machine, pose=None):
    """The machine at one pose as a ``trimesh.Scene`` in K, mm.

    Parameters
    ----------
    machine : Machine
    pose : (3,) float, mm, platform point in K (default the isotropic point, 0)
    """
    import trimesh

    from ..kinematics.orthoglide import inverse

    p = np.zeros((1, 3)) if pose is None else np.asarray(pose, dtype=np.float64).reshape(1, 3)
    rho, radicand = inverse(p, machine.L)
    if np.any(radicand < 0):
        raise ValueError(f"pose {p[0].tolist()} is outside the inverse-kinematics domain")
    poses = body_poses(p, rho, machine)
    scene = trimesh.Scene()
    e = np.eye(3)
    lo, hi = machine.stroke
    for i in range(3):
        mid = 0.5 * (lo[i] + hi[i]) * e[i]
        rail = _box(mid, poses.box_axes[i], (hi[i] - lo[i] + machine.body.carriage_size[0], _RAIL, _RAIL))
        scene.add_geometry(rail, node_name=f"rail {i + 1}", geom_name=f"rail {i + 1}")
    for j, name in enumerate(BODY_NAMES):
        if name.startswith("bar"):
            mesh = _cylinder(poses.capsule_a[0, j], poses.capsule_b[0, j], poses.capsule_r[j])
        elif name.startswith("carriage"):
            i = j - 6
            mesh = _box(poses.box_center[0, i], poses.box_axes[i], 2 * poses.box_half[i])
        else:
            tip = poses.capsule_a[0, 6] - poses.capsule_r[6] * _unit(poses.capsule_b[0, 6] - poses.capsule_a[0, 6])
            mesh = _cylinder(tip, poses.capsule_b[0, 6], poses.capsule_r[6])
        mesh.visual.face_colors = _COLORS[name.split()[0]]
        scene.add_geometry(mesh, node_name=name, geom_name=name)
    d = machine.geometry.parallelogram_spacing
    platform = trimesh.creation.box(extents=(d, d, d))
    platform.apply_translation(p[0])
    platform.visual.face_colors = _COLORS["platform"]
    scene.add_geometry(platform, node_name="platform", geom_name="platform")
    for name in ("rail 1", "rail 2", "rail 3"):
        scene.geometry[name].visual.face_colors = _COLORS["rail"]
    return scene


def _unit(v):
    n = np.linalg.norm(v)
    return v / n if n > 0 else np.array([0.0, 0.0, 1.0])


def machine_glb(machine, pose=None, *, frame: str = "kinematic", scale: float = 0.001) -> bytes:
    """The machine at ``pose`` as GLB bytes (see the module docstring for embedding).

    Parameters
    ----------
    machine : Machine
    pose : (3,) float, mm, platform point in K (default the isotropic point)
    frame : ``"kinematic"`` (K) or ``"machine"`` (G-code machine coordinates)
    scale : float, output units per mm (0.001: metres, glTF's unit)
    """
    from .workspace import kinematic_to_machine_matrix

    if frame not in ("kinematic", "machine"):
        raise ValueError(f"frame must be 'kinematic' or 'machine', got {frame!r}")
    scene = machine_scene(machine, pose)
    T = kinematic_to_machine_matrix(machine) if frame == "machine" else np.eye(4)
    S = np.diag([scale, scale, scale, 1.0])
    scene.apply_transform(S @ T)
    return scene.export(file_type="glb")


def machine_parts(machine, *, scale: float = 0.001) -> dict[str, tuple[str, bytes]]:
    """GLB models of the parts in their own moving frames: ``{name: (frame_id, glb)}``.

    ===========  ============  ================================================
    name         frame_id      model (in that frame)
    ===========  ============  ================================================
    ``rails``    ``K``         the three rails (static)
    ``carriage_i`` ``carriage_i`` the carriage box, centred on the frame origin
    ``leg_i``    ``leg_i``     the two bars, along +x from 0 to L, at y = ±d/2
    ``platform`` ``platform``  the platform cube and the tool (down along -t)
    ===========  ============  ================================================

    The bars are exact at alpha_i = 0; elsewhere the parallelogram shears, and
    in the leg frame the bars' true offset is ±(d/2)(sin alpha_i, cos alpha_i, 0):
    drawn at ±d/2 on y they are off by up to (d/2) sin alpha_i along their own
    axis (20 mm at the cube's far corner).  A trace that wants them exact adds
    frames ``bar_ia`` / ``bar_ib``: parent ``carriage_i``, translation ±(d/2) u_i,
    the rotation of ``leg_i``, and draws one bar (``y = 0``) in each.

    Made with :mod:`._glb` (plain numpy) rather than trimesh: the same meshes and the
    same GLB bytes as building :func:`machine_scene` and exporting each part with
    trimesh (``tests/geometry/test_glb.py`` compares them), without the ~0.9 CPU-s
    import of trimesh and scipy that every trace paid at its close.
    """
    # the meshes of machine_scene at the isotropic point, made by _glb (the same bytes
    # as trimesh's construction and export, without importing trimesh and scipy)
    from ..kinematics.orthoglide import inverse
    from . import _glb

    p = np.zeros((1, 3))
    rho, _ = inverse(p, machine.L)
    at0 = body_poses(p, rho, machine)
    poses = body_poses(np.zeros((1, 3)), np.full((1, 3), machine.L), machine)
    S = np.diag([scale, scale, scale, 1.0])
    out = {}

    def glb(meshes):
        return _glb.glb([(name, _glb.apply_transform(mesh, S), _COLORS[kind]) for name, mesh, kind in meshes])

    e = np.eye(3)
    lo, hi = machine.stroke
    rails = []
    for i in range(3):
        mid = 0.5 * (lo[i] + hi[i]) * e[i]
        rails.append((f"rail {i + 1}", _glb_box(mid, at0.box_axes[i],
                      (hi[i] - lo[i] + machine.body.carriage_size[0], _RAIL, _RAIL)), "rail"))
    out["rails"] = ("K", glb(rails))
    L = machine.L
    half_d = 0.5 * machine.geometry.parallelogram_spacing
    for i in range(3):
        box = _glb_box(at0.box_center[0, i], at0.box_axes[i], 2 * at0.box_half[i])
        box = _glb.translate(box, -poses.box_center[0, i])
        out[f"carriage_{i + 1}"] = (f"carriage_{i + 1}", glb([(f"carriage {i + 1}", box, "carriage")]))
        bars = []
        for side, sign in (("a", 1.0), ("b", -1.0)):
            bar = _glb.cylinder(np.array([0.0, sign * half_d, 0.0]), np.array([L, sign * half_d, 0.0]),
                                machine.body.bar_radius)
            bars.append((f"bar {i + 1}{side}", bar, "bar"))
        out[f"leg_{i + 1}"] = (f"leg_{i + 1}", glb(bars))
    d = machine.geometry.parallelogram_spacing
    platform = _glb.translate(_glb.box((d, d, d)), p[0])
    a, b, r = at0.capsule_a[0, 6], at0.capsule_b[0, 6], at0.capsule_r[6]
    tool = _glb.cylinder(a - r * _unit(b - a), b, r)
    out["platform"] = ("platform", glb([("platform", platform, "platform"), ("tool", tool, "tool")]))
    return out


def _glb_box(center, axes, size):
    """_box's mesh made by :mod:`._glb`."""
    from . import _glb

    T = np.eye(4)
    T[:3, :3] = np.asarray(axes).T
    T[:3, 3] = center
    return _glb.box(size, T)
