"""Foxglove well-known messages of the trace: scene, transforms, logs.

Display frame
-------------
Everything 3-D is drawn in the kinematic frame **K** (DESIGN.md §2: axes along
the actuators e_x, e_y, e_z, origin at the isotropic point), in **metres**, the
unit Foxglove's 3D panel assumes.  Frames (``foxglove.FrameTransforms`` on
``/tf``):

==============  ============  ===================================================
frame           parent        transform
==============  ============  ===================================================
``machine``     ``K``         static: machine zero and axes in K (the G-code frame)
``platform``    ``K``         translation p_K (the tool point); orientation fixed
``carriage_i``  ``K``         translation rho_i e_i
``leg_i``       ``carriage_i`` rotation only: +x from the carriage to the tool
                              (-n_i), +y the revolute axis u_i made orthogonal
==============  ============  ===================================================

Scene entities of the machine are ``frame_locked`` to those frames, so the 3D
panel moves the carriages, legs and platform with the transforms alone.  A
leg is drawn as the centre line of its parallelogram (length L); the two bars
are not drawn separately.
"""

from __future__ import annotations

import base64
import json

import numpy as np

from ._trace_json import Hole, Template

__all__ = [
    "M_PER_MM", "LEVELS", "quaternion_from_matrix", "leg_frames", "kappa_colors",
    "toolpath_scene", "workspace_scene", "machine_scene", "static_transforms",
    "transforms_template", "log_message",
]

M_PER_MM = 1e-3

#: orthopost severity -> foxglove.LogLevel (INFO 2, WARNING 3, ERROR 4)
LEVELS = {0: 2, 1: 3, 2: 4}

_ZERO_TIME = {"sec": 0, "nsec": 0}
_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


def quaternion_from_matrix(R: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices (columns = child axes in the parent) -> (n, 4) unit (x, y, z, w).

    Shepperd's method: pick the largest of w², x², y², z² to divide by, so no
    branch loses precision.
    """
    R = np.asarray(R, dtype=np.float64)
    m00, m11, m22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
    tr = m00 + m11 + m22
    cand = np.stack([tr, m00, m11, m22], axis=1)
    k = np.argmax(cand, axis=1)
    q = np.empty((len(R), 4))
    # case w largest
    s = np.sqrt(np.maximum(1.0 + tr, 1e-300)) * 2
    qw = np.stack([(R[:, 2, 1] - R[:, 1, 2]) / s, (R[:, 0, 2] - R[:, 2, 0]) / s,
                   (R[:, 1, 0] - R[:, 0, 1]) / s, 0.25 * s], axis=1)
    s = np.sqrt(np.maximum(1.0 + m00 - m11 - m22, 1e-300)) * 2
    qx = np.stack([0.25 * s, (R[:, 0, 1] + R[:, 1, 0]) / s, (R[:, 0, 2] + R[:, 2, 0]) / s,
                   (R[:, 2, 1] - R[:, 1, 2]) / s], axis=1)
    s = np.sqrt(np.maximum(1.0 - m00 + m11 - m22, 1e-300)) * 2
    qy = np.stack([(R[:, 0, 1] + R[:, 1, 0]) / s, 0.25 * s, (R[:, 1, 2] + R[:, 2, 1]) / s,
                   (R[:, 0, 2] - R[:, 2, 0]) / s], axis=1)
    s = np.sqrt(np.maximum(1.0 - m00 - m11 + m22, 1e-300)) * 2
    qz = np.stack([(R[:, 0, 2] + R[:, 2, 0]) / s, (R[:, 1, 2] + R[:, 2, 1]) / s, 0.25 * s,
                   (R[:, 1, 0] - R[:, 0, 1]) / s], axis=1)
    for case, val in enumerate((qw, qx, qy, qz)):
        sel = k == case
        q[sel] = val[sel]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q


def leg_frames(p_k: np.ndarray, rho: np.ndarray, revolute_axes: np.ndarray) -> np.ndarray:
    """Orientation of each leg frame relative to its carriage.

    Parameters
    ----------
    p_k : (n, 3) float, mm, tool point in K
    rho : (n, 3) float, mm, actuator positions
    revolute_axes : (3, 3) float, row i = u_i

    Returns
    -------
    (n, 3, 4) float: quaternion (x, y, z, w) of leg i for every sample; NaN
    where the sample is unreachable.
    """
    from ._trace_kernels import leg_directions, leg_quaternions

    p_k = np.ascontiguousarray(p_k, dtype=np.float64)
    rho = np.ascontiguousarray(rho, dtype=np.float64)
    axes = np.ascontiguousarray(revolute_axes, dtype=np.float64)
    n = len(p_k)
    out = np.empty((n, 3, 4))
    v = np.empty((n, 3))
    for i in range(3):
        # x = (p - c_i) / |p - c_i|, y = u_i made orthogonal to x, z = x × y, and the
        # quaternion of (x y z) (Shepperd's method, as quaternion_from_matrix); v . u by
        # numpy's matmul between the two kernels, as before them (the same bits)
        leg_directions(p_k, rho, i, v)
        leg_quaternions(v, v @ axes[i], axes[i], i, out)
    return out


def kappa_colors(kappa: np.ndarray, kappa_max: float) -> np.ndarray:
    """(n,) condition numbers -> (n, 4) RGBA in [0, 1].

    Green at kappa = 1, yellow half-way, red at ``kappa_max``; magenta above the
    limit; grey where kappa is undefined (unreachable).
    """
    kappa = np.asarray(kappa, dtype=np.float64)
    f = np.clip((kappa - 1.0) / max(kappa_max - 1.0, 1e-12), 0.0, 1.0)
    rgba = np.empty((len(kappa), 4))
    rgba[:, 0] = np.clip(2 * f, 0, 1)
    rgba[:, 1] = np.clip(2 * (1 - f), 0, 1) * 0.8
    rgba[:, 2] = 0.1
    rgba[:, 3] = 1.0
    over = kappa > kappa_max
    rgba[over] = (0.85, 0.0, 0.85, 1.0)
    bad = ~np.isfinite(kappa)
    rgba[bad] = (0.5, 0.5, 0.5, 1.0)
    return rgba


def _pose(x=0.0, y=0.0, z=0.0):
    return {"position": {"x": x, "y": y, "z": z}, "orientation": dict(_IDENTITY)}


def _color(r, g, b, a=1.0):
    return {"r": r, "g": g, "b": b, "a": a}


def _entity(eid: str, frame: str, *, frame_locked=False, metadata=(), cubes=(), spheres=(),
            lines=(), models=()):
    return {
        "timestamp": dict(_ZERO_TIME), "frame_id": frame, "id": eid,
        "lifetime": dict(_ZERO_TIME), "frame_locked": frame_locked,
        "metadata": [{"key": k, "value": v} for k, v in metadata],
        "arrows": [], "cubes": list(cubes), "spheres": list(spheres), "cylinders": [],
        "lines": list(lines), "triangles": [], "texts": [], "models": list(models),
    }


def _model(glb: bytes):
    """A ``foxglove.ModelPrimitive`` embedding a GLB file (bytes are base64 in JSON)."""
    return {"pose": _pose(), "scale": {"x": 1.0, "y": 1.0, "z": 1.0},
            "color": _color(1.0, 1.0, 1.0), "override_color": False, "url": "",
            "media_type": "model/gltf-binary", "data": base64.b64encode(glb).decode("ascii")}


def _line(kind: int, points, color, thickness=0.002, colors=None):
    return {"type": kind, "pose": _pose(), "thickness": thickness, "scale_invariant": False,
            "points": [{"x": float(p[0]), "y": float(p[1]), "z": float(p[2])} for p in points],
            "color": color, "colors": colors or [], "indices": []}


def _scene(entities) -> bytes:
    return json.dumps({"deletions": [], "entities": list(entities)}, separators=(",", ":")).encode()


_POINT = Template(['{"x":', Hole("f"), ',"y":', Hole("f"), ',"z":', Hole("f"), '},'])
_COLOR = Template(['{"r":', Hole("f"), ',"g":', Hole("f"), ',"b":', Hole("f"), ',"a":', Hole("f"), '},'])


def toolpath_scene(p_k: np.ndarray, kappa: np.ndarray, kappa_max: float, *, thickness_m=0.0015) -> bytes:
    """``foxglove.SceneUpdate`` JSON: the toolpath as one line strip coloured by kappa.

    p_k : (n, 3) mm in K; kappa : (n,).  The points array is rendered in bulk
    (a toolpath may have 10^5 points).
    """
    pts = _POINT.render([p_k[:, 0] * M_PER_MM, p_k[:, 1] * M_PER_MM, p_k[:, 2] * M_PER_MM])
    rgba = kappa_colors(kappa, kappa_max)
    cols = _COLOR.render([rgba[:, 0], rgba[:, 1], rgba[:, 2], rgba[:, 3]])
    points_json = pts.tobytes()[:-1] if len(pts) else b""
    colors_json = cols.tobytes()[:-1] if len(cols) else b""
    text = toolpath_placeholder(kappa_max, thickness_m=thickness_m)
    # splice the bulk arrays into the (otherwise json.dumps-built) message
    text = text.replace(b'"points":[]', b'"points":[' + points_json + b"]", 1)
    text = text.replace(b'"colors":[]', b'"colors":[' + colors_json + b"]", 1)
    return text


def toolpath_placeholder(kappa_max: float, *, thickness_m=0.0015) -> bytes:
    """The toolpath scene's JSON without its points and colours (``"points":[]``,
    ``"colors":[]``), which both encodings fill in bulk."""
    placeholder = _entity("toolpath", "K", metadata=[
        ("colour", f"kappa: green 1, yellow {(1 + kappa_max) / 2:g}, red {kappa_max:g} (limit), "
                   "magenta above the limit, grey unreachable"),
        ("units", "m, frame K")],
        lines=[_line(0, [], _color(0.2, 0.6, 1.0), thickness=thickness_m, colors=[])])
    return _scene([placeholder])


def workspace_scene(box_mm: np.ndarray) -> bytes:
    """``foxglove.SceneUpdate`` JSON: the prescribed cube (translucent box and its 12 edges), in K.

    box_mm : (2, 3) lower and upper corner, mm in K.
    """
    lo, hi = np.asarray(box_mm, dtype=float) * M_PER_MM
    centre, size = (lo + hi) / 2, hi - lo
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    edges = []
    for a in range(8):
        for b in range(a + 1, 8):
            if bin(a ^ b).count("1") == 1:  # corners differing in one coordinate
                edges += [corners[a], corners[b]]
    cube = {"pose": _pose(*centre), "size": {"x": size[0], "y": size[1], "z": size[2]},
            "color": _color(0.3, 0.6, 1.0, 0.08)}
    ent = _entity("prescribed_workspace", "K", cubes=[cube],
                  lines=[_line(2, edges, _color(0.3, 0.6, 1.0, 0.9), thickness=0.001)],
                  metadata=[("lower_corner_mm", json.dumps((lo / M_PER_MM).round(6).tolist())),
                            ("upper_corner_mm", json.dumps((hi / M_PER_MM).round(6).tolist()))])
    return _scene([ent])


def machine_scene(leg_length_mm: float, stroke_mm: np.ndarray, models=None) -> bytes:
    """``foxglove.SceneUpdate`` JSON: rails (static, in K) and the moving parts (frame-locked).

    ``models`` (``{entity id: (frame_id, glb bytes)}``, from
    :func:`orthopost.geometry.machine_model.machine_parts`) adds each part's mesh as a
    ``ModelPrimitive`` to the entity of the same id, beside its simple primitives.
    """
    models = models or {}

    def mesh(eid):
        return [_model(models[eid][1])] if eid in models else []

    L = leg_length_mm * M_PER_MM
    lo, hi = np.asarray(stroke_mm, dtype=float) * M_PER_MM
    eye = np.eye(3)
    rails = []
    for i in range(3):
        rails += [eye[i] * lo[i], eye[i] * hi[i]]
    ents = [_entity("rails", "K", lines=[_line(2, rails, _color(0.6, 0.6, 0.6), thickness=0.004)],
                    models=mesh("rails"))]
    for i in range(1, 4):
        ents.append(_entity(f"carriage_{i}", f"carriage_{i}", frame_locked=True, cubes=[{
            "pose": _pose(), "size": {"x": 0.04, "y": 0.04, "z": 0.04}, "color": _color(0.9, 0.5, 0.1)}],
            models=mesh(f"carriage_{i}")))
        ents.append(_entity(f"leg_{i}", f"leg_{i}", frame_locked=True, lines=[
            _line(0, [(0, 0, 0), (L, 0, 0)], _color(0.85, 0.85, 0.9), thickness=0.006)],
            models=mesh(f"leg_{i}")))
    ents.append(_entity("platform", "platform", frame_locked=True, spheres=[{
        "pose": _pose(), "size": {"x": 0.02, "y": 0.02, "z": 0.02}, "color": _color(1.0, 1.0, 1.0)}],
        models=mesh("platform")))
    return _scene(ents)


def static_transforms(rotation: np.ndarray, origin_mm: np.ndarray) -> bytes:
    """``foxglove.FrameTransforms`` JSON: the machine (G-code) frame in K, published once at t = 0."""
    R = np.asarray(rotation, dtype=float).T  # columns: machine axes in K
    q = quaternion_from_matrix(R[None])[0]
    o = np.asarray(origin_mm, dtype=float) * M_PER_MM
    tf = {"timestamp": dict(_ZERO_TIME), "parent_frame_id": "K", "child_frame_id": "machine",
          "translation": {"x": o[0], "y": o[1], "z": o[2]},
          "rotation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}}
    return json.dumps({"transforms": [tf]}, separators=(",", ":")).encode()


def transforms_template() -> Template:
    """The per-sample ``foxglove.FrameTransforms`` template.

    Holes, in order: for each of the 7 transforms (platform, carriage_1..3,
    leg_1..3) its timestamp sec, nsec, then platform x y z, carriage_i
    rho_i, leg_i quaternion x y z w -- see :func:`transforms_columns`.
    """
    parts: list = ['{"transforms":[']

    def tf(parent, child, translation, rotation):
        parts.extend(['{"timestamp":{"sec":', Hole("i", 10), ',"nsec":', Hole("i", 9),
                      f'}},"parent_frame_id":"{parent}","child_frame_id":"{child}","translation":'])
        parts.extend(translation)
        parts.append(',"rotation":')
        parts.extend(rotation)
        parts.append("}")

    ident = ['{"x":0,"y":0,"z":0,"w":1}']
    zero = ['{"x":0,"y":0,"z":0}']
    xyz = ['{"x":', Hole("f"), ',"y":', Hole("f"), ',"z":', Hole("f"), "}"]
    tf("K", "platform", xyz, ident)
    for i in range(3):
        trans = ['{"x":', Hole("f") if i == 0 else "0", ',"y":', Hole("f") if i == 1 else "0",
                 ',"z":', Hole("f") if i == 2 else "0", "}"]
        parts.append(",")
        tf("K", f"carriage_{i + 1}", trans, ident)
    for i in range(3):
        parts.append(",")
        tf(f"carriage_{i + 1}", f"leg_{i + 1}", zero,
           ['{"x":', Hole("f"), ',"y":', Hole("f"), ',"z":', Hole("f"), ',"w":', Hole("f"), "}"])
    parts.append("]}")
    return Template(parts)


def transforms_columns(ns: np.ndarray, p_k: np.ndarray, rho: np.ndarray, quats: np.ndarray) -> list:
    """Columns for :func:`transforms_template` (ns (n,) int64; p_k, rho (n, 3) mm; quats (n, 3, 4))."""
    sec, nsec = np.divmod(ns, 1_000_000_000)
    cols = []
    cols += [sec, nsec, *(p_k[:, k] * M_PER_MM for k in range(3))]
    for i in range(3):
        cols += [sec, nsec, rho[:, i] * M_PER_MM]
    for i in range(3):
        cols += [sec, nsec, *(quats[:, i, k] for k in range(4))]
    return cols


def log_message(ns: int, level: int, message: str, name: str, file: str, line: int) -> bytes:
    """``foxglove.Log`` JSON."""
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return json.dumps({"timestamp": {"sec": sec, "nsec": nsec}, "level": level, "message": message,
                       "name": name, "file": file, "line": int(line)},
                      separators=(",", ":")).encode()
