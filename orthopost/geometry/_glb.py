"""Boxes, cylinders and a GLB writer in plain numpy, for :func:`.machine_model.machine_parts`.

Importing trimesh (and the scipy it loads) cost ~0.9 CPU-s at the close of
every trace, for a dozen boxes and cylinders.  This module makes the same
meshes and writes the same GLB bytes as the trimesh 4.x/5.x path it replaced
(``trimesh.creation.box`` / ``cylinder`` with ``sections=24``, ``apply_transform``,
``Scene.export(file_type="glb")`` of meshes with one constant face colour): the
same floating-point operations in the same order (4x4 products by ``np.dot``
on homogeneous points, the cylinder's axis rotation from ``np.linalg.svd``,
vertices merged at 1e-8 mm keeping the first of each group), and the same
glTF JSON (members in the same order, accessors and buffer views shared
between identical arrays).  ``tests/geometry/test_glb.py`` compares the bytes
with trimesh's for several machines.

Meshes are ``(vertices (n, 3) float64, faces (m, 3) int64, metadata dict)``.
"""

from __future__ import annotations

import json

import numpy as np

#: the unit cube's corners and triangles, in trimesh's order (its ``box`` resource)
_BOX_VERTICES = np.array([[0, 0, 0], [0, 0, 1], [0, 1, 0], [0, 1, 1],
                          [1, 0, 0], [1, 0, 1], [1, 1, 0], [1, 1, 1]], dtype=np.float64)
_BOX_FACES = np.array([[1, 3, 0], [4, 1, 0], [0, 3, 2], [2, 4, 0], [1, 7, 3], [5, 1, 4],
                       [5, 7, 1], [3, 7, 2], [6, 4, 2], [2, 7, 6], [6, 5, 4], [7, 5, 6]], dtype=np.int64)
_MERGE = 1e-8  # merge tolerance; vertices are merged on round(v * 1e8)
_DIGITS = 8
_GL_TRIANGLES = 4


def transform_points(points, matrix):
    """``points`` (n, 3) float64 by the homogeneous ``matrix`` (4, 4): (n, 3) float64
    (a copy, unchanged, when the matrix is the identity to 1e-8)."""
    points = np.asarray(points, dtype=np.float64)
    matrix = np.asarray(matrix, dtype=np.float64)
    if np.abs(matrix - np.eye(4)).max() < 1e-8:
        return np.ascontiguousarray(points.copy())
    stack = np.column_stack((points, np.ones(len(points))))
    return np.dot(matrix, stack.T).T[:, :3]


def apply_transform(mesh, matrix):
    """The mesh moved by ``matrix`` (4, 4): faces reversed when it flips orientation."""
    verts, faces, meta = mesh
    matrix = np.asarray(matrix, dtype=np.float64)
    if np.all(np.abs(matrix - np.eye(4)) < 1e-8):
        return mesh
    new = transform_points(verts, matrix)
    has_rotation = not np.all(np.abs(matrix[:3, :3] - np.eye(3)) < 1e-6)
    if has_rotation and np.linalg.det(matrix[:3, :3]) < 0.0:
        faces = np.ascontiguousarray(np.fliplr(faces))
    return new, faces, meta


def translate(mesh, offset):
    """The mesh translated by ``offset`` (3,)."""
    M = np.eye(4)
    M[:3, 3] = np.asarray(offset, dtype=np.float64)
    return apply_transform(mesh, M)


def box(extents, transform=None):
    """A box of edge lengths ``extents`` (3,) centred on the origin, then moved by
    ``transform`` (4, 4) if given."""
    extents = np.asarray(extents, dtype=np.float64)
    verts = _BOX_VERTICES.copy()
    verts -= 0.5
    verts *= extents
    mesh = (verts, _BOX_FACES.copy(), {"shape": "box", "extents": extents})
    return mesh if transform is None else apply_transform(mesh, transform)


def _align_z(vector):
    """(4, 4) rotation taking +z to the direction of ``vector`` (3,) (the left singular
    vectors of both, each made right-handed)."""
    a = np.array([0.0, 0.0, 1.0])
    b = np.array(vector, dtype=np.float64)
    au = np.linalg.svd(a.reshape((-1, 1)))[0]
    bu = np.linalg.svd(b.reshape((-1, 1)))[0]
    if np.linalg.det(au) < 0:
        au[:, -1] *= -1.0
    if np.linalg.det(bu) < 0:
        bu[:, -1] *= -1.0
    matrix = np.eye(4)
    matrix[:3, :3] = bu.dot(au.T)
    return matrix


def _merge(verts, faces):
    """Vertices equal after rounding to 1e-8 merged (the first of each kept, in order of
    first use); unreferenced vertices dropped."""
    referenced = np.zeros(len(verts), dtype=bool)
    referenced[faces] = True
    keys = (verts * (10 ** _DIGITS)).round().astype(np.int64)[referenced]
    _, first, inv = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    inverse = np.zeros(len(verts), dtype=np.int64)
    inverse[referenced] = rank[inv.reshape(-1)]
    mask = np.nonzero(referenced)[0][first[order]]
    return verts[mask].copy(), inverse[faces]


def cylinder(a, b, radius, sections=24):
    """A closed cylinder of ``radius`` whose axis runs from ``a`` to ``b`` (3,), mm,
    with ``sections`` wedges (2 + 2 sections vertices, 4 sections triangles)."""
    segment = np.asarray(np.stack((a, b)), dtype=np.float64)
    vector = segment[1] - segment[0]
    height = np.linalg.norm(vector)
    midpoint = segment[0] + (vector * 0.5)
    translation = np.eye(4)
    translation[:3, 3] = midpoint
    transform = np.dot(translation, _align_z(vector))

    half = abs(float(height)) / 2.0
    profile = np.array([[0, -half], [radius, -half], [radius, half], [0, half]], dtype=np.float64)
    theta = np.linspace(0, np.pi * 2.0, sections + 1)
    points = np.column_stack((np.cos(theta), np.sin(theta)))
    per = len(profile)
    r, h = profile[:, 0], profile[:, 1]
    verts = np.column_stack((np.tile(points, (1, per)).reshape((-1, 2)) * np.tile(r, len(points)).reshape((-1, 1)),
                             np.tile(h, len(points))))
    verts = verts[:-per]  # closed: the last ring is the first
    slices = len(theta) - 1
    quad = np.array([0, per, 1, 1, per, per + 1])
    single = np.tile(quad, per - 1).reshape((-1, 3))
    single += np.tile(np.arange(per - 1), (2, 1)).T.reshape((-1, 1))
    tri = verts[single]
    area = np.sqrt((np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]) ** 2).sum(axis=1)) / 2.0
    single = single[area > _MERGE]
    offset = np.tile(np.arange(slices) * per, (len(single), 1)).T.reshape((-1, 1))
    stacked = np.tile(single.ravel(), slices).reshape((-1, 3))
    faces = (stacked + offset) % len(verts)
    verts = transform_points(verts, transform)
    if np.linalg.det(transform[:3, :3]) < 0.0:
        faces = np.ascontiguousarray(np.fliplr(faces))
    verts, faces = _merge(verts, faces)
    meta = {"shape": "cylinder", "height": height, "radius": radius, "processed": True}
    return verts, faces, meta


def _jsonable(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(type(obj).__name__)


def glb(meshes) -> bytes:
    """GLB bytes of ``meshes``: a list of ``(name, (vertices, faces, metadata), rgba)``,
    one node each (identity transform), vertex colours the constant ``rgba`` (4,) uint8.

    Vertices are written as float32, faces as uint32; identical arrays share one buffer
    view and, with the same attributes, one accessor.
    """
    accessors: dict = {}
    buffers: dict = {}

    def append(blob, data):
        raw = data.tobytes()
        if raw not in buffers:
            buffers[raw] = raw + bytes((-len(raw)) % 4)
        blob["bufferView"] = list(buffers).index(raw)
        key = (tuple(blob.items()), raw)
        if key in accessors:
            return list(accessors).index(key)
        dtype = data.dtype
        if blob["type"] == "SCALAR":
            blob["count"] = int(np.prod(data.shape))
            blob["max"] = np.array([data.max()], dtype=dtype).tolist()
            blob["min"] = np.array([data.min()], dtype=dtype).tolist()
        else:
            resh = data.reshape((-1, 3 if blob["type"] == "VEC3" else 4))
            blob["count"] = len(resh)
            blob["max"] = resh.max(axis=0).astype(dtype).tolist()
            blob["min"] = resh.min(axis=0).astype(dtype).tolist()
        accessors[key] = blob
        return len(accessors) - 1

    out_meshes = []
    for name, (verts, faces, meta), rgba in meshes:
        i_face = append({"componentType": 5125, "type": "SCALAR"}, faces.astype(np.uint32))
        i_vert = append({"componentType": 5126, "type": "VEC3", "byteOffset": 0}, verts.astype(np.float32))
        extras = json.loads(json.dumps(meta, default=_jsonable))
        colors = np.tile(np.asarray(rgba, dtype=np.uint8), (len(verts), 1))
        i_col = append({"componentType": 5121, "normalized": True, "type": "VEC4", "byteOffset": 0}, colors)
        out_meshes.append({"name": name, "extras": extras, "primitives": [
            {"attributes": {"POSITION": i_vert, "COLOR_0": i_col}, "indices": i_face, "mode": _GL_TRIANGLES}]})
    tree = {"scene": 0, "scenes": [{"nodes": list(range(len(meshes)))}],
            "asset": {"version": "2.0", "generator": "https://github.com/mikedh/trimesh"},
            "accessors": list(accessors.values()), "meshes": out_meshes,
            "nodes": [{"name": name, "mesh": k} for k, (name, _, _) in enumerate(meshes)]}
    data = b"".join(buffers.values())
    if data:
        views, pos = [], 0
        for item in buffers.values():
            views.append({"buffer": 0, "byteOffset": pos, "byteLength": len(item)})
            pos += len(item)
        tree["buffers"] = [{"byteLength": len(data)}]
        tree["bufferViews"] = views
    content = json.dumps(tree, separators=(",", ":"), default=_jsonable)
    content += (4 - ((len(content) + 20) % 4)) * " "
    content = content.encode("utf-8")
    header = np.array([0x46546C67, 2, len(content) + len(data) + 28, len(content), 0x4E4F534A],
                      dtype="<u4").tobytes()
    return b"".join([header, content, np.array([len(data), 0x004E4942], dtype="<u4").tobytes(), data])
