"""The machine as GLB: a valid glTF binary whose parts sit where the kinematics puts them."""

import io
import json
import struct

import numpy as np
import pytest

trimesh = pytest.importorskip("trimesh")

from orthopost.geometry.machine_model import MEDIA_TYPE, machine_glb
from orthopost.machine import default_machine


def _gltf_json(data: bytes) -> dict:
    # GLB layout (Khronos glTF 2.0 spec): 12-byte header, then a JSON chunk
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    assert magic == b"glTF" and version == 2 and length == len(data)
    chunk_len, chunk_type = struct.unpack_from("<II", data, 12)
    assert chunk_type == 0x4E4F534A  # "JSON"
    return json.loads(data[20:20 + chunk_len])


def test_glb_is_a_gltf_binary_with_named_parts():
    data = machine_glb(default_machine())
    doc = _gltf_json(data)
    names = {n.get("name") for n in doc["nodes"]}
    want = {"rail 1", "rail 2", "rail 3", "carriage 1", "carriage 2", "carriage 3", "platform", "tool",
            *(f"bar {i}{s}" for i in (1, 2, 3) for s in "ab")}
    assert want <= names
    assert MEDIA_TYPE == "model/gltf-binary"


def test_parts_follow_the_pose_in_metres():
    m = default_machine()
    pose = np.array([20.0, -30.0, 10.0])  # K, mm (GLB stores float32: compare to 1 um)
    scene = trimesh.load(io.BytesIO(machine_glb(m, pose)), file_type="glb")
    L = m.L
    x, y, z = pose
    rho = pose + np.sqrt(L * L - np.array([y * y + z * z, x * x + z * z, x * x + y * y]))  # DESIGN.md IK
    size = np.array(m.body.carriage_size)
    for i in range(3):
        b = scene.geometry[f"carriage {i + 1}"]
        T, _ = scene.graph[f"carriage {i + 1}"]
        v = trimesh.transform_points(b.vertices, T)
        centre = v.mean(axis=0)
        want = np.zeros(3)
        want[i] = rho[i]
        assert centre == pytest.approx(want * 1e-3, abs=1e-6)
        assert np.ptp(v[:, i]) == pytest.approx(size[0] * 1e-3, abs=1e-6)
    T, _ = scene.graph["tool"]
    tool = trimesh.transform_points(scene.geometry["tool"].vertices, T)
    # tip tool_length below the platform point along machine Z (= K z here)
    assert tool[:, 2].min() == pytest.approx((z - m.body.tool_length) * 1e-3, abs=1e-6)
    assert tool[:, 2].max() == pytest.approx(z * 1e-3, abs=1e-6)


def test_machine_frame_shifts_by_the_frame_origin():
    m = default_machine()
    k = trimesh.load(io.BytesIO(machine_glb(m)), file_type="glb").bounds
    mach = trimesh.load(io.BytesIO(machine_glb(m, frame="machine")), file_type="glb").bounds
    assert mach - k == pytest.approx(np.tile(-m.origin * 1e-3, (2, 1)), abs=1e-6)


def test_unreachable_pose_is_refused():
    with pytest.raises(ValueError):
        machine_glb(default_machine(), (400.0, 400.0, 0.0))


def test_parts_sit_in_the_trace_frames():
    from orthopost.geometry.machine_model import machine_parts

    m = default_machine()
    parts = machine_parts(m)
    assert {k: f for k, (f, _) in parts.items()} == {
        "rails": "K", "platform": "platform",
        **{f"carriage_{i}": f"carriage_{i}" for i in (1, 2, 3)}, **{f"leg_{i}": f"leg_{i}" for i in (1, 2, 3)}}
    leg = trimesh.load(io.BytesIO(parts["leg_1"][1]), file_type="glb").bounds
    r, half_d = m.body.bar_radius * 1e-3, m.geometry.parallelogram_spacing / 2 * 1e-3
    assert leg == pytest.approx(np.array([[0, -half_d - r, -r], [m.L * 1e-3, half_d + r, r]]), abs=1e-6)
    car = trimesh.load(io.BytesIO(parts["carriage_2"][1]), file_type="glb").bounds
    size = np.array(m.body.carriage_size) * 1e-3  # along e_2 (y), u_2 (z), e_2 x u_2 (x)
    assert car == pytest.approx(np.array([-size[[2, 0, 1]] / 2, size[[2, 0, 1]] / 2]), abs=1e-6)
