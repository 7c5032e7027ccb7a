"""The MCAP trace, read back by readers nobody here wrote (ORACLES.md §2).

* every message validates against the JSON Schema stored in its own channel;
* Foxglove's well-known messages carry exactly the fields of Foxglove's docs
  (the lists below are written from docs.foxglove.dev, independently of the writer);
* the Python ``mcap`` reader (CRCs checked) and npm ``@mcap/core`` under Node read
  the file with the same counts;
* values round-trip: rho, psi, kappa read back equal the Result's arrays at the
  kept samples, to the writer's documented 10 significant digits.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
import math
import shutil
import struct
import subprocess
import zlib
from pathlib import Path
from types import SimpleNamespace

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from orthopost.checks import run_checks
from orthopost.densify import densify
from orthopost.gcode.toolpath import SegmentKind, Source, toolpath_from_records
from orthopost.kinematics import evaluate
from orthopost.machine import default_machine
from orthopost.outputs.atomic import OutputRefused
from orthopost.outputs import trace as _trace
from orthopost.outputs.trace import DEFAULT_RATE_HZ, TOPICS, decimate
from orthopost.timing.constant_feed import constant_feed

NODE_DIR = Path(__file__).resolve().parents[1] / "node"
RTOL = 1e-9  # the writer's 10 significant digits round to 5e-10 relative


def write_trace(*args, **kw):
    """``trace.write_trace`` in the JSON encoding: these tests read the JSON trace (the
    protobuf encoding, the default, has tests/outputs/test_trace_proto.py)."""
    kw.setdefault("encoding", "json")
    return _trace.write_trace(*args, **kw)


class TraceWriter(_trace.TraceWriter):
    """``trace.TraceWriter`` in the JSON encoding (see :func:`write_trace`)."""

    def __init__(self, *args, **kw):
        kw.setdefault("encoding", "json")
        super().__init__(*args, **kw)


def kept_at(t, rate_hz, must=()):
    """The decimation rule of docs/trace.md written out: the first sample of every
    interval [k/rate, (k+1)/rate) of planned time, the last sample, and ``must``."""
    kept, prev = set(), None
    for i, ti in enumerate(np.asarray(t, dtype=float).tolist()):
        k = math.floor(ti * rate_hz)
        if k != prev:
            kept.add(i)
        prev = k
    kept.add(len(t) - 1)
    kept.update(m for m in must if m is not None)
    return np.array(sorted(kept), dtype=np.int64)

# -- Foxglove's documented fields (docs.foxglove.dev, "Message schemas") ------------
TIME = {"sec", "nsec"}
VECTOR3 = POINT3 = {"x", "y", "z"}
QUATERNION = {"x", "y", "z", "w"}
POSE = {"position", "orientation"}
COLOR = {"r", "g", "b", "a"}
LOG = {"timestamp", "level", "message", "name", "file", "line"}
SCENE_UPDATE = {"deletions", "entities"}
SCENE_ENTITY = {"timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata", "arrows",
                "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"}
KEY_VALUE = {"key", "value"}
LINE_PRIMITIVE = {"type", "pose", "thickness", "scale_invariant", "points", "color", "colors", "indices"}
CUBE_PRIMITIVE = {"pose", "size", "color"}
SPHERE_PRIMITIVE = {"pose", "size", "color"}
MODEL_PRIMITIVE = {"pose", "scale", "color", "override_color", "url", "media_type", "data"}


def _check_glb(data_b64: str, entity: str) -> None:
    """An embedded model (bytes as base64, as Foxglove's JSON encoding wants) is a GLB
    file that trimesh reads back as a non-empty mesh."""
    import base64
    import io

    import trimesh

    raw = base64.b64decode(data_b64, validate=True)
    assert raw[:4] == b"glTF", entity  # the GLB magic
    loaded = trimesh.load(io.BytesIO(raw), file_type="glb", force="scene")
    assert sum(len(g.vertices) for g in loaded.geometry.values()) > 0, entity
FRAME_TRANSFORMS = {"transforms"}
FRAME_TRANSFORM = {"timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"}
LOG_LEVELS = {0, 1, 2, 3, 4, 5}  # UNKNOWN DEBUG INFO WARNING ERROR FATAL
LINE_TYPES = {0, 1, 2}  # LINE_STRIP LINE_LOOP LINE_LIST


def _line(a, b, feed, line, kind=SegmentKind.LINE):
    return {"kind": int(kind), "start": a, "end": b, "feed": feed if kind == SegmentKind.LINE else np.nan,
            "line": line}


def make_result(records, text="(synthetic)\n", machine=None, name="prog.ngc"):
    """A Result built stage by stage like the pipeline: densify, kinematics, constant feed, checks."""
    machine = machine or default_machine()
    src = Source(name, hashlib.sha256(text.encode()).hexdigest(), text.count("\n"), text)
    tp = toolpath_from_records(records, src)
    smp = densify(tp, 0.5, 1e-3)
    jt = evaluate(smp, machine)
    plan = constant_feed(tp, smp, jt, machine)
    checks = run_checks(tp, smp, jt, plan, machine)
    diags = [d for c in checks for d in c.diagnostics]
    diags = [d if d.worst_sample is None or d.time is not None else d.with_(time=float(plan.t[d.worst_sample]))
             for d in diags]
    return SimpleNamespace(source=src, machine=machine, options=SimpleNamespace(max_step=0.5),
                           toolpath=tp, samples=smp, joints=jt, plan=plan, checks=checks,
                           diagnostics=tuple(diags))


@pytest.fixture(scope="module")
def result():
    """Rapid in, feed moves inside the cube, one move out of the workspace (diagnostics), rapid out."""
    recs = [
        _line((0, 0, 0), (-50, -40, 30), np.nan, 2, SegmentKind.RAPID),
        _line((-50, -40, 30), (60, -40, 30), 3000.0, 3),
        _line((60, -40, 30), (60, 50, -20), 1500.0, 4),
        _line((60, 50, -20), (160, 50, -20), 6000.0, 5),   # leaves the prescribed cube
        _line((160, 50, -20), (0, 0, 0), np.nan, 6, SegmentKind.RAPID),
    ]
    text = "".join(f"(block {k})\n" for k in range(1, 8))
    r = make_result(recs, text)
    assert r.diagnostics, "the fixture must produce diagnostics (a move leaves the workspace)"
    return r


@pytest.fixture(scope="module")
def trace(result, tmp_path_factory):
    path = tmp_path_factory.mktemp("trace") / "t.mcap"
    summary = write_trace(path, result, report_json=b'{"report": true}')
    return path, summary


def _messages(path):
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for schema, channel, msg in reader.iter_messages():  # log-time order, by the indexes
            yield schema, channel, msg


def _foxglove_readable(schema: dict, where: str) -> None:
    """What Foxglove's JSON Schema reader (mcap-support parseJsonSchema) accepts: every
    object has "type": "object" and properties; each field one type string among boolean,
    string, number, integer, object, array (no type lists, no null); enums as oneOf of
    numeric consts; arrays with a typed item; strings encoded only as base64."""
    assert schema.get("type") == "object" and isinstance(schema.get("properties"), dict), where
    for name, field in schema["properties"].items():
        here = f"{where}.{name}"
        if "oneOf" in field:
            assert all(isinstance(alt.get("const"), int) for alt in field["oneOf"]), here
            continue
        assert field.get("type") in ("boolean", "string", "number", "integer", "object", "array"), here
        if field["type"] == "string":
            assert field.get("contentEncoding") in (None, "base64"), here
        elif field["type"] == "object":
            _foxglove_readable(field, here)
        elif field["type"] == "array":
            item = field["items"]
            assert item.get("type") in ("boolean", "string", "number", "integer", "object"), here
            if item["type"] == "object":
                _foxglove_readable(item, here + "[]")


def test_every_channel_schema_is_one_foxglove_can_read(trace):
    with open(trace[0], "rb") as f:
        schemas = make_reader(f).get_summary().schemas.values()
    assert len(schemas) == 7
    for sch in schemas:
        _foxglove_readable(json.loads(sch.data), sch.name)


def test_unreachable_samples_leave_their_values_out_and_still_validate(tmp_path):
    # a move far outside the workspace: legs cannot reach, the kinematic values are NaN
    r = make_result([_line((0, 0, 0), (0, 0, 0.001), 600.0, 1), _line((0, 0, 0.001), (400, 0, 0), 6000.0, 2)])
    assert not r.joints.reachable.all()
    path = tmp_path / "u.mcap"
    write_trace(path, r)
    absent = 0
    for schema, ch, msg in _messages(path):
        d = json.loads(msg.data)
        jsonschema.validate(d, json.loads(schema.data))
        assert b"null" not in msg.data
        if ch.topic == "/conditioning" and not r.joints.reachable[d["sample"]]:
            assert "kappa" not in d and "psi_1" not in d and {"t", "sample", "line"} <= set(d)
            absent += 1
    assert absent > 0


def test_every_message_validates_against_its_channels_schema(trace):
    path, _ = trace
    validators = {}
    n = 0
    for schema, channel, msg in _messages(path):
        assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
        if schema.id not in validators:
            spec = json.loads(schema.data)
            jsonschema.Draft202012Validator.check_schema(spec)
            validators[schema.id] = jsonschema.Draft202012Validator(spec)
        validators[schema.id].validate(json.loads(msg.data))
        n += 1
    assert n > 100


def _keys(obj, expected, what):
    assert set(obj) == expected, f"{what}: {sorted(set(obj) ^ expected)}"


def _check_time(t, what):
    _keys(t, TIME, what)
    assert isinstance(t["sec"], int) and isinstance(t["nsec"], int) and 0 <= t["nsec"] < 10**9


def _check_pose(p, what):
    _keys(p, POSE, what)
    _keys(p["position"], VECTOR3, what + ".position")
    _keys(p["orientation"], QUATERNION, what + ".orientation")


def test_foxglove_messages_carry_exactly_the_documented_fields(trace):
    path, _ = trace
    seen = set()
    for schema, channel, msg in _messages(path):
        data = json.loads(msg.data)
        if schema.name == "foxglove.Log":
            _keys(data, LOG, "Log")
            _check_time(data["timestamp"], "Log.timestamp")
            assert data["level"] in LOG_LEVELS and isinstance(data["line"], int) and data["line"] >= 0
            assert data["timestamp"]["sec"] * 10**9 + data["timestamp"]["nsec"] == msg.log_time
        elif schema.name == "foxglove.SceneUpdate":
            _keys(data, SCENE_UPDATE, "SceneUpdate")
            for e in data["entities"]:
                _keys(e, SCENE_ENTITY, "SceneEntity")
                _check_time(e["timestamp"], "SceneEntity.timestamp")
                _check_time(e["lifetime"], "SceneEntity.lifetime")
                for kv in e["metadata"]:
                    _keys(kv, KEY_VALUE, "KeyValuePair")
                for ln in e["lines"]:
                    _keys(ln, LINE_PRIMITIVE, "LinePrimitive")
                    assert ln["type"] in LINE_TYPES
                    _check_pose(ln["pose"], "LinePrimitive.pose")
                    _keys(ln["color"], COLOR, "LinePrimitive.color")
                    for p in ln["points"]:
                        _keys(p, POINT3, "Point3")
                    for c in ln["colors"]:
                        _keys(c, COLOR, "Color")
                    assert not ln["colors"] or len(ln["colors"]) == len(ln["points"])
                for cube in e["cubes"]:
                    _keys(cube, CUBE_PRIMITIVE, "CubePrimitive")
                    _check_pose(cube["pose"], "CubePrimitive.pose")
                    _keys(cube["size"], VECTOR3, "CubePrimitive.size")
                    _keys(cube["color"], COLOR, "CubePrimitive.color")
                for sph in e["spheres"]:
                    _keys(sph, SPHERE_PRIMITIVE, "SpherePrimitive")
                for model in e["models"]:
                    _keys(model, MODEL_PRIMITIVE, "ModelPrimitive")
                    _check_pose(model["pose"], "ModelPrimitive.pose")
                    _keys(model["scale"], VECTOR3, "ModelPrimitive.scale")
                    _keys(model["color"], COLOR, "ModelPrimitive.color")
                    assert model["media_type"] == "model/gltf-binary" and model["url"] == ""
                    _check_glb(model["data"], e["id"])
                for other in ("arrows", "cylinders", "triangles", "texts"):
                    assert e[other] == []
        elif schema.name == "foxglove.FrameTransforms":
            _keys(data, FRAME_TRANSFORMS, "FrameTransforms")
            for tf in data["transforms"]:
                _keys(tf, FRAME_TRANSFORM, "FrameTransform")
                _check_time(tf["timestamp"], "FrameTransform.timestamp")
                assert tf["timestamp"]["sec"] * 10**9 + tf["timestamp"]["nsec"] == msg.log_time
                _keys(tf["translation"], VECTOR3, "FrameTransform.translation")
                _keys(tf["rotation"], QUATERNION, "FrameTransform.rotation")
                q = np.array([tf["rotation"][k] for k in "xyzw"])
                assert abs(np.linalg.norm(q) - 1) < 1e-8
        else:
            continue
        seen.add(schema.name)
    assert seen == {"foxglove.Log", "foxglove.SceneUpdate", "foxglove.FrameTransforms"}


def test_python_reader_counts_crcs_and_time_order(trace, result):
    path, summary = trace
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        s = reader.get_summary()
        topics = {c.id: c.topic for c in s.channels.values()}
        counts = dict.fromkeys(topics.values(), 0)
        last = -1
        for _, channel, msg in reader.iter_messages():  # log-time order, through the indexes
            counts[channel.topic] += 1
            assert msg.log_time >= last, "log times must never decrease in log-time order"
            last = msg.log_time
        atts = {a.name: a.data for a in reader.iter_attachments()}
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert s.statistics.message_count == sum(counts.values()) == summary.message_count
    assert {topics[c]: n for c, n in s.statistics.channel_message_counts.items()} == counts
    assert counts == summary.topic_counts
    assert set(counts) == set(TOPICS)
    assert counts["/diagnostics"] == len(result.diagnostics)
    assert counts["/scene/toolpath"] == counts["/scene/workspace"] == counts["/scene/machine"] == 1
    assert s.statistics.message_end_time == round(result.plan.t[-1] * 1e9)
    # attachments: the program text, the machine file, the report
    assert atts["prog.ngc"] == result.source.text.encode()
    assert atts["report.json"] == b'{"report": true}'
    assert any(name.endswith(".toml") for name in atts)
    assert meta["orthopost"]["program_sha256"] == hashlib.sha256(result.source.text.encode()).hexdigest()
    assert meta["orthopost"]["machine_sha256"] == result.machine.sha256
    # a streaming pass checks the data-section CRC as well
    n = sum(1 for _ in StreamReader(str(path), validate_crcs=True).records)
    assert n > 0


def _chunks(path):
    """(ChunkIndex, [(channel id, log time)] in file order) of every chunk, read with mcap's
    own record classes."""
    from mcap.data_stream import ReadDataStream
    from mcap.reader import breakup_chunk
    from mcap.records import Chunk, Message

    out = []
    with open(path, "rb") as f:
        for ci in make_reader(f).get_summary().chunk_indexes:
            f.seek(ci.chunk_start_offset + 1 + 8)
            chunk = Chunk.read(ReadDataStream(f))
            msgs = [(r.channel_id, r.log_time) for r in breakup_chunk(chunk, validate_crc=True)
                    if isinstance(r, Message)]
            out.append((ci, msgs))
    return out


def test_chunks_are_time_ordered_and_indexed_with_their_time_range(trace):
    """Inside every chunk times never decrease (file order); each ChunkIndex gives its
    chunk's first and last time; the body chunks (before the first one that goes back in
    time: the close's chunks) follow each other in time."""
    chunks = _chunks(trace[0])
    assert len(chunks) >= 2
    late = None
    for k, (ci, msgs) in enumerate(chunks):
        times = [t for _, t in msgs]
        assert times == sorted(times)
        assert (ci.message_start_time, ci.message_end_time) == (times[0], times[-1])
        if k and late is None and times[0] < chunks[k - 1][0].message_end_time:
            late = k
    assert late is not None, "the scenes at t = 0 come in the close's chunks"
    body = [t for ci, msgs in chunks[:late] for _, t in msgs]
    assert body == sorted(body)


def test_summary_crc_and_footer_follow_the_spec(trace):
    """MCAP spec: the footer's summary_crc covers the summary section and the footer's
    first fields (opcode, length, summary_start, summary_offset_start)."""
    data = Path(trace[0]).read_bytes()
    magic = b"\x89MCAP0\r\n"
    assert data[:8] == magic and data[-8:] == magic
    footer = data[-8 - 29:-8]
    op, length, summary_start, summary_offset_start, crc = struct.unpack("<BQQQI", footer)
    assert op == 0x02 and length == 20
    assert 0 < summary_start < summary_offset_start < len(data)
    assert zlib.crc32(data[summary_start:-8 - 4]) == crc


def test_values_round_trip_at_the_kept_samples(trace, result):
    path, summary = trace
    rows = {"/joints": [], "/conditioning": [], "/path": []}
    for _, channel, msg in _messages(path):
        if channel.topic in rows:
            rows[channel.topic].append((msg.log_time, json.loads(msg.data)))
    # written at the default rate
    kept = kept_at(result.plan.t, DEFAULT_RATE_HZ, [d.worst_sample for d in result.diagnostics])
    for topic, got in rows.items():
        samples = np.array([d["sample"] for _, d in got])
        assert np.array_equal(samples, kept), topic
        log_t = np.array([t for t, _ in got])
        assert np.array_equal(log_t, np.rint(result.plan.t[kept] * 1e9).astype(np.int64))
    j = rows["/joints"]
    rho = np.array([[d.get(f"rho_{k}", np.nan) for k in (1, 2, 3)] for _, d in j])
    np.testing.assert_allclose(rho, result.joints.rho[kept], rtol=RTOL, equal_nan=True)
    c = rows["/conditioning"]
    psi = np.array([[d.get(f"psi_{k}", np.nan) for k in (1, 2, 3)] for _, d in c])
    np.testing.assert_allclose(psi, result.joints.psi[kept], rtol=RTOL, equal_nan=True)
    kappa = np.array([d.get("kappa", np.nan) for _, d in c])
    np.testing.assert_allclose(kappa, result.joints.kappa[kept], rtol=RTOL, equal_nan=True)
    p = rows["/path"]
    lines = np.array([d["line"] for _, d in p])
    assert np.array_equal(lines, result.toolpath.line[result.samples.segment[kept]])
    xyz = np.array([[d["x"], d["y"], d["z"]] for _, d in p])
    np.testing.assert_allclose(xyz, result.samples.p[kept], rtol=RTOL, atol=1e-12)


def test_diagnostics_are_logged_at_their_time_with_their_line(trace, result):
    path, _ = trace
    logs = [(msg.log_time, json.loads(msg.data)) for _, ch, msg in _messages(path) if ch.topic == "/diagnostics"]
    assert len(logs) == len(result.diagnostics)
    want = sorted((round(d.time * 1e9), d.line, d.code) for d in result.diagnostics)
    got = sorted((t, d["line"], d["message"].split(":")[0]) for t, d in logs)
    assert got == want
    levels = {d["level"] for _, d in logs}
    assert levels <= {2, 3, 4}
    # every diagnostic's worst sample is a kept sample: decimation hides no violation
    kept = {json.loads(m.data)["sample"] for _, ch, m in _messages(path) if ch.topic == "/conditioning"}
    assert {d.worst_sample for d in result.diagnostics if d.worst_sample is not None} <= kept


def test_decimation_keeps_the_first_sample_of_each_interval():
    t = np.array([0.0, 0.0004, 0.0009, 0.0011, 0.0019, 0.0035, 0.0036, 0.01])
    # 1 kHz bins: [0,1) ms -> sample 0; [1,2) -> 3; [3,4) -> 5; [10,11) -> 7 (also the last)
    assert decimate(t, 1000.0).tolist() == [0, 3, 5, 7]
    assert decimate(t, 1000.0, keep=[4]).tolist() == [0, 3, 4, 5, 7]
    assert decimate(t, 1e6).tolist() == list(range(8))
    with pytest.raises(ValueError):
        decimate(t, 0.0)


def test_one_default_rate_behind_every_entry_point(tmp_path):
    import orthopost.api
    import orthopost.outputs
    from orthopost.cli.post import command

    assert DEFAULT_RATE_HZ == 100.0  # issue #6: 1 kHz kept nearly every sample of a 0.1-0.5 mm path
    for fn, name in ((_trace.write_trace, "rate_hz"), (_trace.TraceWriter, "rate_hz"), (orthopost.api.post, "trace_rate"),
                     (orthopost.outputs.write_outputs, "trace_rate"),
                     (orthopost.outputs.OutputSet, "trace_rate")):
        assert inspect.signature(fn).parameters[name].default == DEFAULT_RATE_HZ, fn
    assert next(p for p in command.params if p.name == "trace_rate").default == DEFAULT_RATE_HZ
    # /tf is never faster than the trace: a slower trace rate lowers it
    w = TraceWriter(tmp_path / "r.mcap", rate_hz=20.0)
    assert (w.rate_hz, w.transform_rate_hz) == (20.0, 20.0)
    w.abort()
    assert not (tmp_path / "r.mcap").exists()


def test_rate_and_topics_select_what_is_written(result, tmp_path):
    t_end = result.plan.t[-1]
    s = write_trace(tmp_path / "a.mcap", result, rate_hz=10.0, topics=["/conditioning", "/diagnostics"])
    assert set(s.topic_counts) == {"/conditioning", "/diagnostics"}
    # at most one sample per 0.1 s bin, plus first/last and the diagnostics' worst samples
    assert s.topic_counts["/conditioning"] <= int(t_end * 10) + 2 + len(result.diagnostics)
    with open(tmp_path / "a.mcap", "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert topics == {"/conditioning", "/diagnostics"}
    with pytest.raises(ValueError, match="unknown trace topic"):
        write_trace(tmp_path / "b.mcap", result, topics=["/nope"])
    assert not (tmp_path / "b.mcap").exists()


def test_transforms_put_the_legs_where_the_kinematics_say(trace, result):
    """Platform at p_K, carriage i at rho_i e_i, leg i's +x axis pointing from the carriage
    to the tool: |carriage + L x_leg - platform| = 0 (closed form of the leg, in metres)."""
    path, _ = trace
    L = result.machine.L / 1000
    n = 0
    for _, ch, msg in _messages(path):
        if ch.topic != "/tf":
            continue
        tfs = {tf["child_frame_id"]: tf for tf in json.loads(msg.data)["transforms"]}
        if "platform" not in tfs:
            assert set(tfs) == {"machine"}  # the static frame at t = 0
            continue
        p = np.array([tfs["platform"]["translation"][k] for k in "xyz"])
        for i in (1, 2, 3):
            c = np.array([tfs[f"carriage_{i}"]["translation"][k] for k in "xyz"])
            assert np.count_nonzero(c) <= 1  # along its own axis only
            q = tfs[f"leg_{i}"]["rotation"]
            x, y, z, w = (q[k] for k in "xyzw")
            # first column of the rotation matrix of q (written out, Hamilton convention)
            axis = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w)])
            assert np.linalg.norm(c + L * axis - p) < 1e-8
        n += 1
    assert n > 10


def test_refuses_to_overwrite_an_input_and_leaves_no_partial_file(result, tmp_path):
    src = tmp_path / "prog.ngc"
    src.write_text("G0 X0\n")
    with pytest.raises(OutputRefused):
        write_trace(src, result, inputs=[str(src)])
    assert src.read_text() == "G0 X0\n"

    class Boom(SimpleNamespace):
        @property
        def diagnostics(self):
            raise RuntimeError("boom mid-write")

    target = tmp_path / "t.mcap"
    target.write_bytes(b"old")
    bad = Boom(**{k: getattr(result, k) for k in ("source", "machine", "options", "toolpath",
                                                  "samples", "joints", "plan", "checks")})
    with pytest.raises(RuntimeError):
        write_trace(target, bad)
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["prog.ngc", "t.mcap"]  # no temporary left


def test_empty_program_writes_a_valid_trace(tmp_path):
    r = make_result([_line((0, 0, 0), (0, 0, 0), 1000.0, 1)])
    s = write_trace(tmp_path / "e.mcap", r)
    with open(tmp_path / "e.mcap", "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        assert sum(1 for _ in reader.iter_messages()) == s.message_count


@pytest.mark.node
def test_node_mcap_core_reads_the_same_counts(trace):
    path, summary = trace
    out = subprocess.run([shutil.which("node") or "node", str(NODE_DIR / "read_trace.js"), str(path)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert got["message_count"] == summary.message_count
    assert got["topics"] == summary.topic_counts
    assert got["statistics"]["message_count"] == summary.message_count
    assert got["bad_json"] == 0 and got["decreasing_times"] == 0
    assert got["chunk_count"] == summary.chunk_count
    assert {a["name"] for a in got["attachments"]} == set(summary.attachments)
    assert got["metadata"]["orthopost"]["program"] == "prog.ngc"


@pytest.mark.node
def test_node_rejects_a_corrupted_chunk(trace, tmp_path):
    """The Node reader is a real oracle: flip a byte inside a chunk and it must fail."""
    data = bytearray(Path(trace[0]).read_bytes())
    with open(trace[0], "rb") as f:
        idx = make_reader(f).get_summary().chunk_indexes[0]
    data[idx.chunk_start_offset + idx.chunk_length - 10] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    out = subprocess.run([shutil.which("node") or "node", str(NODE_DIR / "read_trace.js"), str(bad)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode != 0


# -- the real chain on the bundled sample programs ------------------------------------

def _sample_programs():
    from tests.conftest import SAMPLES

    return sorted(SAMPLES.glob("*.ngc"))


@pytest.fixture(scope="module")
def sample_traces(tmp_path_factory):
    from orthopost.pipeline import run

    out = []
    d = tmp_path_factory.mktemp("samples")
    for prog in _sample_programs():
        r = run(str(prog))
        s = write_trace(d / f"{prog.stem}.mcap", r, inputs=[str(prog)])
        out.append((prog, r, d / f"{prog.stem}.mcap", s))
    assert len(out) >= 4
    return out


def test_sample_programs_traces_read_back_with_their_results(sample_traces):
    for prog, r, path, s in sample_traces:
        validators, counts = {}, {}
        with open(path, "rb") as f:
            reader = make_reader(f, validate_crcs=True)
            for schema, ch, msg in reader.iter_messages():
                v = validators.setdefault(schema.id, jsonschema.Draft202012Validator(json.loads(schema.data)))
                v.validate(json.loads(msg.data))
                counts[ch.topic] = counts.get(ch.topic, 0) + 1
            atts = {a.name: a.data for a in reader.iter_attachments()}
        assert counts.get("/diagnostics", 0) == len(r.diagnostics), prog.name
        assert sum(counts.values()) == s.message_count
        assert atts[prog.name] == prog.read_bytes()
        kept = kept_at(r.plan.t, DEFAULT_RATE_HZ, [d.worst_sample for d in r.diagnostics])
        assert counts["/joints"] == len(kept)


@pytest.mark.node
def test_node_reads_every_sample_trace_with_the_same_counts(sample_traces):
    for prog, r, path, s in sample_traces:
        out = subprocess.run([shutil.which("node") or "node", str(NODE_DIR / "read_trace.js"), str(path)],
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, (prog.name, out.stderr)
        got = json.loads(out.stdout)
        assert got["message_count"] == s.message_count and got["topics"] == s.topic_counts, prog.name


def test_toolpath_scene_is_capped_and_keeps_the_corners(result):
    from orthopost.outputs.trace import _scene_points

    smp = result.samples
    ends = set((np.asarray(smp.seg_first) + np.asarray(smp.seg_count) - 1)[np.asarray(smp.seg_count) > 0])
    pts = _scene_points(result, cap=len(ends) + 20)
    assert len(pts) <= len(ends) + 20 + 1 and ends <= set(pts.tolist())
    assert np.all(np.diff(pts) > 0) and pts[0] == 0 and pts[-1] == len(smp) - 1
    few = _scene_points(result, cap=3)
    assert len(few) == 3 and few[0] == 0 and few[-1] == len(smp) - 1
    assert np.array_equal(_scene_points(result, cap=10**9), np.arange(len(smp)))


def test_topics_as_a_comma_separated_string(result, tmp_path):
    s = write_trace(tmp_path / "s.mcap", result, topics="/path, /diagnostics")
    assert set(s.topic_counts) == {"/path", "/diagnostics"}


@pytest.mark.parametrize("topics", [["/tf"], ["/conditioning", "/tf"], ["/tf", "/diagnostics"],
                                    ["/scene/toolpath"], ["/bars", "/path"]])
def test_any_topic_subset_reads_back_in_time_order(result, tmp_path, topics):
    path = tmp_path / "sub.mcap"
    s = write_trace(path, result, topics=topics)
    last, n = -1, 0
    for _, ch, msg in _messages(path):
        assert ch.topic in topics and msg.log_time >= last
        json.loads(msg.data)
        last, n = msg.log_time, n + 1
    assert n == s.message_count == sum(s.topic_counts.values()) > 0


def test_machine_meshes_are_embedded_as_model_primitives(tmp_path):
    import json as _json

    from mcap.reader import make_reader

    import orthopost
    from tests.conftest import SAMPLES

    result = orthopost.run(str(SAMPLES / "pocket.ngc"))
    out = tmp_path / "t.mcap"
    write_trace(out, result)
    with open(out, "rb") as f:
        msgs = [m for _, ch, m in make_reader(f, validate_crcs=True).iter_messages(
            topics=["/scene/machine"])]
    assert len(msgs) == 1
    ents = {e["id"]: e for e in _json.loads(msgs[0].data)["entities"]}
    parts = {"rails": "K", "platform": "platform",
             **{f"{k}_{i}": f"{k}_{i}" for k in ("carriage", "leg") for i in (1, 2, 3)}}
    for eid, frame in parts.items():
        assert ents[eid]["frame_id"] == frame
        assert len(ents[eid]["models"]) == 1, eid
        _check_glb(ents[eid]["models"][0]["data"], eid)


def test_compression_settings_change_the_chunks_not_the_messages(result, tmp_path):
    # the default (zstd's fast strategy with a small hash table) and plain levels: every
    # reader gets the same records from the same chunk cuts
    def chunks(path):
        with open(path, "rb") as f:
            recs = [r for r in StreamReader(f, emit_chunks=True).records if type(r).__name__ == "Chunk"]
        import zstandard

        assert {r.compression for r in recs} == {"zstd"}
        return [zstandard.ZstdDecompressor().decompress(r.data, max_output_size=r.uncompressed_size) for r in recs]

    base = chunks(write_trace(tmp_path / "d.mcap", result, rate_hz=1000.0).path)
    for level in (1, 3):
        assert chunks(write_trace(tmp_path / f"{level}.mcap", result, rate_hz=1000.0, zstd_level=level).path) == base


def _without_text(result, path: Path):
    """``result`` as a program read in pieces leaves it: a Source with a path and no text."""
    src = dataclasses.replace(result.source, path=str(path), text=None)
    return SimpleNamespace(**{**vars(result), "source": src})


def test_a_program_without_text_is_attached_from_its_file_piece_by_piece(result, tmp_path):
    prog = tmp_path / "prog.ngc"
    prog.write_text(result.source.text)
    whole, piecewise = tmp_path / "whole.mcap", tmp_path / "file.mcap"
    piece_read = _without_text(result, prog)
    with_text = SimpleNamespace(**{**vars(piece_read),
                                   "source": dataclasses.replace(piece_read.source,
                                                                 text=result.source.text)})
    write_trace(whole, with_text, report_json=b"{}")
    write_trace(piecewise, piece_read, report_json=b"{}")
    with open(piecewise, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        atts = {a.name: a.data for a in reader.iter_attachments()}  # through the attachment index
    assert atts["prog.ngc"] == prog.read_bytes()
    # the copied record is the one mcap's own Attachment record makes: the same file
    assert piecewise.read_bytes() == whole.read_bytes()
    n = sum(1 for _ in StreamReader(str(piecewise), validate_crcs=True).records)
    assert n > 0


def test_attached_in_small_pieces_the_record_is_mcaps_own(tmp_path):
    import io

    from mcap.data_stream import RecordBuilder
    from mcap.records import Attachment

    from orthopost.outputs._trace_mcap import BulkMcapWriter

    data = bytes(range(256)) * 41 + b"tail"
    out = io.BytesIO()
    w = BulkMcapWriter(out)
    start = out.tell()
    digest = w.add_attachment_file("p.ngc", "text/plain", io.BytesIO(data), len(data),
                                   log_time=7, create_time=9, piece=1000)
    rb = RecordBuilder()
    Attachment(create_time=9, log_time=7, name="p.ngc", media_type="text/plain", data=data).write(rb)
    assert out.getvalue()[start:] == rb.end()
    assert digest == hashlib.sha256(data).hexdigest()
    with pytest.raises(OSError, match="ended"):
        w.add_attachment_file("q", "text/plain", io.BytesIO(data[:10]), 11)


def test_a_program_changed_before_the_close_leaves_no_trace(result, tmp_path):
    prog = tmp_path / "prog.ngc"
    prog.write_text(result.source.text + "(edited while it ran)\n")
    out = tmp_path / "t.mcap"
    out.write_bytes(b"old")
    with pytest.raises(OSError, match="changed while it was processed"):
        write_trace(out, _without_text(result, prog))
    assert out.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["prog.ngc", "t.mcap"]


@pytest.mark.parametrize("tf_rate", [None, 7.0, 100.0])
def test_tf_is_decimated_at_its_own_rate(result, tmp_path, tf_rate):
    """docs/trace.md: /tf keeps, of the trace's first samples of its intervals and the last
    sample, the first in every [k/tf_rate, (k+1)/tf_rate), reachable ones only; the
    default rate is 25 Hz."""
    path = tmp_path / "t.mcap"
    kw = {} if tf_rate is None else {"transform_rate_hz": tf_rate}
    write_trace(path, result, rate_hz=100.0, **kw)
    t = np.asarray(result.plan.t, dtype=float)
    base = kept_at(t, 100.0)
    rate = 25.0 if tf_rate is None else tf_rate
    firsts, prev = [], None
    for i in base.tolist():
        k = math.floor(t[i] * rate)
        if k != prev:
            firsts.append(i)
        prev = k
    want = sorted(set(firsts) | {len(t) - 1})
    want = [i for i in want if result.joints.reachable[i]]
    got = []
    for _, ch, msg in _messages(path):
        if ch.topic == "/tf" and "platform" in msg.data.decode():
            got.append(msg.log_time)
    assert got == [round(t[i] * 1e9) for i in want]
    assert len(got) > 3
