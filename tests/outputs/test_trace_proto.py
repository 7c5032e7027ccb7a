"""The protobuf-encoded trace, read back by decoders nobody here wrote (ORACLES.md §2).

* Python: the ``mcap`` reader (CRCs checked) with ``mcap-protobuf-support``'s decoder
  factory decodes every message from the file's own schemas; the values are the
  pipeline's arrays bit for bit (protobuf carries the doubles themselves), units as
  docs/trace.md says (alpha in degrees, utilisations |x| / limit, /tf in metres), the
  legs close on the platform (|c_i + L x_leg - p| = 0), and a value without one is
  absent (``HasField`` false), never 0;
* the same run's JSON trace (itself checked by test_trace.py against jsonschema and
  Foxglove's documented fields) has the same messages at the same log times, and the
  low-volume messages (logs, scenes, the static frame) carry the same content;
* Node: @mcap/core reads the file (indexes, CRCs) and protobufjs decodes every message
  from the file's own FileDescriptorSet the way Foxglove's app does
  (``toObject(..., {defaults: true})``): absent stays absent there too; the foxglove.*
  types match the .proto that @foxglove/schemas generates from its definitions.
"""

from __future__ import annotations

import base64
import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from orthopost.outputs.trace import DEFAULT_RATE_HZ, DEFAULT_TRANSFORM_RATE_HZ, TOPICS, write_trace

from .test_trace import (FRAME_TRANSFORM, LOG, MODEL_PRIMITIVE, SCENE_ENTITY, LINE_PRIMITIVE, _line,
                         kept_at, make_result, result)  # noqa: F401  (module fixture)

NODE_DIR = Path(__file__).resolve().parents[1] / "node"


@pytest.fixture(scope="module")
def traces(result, tmp_path_factory):  # noqa: F811
    d = tmp_path_factory.mktemp("proto")
    pb, js = d / "t.mcap", d / "t-json.mcap"
    return (pb, write_trace(pb, result, encoding="protobuf", report_json=b'{"r": 1}'),
            js, write_trace(js, result, encoding="json", report_json=b'{"r": 1}'))


def _decoded(path, topics=None):
    """(schema, channel, message, decoded) of every message, in log-time order."""
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        return list(reader.iter_decoded_messages(topics=topics))


def _by_topic(path):
    out: dict = {}
    for _, ch, msg, dec in _decoded(path):
        out.setdefault(ch.topic, []).append((msg.log_time, dec))
    return out


def test_channels_are_protobuf_with_file_descriptor_sets(traces):
    from google.protobuf import descriptor_pb2

    with open(traces[0], "rb") as f:
        s = make_reader(f).get_summary()
    assert {c.topic for c in s.channels.values()} == set(TOPICS)
    for ch in s.channels.values():
        sch = s.schemas[ch.schema_id]
        assert ch.message_encoding == "protobuf" and sch.encoding == "protobuf"
        assert sch.name == TOPICS[ch.topic][0]
        fds = descriptor_pb2.FileDescriptorSet.FromString(sch.data)
        names = [f.name for f in fds.file]
        # every dependency is in the set, before the file that imports it
        for k, f in enumerate(fds.file):
            assert all(dep in names[:k] for dep in f.dependency), (sch.name, f.name)
        pkg, short = sch.name.split(".", 1)
        assert any(f.package == pkg and short in {m.name for m in f.message_type} for f in fds.file)


def test_every_message_decodes_with_the_files_own_schemas_and_counts_match_json(traces):
    pb, spb, js, sjs = traces
    got = _by_topic(pb)
    with open(js, "rb") as f:
        want: dict = {}
        for _, ch, msg in make_reader(f, validate_crcs=True).iter_messages():
            want.setdefault(ch.topic, []).append(msg.log_time)
    assert {t: len(v) for t, v in got.items()} == {t: len(v) for t, v in want.items()}
    assert spb.topic_counts == sjs.topic_counts and spb.message_count == sjs.message_count
    for topic, rows in got.items():
        assert [t for t, _ in rows] == want[topic], topic


def test_sample_values_are_the_pipelines_arrays(traces, result):  # noqa: F811
    got = _by_topic(traces[0])
    r = result
    kept = kept_at(r.plan.t, DEFAULT_RATE_HZ, [d.worst_sample for d in r.diagnostics])
    seg = np.asarray(r.samples.segment)[kept]
    jt, plan, m = r.joints, r.plan, r.machine

    def col(topic, name):
        rows = got[topic]
        return np.array([getattr(d, name) if d.HasField(name) else np.nan for _, d in rows]) \
            if d_has_presence(rows[0][1], name) else np.array([getattr(d, name) for _, d in rows])

    for topic in ("/path", "/joints", "/conditioning", "/bars"):
        assert np.array_equal(col(topic, "sample"), kept), topic
        assert np.array_equal(col(topic, "t"), plan.t[kept]), topic  # the doubles themselves
        assert np.array_equal(col(topic, "line"), r.toolpath.line[seg]), topic
        assert [t for t, _ in got[topic]] == np.rint(plan.t[kept] * 1e9).astype(np.int64).tolist()
    eq = np.testing.assert_array_equal
    p = np.asarray(r.samples.p)[kept]
    eq(np.stack([col("/path", k) for k in "xyz"], axis=1), p)
    eq(col("/path", "segment"), seg)
    eq(col("/path", "feed"), np.asarray(r.toolpath.feed)[seg])  # NaN (absent) for rapids
    eq(col("/path", "speed"), plan.speed[kept])
    eq(col("/path", "reachable"), jt.reachable[kept])
    for name, arr in (("rho", jt.rho), ("rho_dot", plan.rho_dot), ("rho_ddot", plan.rho_ddot)):
        eq(np.stack([col("/joints", f"{name}_{k}") for k in (1, 2, 3)], axis=1), arr[kept])
    v_util = np.abs(plan.rho_dot[kept]) / m.velocity_max
    a_util = np.abs(plan.rho_ddot[kept]) / m.acceleration_max
    eq(np.stack([col("/joints", f"v_util_{k}") for k in (1, 2, 3)], axis=1), v_util)
    eq(np.stack([col("/joints", f"a_util_{k}") for k in (1, 2, 3)], axis=1), a_util)
    eq(np.stack([col("/conditioning", f"psi_{k}") for k in (1, 2, 3)], axis=1), jt.psi[kept])
    eq(col("/conditioning", "kappa"), jt.kappa[kept])
    eq(col("/conditioning", "det"), jt.det[kept])
    alpha = np.stack([col("/conditioning", f"alpha_{k}") for k in (1, 2, 3)], axis=1)
    np.testing.assert_allclose(alpha, jt.alpha[kept] * 180.0 / math.pi, rtol=1e-15, atol=0)  # degrees
    for name, arr in (("bar_force", jt.bar_force), ("stress", jt.stress),
                      ("buckling_margin", jt.buckling_margin)):
        eq(np.stack([col("/bars", f"{name}_{k}") for k in (1, 2, 3)], axis=1), arr[kept])


def d_has_presence(msg, name) -> bool:
    return msg.DESCRIPTOR.fields_by_name[name].has_presence


def test_optional_fields_are_exactly_the_json_schemas_non_required_ones(traces):
    """The protobuf schema's presence follows the JSON Schema's "required" (its own file)."""
    from orthopost.outputs.trace import load_schema

    for topic in ("/path", "/joints", "/conditioning", "/bars"):
        _, _, _, dec = _decoded(traces[0], [topic])[0]
        spec = json.loads(load_schema(TOPICS[topic][0]))
        fields = dec.DESCRIPTOR.fields
        assert [f.name for f in fields] == list(spec["properties"]), topic
        for f in fields:
            assert f.has_presence == (f.name not in spec["required"]), (topic, f.name)


def test_values_without_a_value_are_absent_not_zero(tmp_path):
    from orthopost.gcode.toolpath import SegmentKind

    # a move far outside the workspace (unreachable: kinematic values NaN) and a rapid (no feed)
    r = make_result([_line((0, 0, 0), (0, 0, 0.001), 600.0, 1), _line((0, 0, 0.001), (400, 0, 0), 6000.0, 2),
                     _line((400, 0, 0), (0, 0, 0), np.nan, 3, SegmentKind.RAPID)])
    assert not r.joints.reachable.all()
    path = tmp_path / "u.mcap"
    write_trace(path, r, encoding="protobuf")
    jt = r.joints
    oracle = {"kappa": jt.kappa, "psi_1": jt.psi[:, 0], "det": jt.det, "alpha_2": jt.alpha[:, 1],
              "rho_3": jt.rho[:, 2], "stress_1": jt.stress[:, 0], "buckling_margin_3": jt.buckling_margin[:, 2],
              "rho_dot_1": r.plan.rho_dot[:, 0], "speed": r.plan.speed}
    absent = rapids = checked = 0
    for _, ch, _, d in _decoded(path, ["/conditioning", "/joints", "/path", "/bars"]):
        i = d.sample
        if ch.topic == "/path":
            feed = r.toolpath.feed[r.samples.segment[i]]
            assert d.HasField("feed") == bool(np.isfinite(feed))
            rapids += not np.isfinite(feed)
            assert d.reachable == bool(jt.reachable[i])
        for name, arr in oracle.items():
            if name in d.DESCRIPTOR.fields_by_name:
                assert d.HasField(name) == bool(np.isfinite(arr[i])), (ch.topic, name, i)
                if d.HasField(name):
                    assert getattr(d, name) == (arr[i] * 180 / math.pi if name == "alpha_2" else arr[i]) or \
                        getattr(d, name) == pytest.approx(np.degrees(arr[i]), rel=1e-15)
                checked += 1
        if ch.topic == "/conditioning" and not jt.reachable[i]:
            assert not any(d.HasField(f.name) for f in d.DESCRIPTOR.fields if f.has_presence)
            assert d.kappa == 0.0  # what a reader that ignores presence would show: hence optional
            absent += 1
    assert absent > 0 and rapids > 0 and checked > 100


def test_transforms_close_the_legs_and_carry_their_times(traces, result):  # noqa: F811
    """Platform at p_K, carriage i at rho_i e_i, |carriage + L x_leg - platform| = 0 (metres);
    the padded varints of the timestamps read back as the log time (google.protobuf)."""
    got = _by_topic(traces[0])["/tf"]
    L = result.machine.L / 1000
    n = 0
    for log_time, msg in got:
        tfs = {tf.child_frame_id: tf for tf in msg.transforms}
        for tf in msg.transforms:
            assert tf.timestamp.seconds * 10**9 + tf.timestamp.nanos == log_time
            assert 0 <= tf.timestamp.nanos < 10**9
        if "platform" not in tfs:
            assert set(tfs) == {"machine"} and log_time == 0
            continue
        p = np.array([tfs["platform"].translation.x, tfs["platform"].translation.y, tfs["platform"].translation.z])
        assert (tfs["platform"].rotation.x, tfs["platform"].rotation.w) == (0.0, 1.0)
        for i in (1, 2, 3):
            c = tfs[f"carriage_{i}"]
            assert c.parent_frame_id == "K"
            cv = np.array([c.translation.x, c.translation.y, c.translation.z])
            assert np.count_nonzero(cv) <= 1
            leg = tfs[f"leg_{i}"]
            assert leg.parent_frame_id == f"carriage_{i}"
            x, y, z, w = leg.rotation.x, leg.rotation.y, leg.rotation.z, leg.rotation.w
            assert abs(x * x + y * y + z * z + w * w - 1) < 1e-12
            axis = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + z * w), 2 * (x * z - y * w)])
            assert np.linalg.norm(cv + L * axis - p) < 1e-9
        # the platform is the sample's tool point in K, in metres
        k = int(np.searchsorted(np.rint(result.plan.t * 1e9), log_time))
        np.testing.assert_allclose(p, result.joints.p_k[k] * 1e-3, rtol=0, atol=1e-15)
        n += 1
    assert n > 3


def test_padded_varints_read_back_at_their_edges():
    """The /tf row's 5-byte varints: the smallest and largest values it takes, decoded by
    google.protobuf from a row the kernel rendered."""
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    from orthopost.outputs._trace_proto import ProtoStepLayout

    layout = ProtoStepLayout([], tf_channel=7)
    # every int64 log time fits: its seconds are below 2**63 / 1e9 < 2**35
    ns = np.array([0, 999_999_999, 10**9, 2**28 * 10**9 + 1, np.iinfo(np.int64).max], dtype=np.int64)
    m = len(ns)
    piece = layout.render(np.zeros((m, 38)), np.zeros((m, 5), np.int64), np.arange(m), ns,
                          np.ones((m, 3)), np.ones((m, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (m, 3, 1)))
    off = 0
    for k, size in enumerate(piece.length.tolist()):
        rec = piece.data[off:off + size].tobytes()
        off += size
        assert rec[0] == 0x05 and int.from_bytes(rec[1:9], "little") == size - 9
        msg = FrameTransforms.FromString(rec[31:])
        for tf in msg.transforms:
            assert tf.timestamp.seconds * 10**9 + tf.timestamp.nanos == ns[k]
    assert off == len(piece.data) and len(piece.length) == m


def test_low_volume_messages_carry_the_json_traces_content(traces):
    from google.protobuf.json_format import MessageToDict

    pb = _by_topic(traces[0])
    with open(traces[2], "rb") as f:
        js: dict = {}
        for _, ch, msg in make_reader(f).iter_messages():
            js.setdefault(ch.topic, []).append(json.loads(msg.data))

    def same(a, b, where):
        """protobuf dict a (MessageToDict) against JSON b: same keys and values (numbers to
        the JSON writer's 10 digits; times and bytes in their JSON forms)."""
        if isinstance(b, dict) and set(b) == {"sec", "nsec"}:
            assert isinstance(a, str) or a == {}, where  # Timestamp/Duration: RFC 3339 text
            return
        if isinstance(b, dict):
            for k, v in b.items():
                if k == "data":  # ModelPrimitive.data: base64 in both
                    assert base64.b64decode(a[k]) == base64.b64decode(v), where
                    continue
                if k not in a:  # proto3 leaves defaults out
                    assert v in (0, 0.0, False, "", [], {}) or v == {"sec": 0, "nsec": 0}, f"{where}.{k}"
                    continue
                same(a[k], v, f"{where}.{k}")
        elif isinstance(b, list):
            assert len(a) == len(b), where
            for k, (x, y) in enumerate(zip(a, b)):
                same(x, y, f"{where}[{k}]")
        elif isinstance(b, float) or isinstance(a, float):
            assert float(a) == pytest.approx(float(b), rel=5e-10, abs=1e-12), where
        else:
            assert a == b, where

    for topic in ("/scene/toolpath", "/scene/workspace", "/scene/machine", "/diagnostics"):
        assert len(pb.get(topic, [])) == len(js.get(topic, [])), topic
        for (_, m), j in zip(pb.get(topic, []), js.get(topic, [])):
            same(MessageToDict(m, preserving_proto_field_name=True, use_integers_for_enums=True), j, topic)
    logs = pb["/diagnostics"]
    assert logs and all(set(f.name for f in m.DESCRIPTOR.fields) == LOG for _, m in logs)
    for (t, m), j in zip(logs, js["/diagnostics"]):
        assert m.timestamp.seconds * 10**9 + m.timestamp.nanos == t
        assert (m.timestamp.seconds, m.timestamp.nanos) == (j["timestamp"]["sec"], j["timestamp"]["nsec"])
    statics = [m for t, m in pb["/tf"] if t == 0 and len(m.transforms) == 1]
    assert len(statics) == 1
    static = statics[0]
    assert [tf.child_frame_id for tf in static.transforms] == ["machine"]
    want = next(j for j in js["/tf"] if len(j["transforms"]) == 1)
    same(MessageToDict(static, preserving_proto_field_name=True), want, "/tf static")
    ent = pb["/scene/machine"][0][1].entities[0]
    assert {f.name for f in ent.DESCRIPTOR.fields} == SCENE_ENTITY
    assert {f.name for f in ent.lines[0].DESCRIPTOR.fields} == LINE_PRIMITIVE
    assert {f.name for f in ent.models[0].DESCRIPTOR.fields} == MODEL_PRIMITIVE
    assert {f.name for f in static.transforms[0].DESCRIPTOR.fields} == FRAME_TRANSFORM


def test_toolpath_strip_is_the_points_in_metres(traces, result):  # noqa: F811
    from orthopost.outputs.trace import _scene_points

    (_, msg), = _by_topic(traces[0])["/scene/toolpath"]
    line = msg.entities[0].lines[0]
    idx = _scene_points(result)
    pts = np.array([[q.x, q.y, q.z] for q in line.points])
    np.testing.assert_array_equal(pts, result.joints.p_k[idx] * 1e-3)
    assert len(line.colors) == len(line.points)


def test_same_input_same_bytes_and_other_settings(result, tmp_path):  # noqa: F811
    a = write_trace(tmp_path / "a.mcap", result, encoding="protobuf")
    b = write_trace(tmp_path / "b.mcap", result, encoding="protobuf")
    assert Path(a.path).read_bytes() == Path(b.path).read_bytes()
    s = write_trace(tmp_path / "c.mcap", result, encoding="protobuf", rate_hz=1000.0, transform_rate_hz=100.0,
                    topics=["/tf", "/conditioning", "/diagnostics"])
    got = _by_topic(tmp_path / "c.mcap")
    assert set(got) == {"/tf", "/conditioning", "/diagnostics"}
    assert len(got["/conditioning"]) == len(kept_at(result.plan.t, 1000.0,
                                                     [d.worst_sample for d in result.diagnostics]))
    assert s.message_count == sum(len(v) for v in got.values())
    with pytest.raises(ValueError, match="unknown trace encoding"):
        write_trace(tmp_path / "d.mcap", result, encoding="cdr")
    assert not (tmp_path / "d.mcap").exists()


def test_trace_tools_read_both_encodings_alike(traces):
    from click.testing import CliRunner

    from orthopost.cli import main

    def run(*args):
        r = CliRunner().invoke(main, list(args), catch_exceptions=False)
        assert r.exit_code == 0, r.output
        return r.output

    info = {k: json.loads(run("trace", "info", str(traces[k]), "--json")) for k in (0, 2)}
    assert info[0]["topics"] == info[2]["topics"]
    assert info[0]["metadata"]["orthopost"]["encoding"] == "protobuf"
    for a, b in zip(info[0]["worst"], info[2]["worst"]):
        assert (a["quantity"], a["status"]) == (b["quantity"], b["status"])
        assert a["value"] == pytest.approx(b["value"], rel=1e-9)
    csv = {k: run("trace", "export", str(traces[k]), "--topic", "/conditioning", "-o", "-").splitlines()
           for k in (0, 2)}
    png = Path(traces[0]).with_suffix(".png")
    run("trace", "plot", str(traces[0]), "-o", str(png))
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000  # a figure, not a blank page
    assert csv[0][0] == csv[2][0]  # the same columns in schema order
    assert len(csv[0]) == len(csv[2])
    for x, y in zip(csv[0][1:], csv[2][1:]):
        for u, v in zip(x.split(","), y.split(",")):
            assert (u == v == "") or float(u) == pytest.approx(float(v), rel=1e-9)


@pytest.mark.node
def test_node_decodes_every_message_as_foxglove_does(traces, result):  # noqa: F811
    pb, spb, _, _ = traces
    out = subprocess.run([shutil.which("node") or "node", str(NODE_DIR / "read_trace_proto.js"), str(pb)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert got["message_count"] == spb.message_count and got["chunk_count"] == spb.chunk_count
    assert {t: v["count"] for t, v in got["topics"].items()} == spb.topic_counts
    for topic, sch in got["schemas"].items():
        assert sch["encoding"] == sch["message_encoding"] == "protobuf"
        assert sch["foxglove_mismatches"] == [], topic
    kept = kept_at(result.plan.t, DEFAULT_RATE_HZ, [d.worst_sample for d in result.diagnostics])
    jt = result.joints
    cond = got["topics"]["/conditioning"]["messages"]
    assert [m["sample"] for m in cond] == kept.tolist()
    for m in cond:
        i = m["sample"]
        if jt.reachable[i]:
            assert m["kappa"] == jt.kappa[i] and m["psi_1"] == jt.psi[i, 0]
        else:
            assert "kappa" not in m and "psi_1" not in m  # absent, not 0, with defaults: true
    path = got["topics"]["/path"]["messages"]
    for m in path:
        feed = result.toolpath.feed[result.samples.segment[m["sample"]]]
        assert ("feed" in m) == bool(np.isfinite(feed))
        assert m["t"] == result.plan.t[m["sample"]]  # 0 at sample 0: a default, filled in
    tf = got["topics"]["/tf"]
    for log_time, m in zip(tf["log_times"], tf["messages"]):
        for x in m["transforms"]:
            assert x["timestamp"]["sec"] * 10**9 + x["timestamp"]["nsec"] == int(log_time)
    scenes = {t: got["topics"][t]["messages"][0]["entities"] for t in ("/scene/machine", "/scene/toolpath")}
    assert all(mod["head"] == "glTF" for e in scenes["/scene/machine"] for mod in e["models"])
    assert scenes["/scene/toolpath"][0]["lines"][0]["points"] > 2


@pytest.mark.node
def test_node_reads_the_protobuf_trace_with_the_json_tests_reader(traces):
    pb, spb, _, _ = traces
    out = subprocess.run([shutil.which("node") or "node", str(NODE_DIR / "read_trace.js"), str(pb)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert got["message_count"] == spb.message_count and got["topics"] == spb.topic_counts
    assert got["statistics"]["message_count"] == spb.message_count and got["decreasing_times"] == 0


def test_the_default_transform_rate_is_kept(traces):
    with open(traces[0], "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert float(meta["orthopost"]["transform_rate_hz"]) == DEFAULT_TRANSFORM_RATE_HZ


def test_one_default_encoding_behind_every_entry_point():
    import inspect

    import orthopost.api
    import orthopost.outputs
    from orthopost.cli.post import command
    from orthopost.outputs.trace import DEFAULT_ENCODING, ENCODINGS, TraceWriter

    assert DEFAULT_ENCODING in ENCODINGS == ("protobuf", "json")
    for fn, name in ((write_trace, "encoding"), (TraceWriter, "encoding"), (orthopost.api.post, "trace_encoding"),
                     (orthopost.outputs.write_outputs, "trace_encoding"),
                     (orthopost.outputs.OutputSet, "trace_encoding")):
        assert inspect.signature(fn).parameters[name].default == DEFAULT_ENCODING, fn
    opt = next(p for p in command.params if p.name == "trace_encoding")
    assert opt.default == DEFAULT_ENCODING and list(opt.type.choices) == list(ENCODINGS)


@pytest.mark.parametrize("stream", ["--stream", "--no-stream"])
def test_post_writes_the_encoding_asked_for(tmp_path, stream):
    from click.testing import CliRunner

    from orthopost.cli import main
    from tests.conftest import SAMPLES

    prog = SAMPLES / "pocket.ngc"
    counts = {}
    for enc in ("protobuf", "json"):
        out = tmp_path / f"{enc}.mcap"
        r = CliRunner().invoke(main, ["post", str(prog), "-o", str(tmp_path / f"{enc}.ngc"), "--trace", str(out),
                                      "--trace-encoding", enc, stream, "-q"], catch_exceptions=False)
        assert r.exit_code == 0, r.output
        with open(out, "rb") as f:
            reader = make_reader(f, validate_crcs=True)
            s = reader.get_summary()
            assert {c.message_encoding for c in s.channels.values()} == {enc}
            counts[enc] = dict(s.statistics.channel_message_counts)
    assert counts["protobuf"] == counts["json"]
