"""The trace written chunk by chunk (TraceWriter) is the one-shot trace, byte for byte.

The chunks are ``orthopost.stream.slice_result`` cuts of a whole-file Result
(what streaming makes); for every split the file must equal ``write_trace`` of
the whole Result, including splits where a decimation interval straddles the
cut, a dwell sits at the cut, a diagnostic's worst sample is the shared
sample, and a toolpath scene whose point cap is reached in the middle.
"""

from __future__ import annotations

import gc
import os
import signal
import weakref

import pytest
from mcap.reader import make_reader

from orthopost.outputs import trace as trace_mod
from orthopost.outputs.trace import decimate
from orthopost.pipeline import run
from orthopost.stream import slice_result, summary_of

from .test_trace import TraceWriter, write_trace  # the JSON encoding

PROGRAM = """G21 G90 G17
G0 X0 Y0 Z0
G1 F3000 X-50 Y-40 Z30
G4 P0.5
G1 X60 Y-40 Z30
G1 X60 Y50 Z-20 F1500
G2 X20 Y50 I-20 J0 F2000
G1 X160 Y50 Z-20 F6000
G0 X0 Y0 Z0
G1 X-70 Y-70 Z-70 F4000
G4 P0.2
G1 X70 Y70 Z70 F4000
G1 X150 Y-120 Z60 F5000
G1 X0 Y0 Z0 F5000
M2
"""


@pytest.fixture(scope="module")
def result():
    r = run("prog.ngc", text=PROGRAM)
    assert len(r.toolpath) >= 10 and len(r.diagnostics) >= 5
    assert (r.samples.dwell > 0).sum() >= 2
    # at 50 Hz some worst samples are not their interval's first: the close writes them
    ws = {d.worst_sample for d in r.diagnostics if d.worst_sample is not None}
    assert ws - set(decimate(r.plan.t, 50.0).tolist())
    return r


REAL_MACHINE_PARTS = trace_mod._machine_parts
_PARTS: dict = {}


@pytest.fixture(autouse=True)
def _fast_meshes(monkeypatch):
    """The machine's meshes take ~0.2 s each time; they do not depend on the split."""
    def cached(machine):
        if "parts" not in _PARTS:
            _PARTS["parts"] = REAL_MACHINE_PARTS(machine)
        return _PARTS["parts"]

    monkeypatch.setattr(trace_mod, "_machine_parts", cached)


def _streamed(path, r, cuts, **kw) -> bytes:
    w = TraceWriter(path, **kw)
    edges = [0, *cuts, len(r.toolpath)]
    for a, b in zip(edges[:-1], edges[1:]):
        w.add(slice_result(r, a, b))
    w.close(summary_of(r), report_json=b'{"r": 1}')
    return open(path, "rb").read()


SPLITS = [[1], [3], [4], [6], [7], [9], [12], [2, 5], [3, 4, 8], list(range(1, 13))]


@pytest.mark.parametrize("rates", [(1000.0, 100.0), (50.0, 20.0)])
def test_any_split_gives_the_one_shot_bytes(result, tmp_path, rates):
    rate, tf_rate = rates
    whole = tmp_path / "whole.mcap"
    write_trace(whole, result, rate_hz=rate, transform_rate_hz=tf_rate, report_json=b'{"r": 1}')
    ref = whole.read_bytes()
    for cuts in SPLITS:
        got = _streamed(tmp_path / "s.mcap", result, cuts, rate_hz=rate, transform_rate_hz=tf_rate)
        assert got == ref, f"split at segments {cuts} differs from the one-shot trace"


@pytest.mark.parametrize("rates", [(100.0, 25.0), (1000.0, 100.0)])
def test_any_split_gives_the_one_shot_bytes_in_protobuf(result, tmp_path, rates):
    rate, tf_rate = rates
    whole = tmp_path / "whole.mcap"
    write_trace(whole, result, rate_hz=rate, transform_rate_hz=tf_rate, report_json=b'{"r": 1}',
                encoding="protobuf")
    ref = whole.read_bytes()
    for cuts in SPLITS:
        got = _streamed(tmp_path / "s.mcap", result, cuts, rate_hz=rate, transform_rate_hz=tf_rate,
                        encoding="protobuf")
        assert got == ref, f"split at segments {cuts} differs from the one-shot protobuf trace"
    assert ref != _streamed(tmp_path / "j.mcap", result, [3], rate_hz=rate, transform_rate_hz=tf_rate,
                            encoding="json")


def test_a_program_that_starts_with_a_dwell_and_still_moves(tmp_path):
    """The first chunk may hold only sample 0 (a dwell, a move to where the tool is): the
    next chunk starts after that dwell, but sample 0 keeps its own time and segment."""
    r = run("d.ngc", text="G21 G90\nG0 X0 Y0 Z0\nG4 P1.5\nG1 X40 Y0 Z0 F3000\nG1 X40 Y30 Z10\nM2\n")
    assert r.samples.dwell[0] > 0
    whole = tmp_path / "whole.mcap"
    write_trace(whole, r, report_json=b'{"r": 1}')
    for cuts in ([1], [2], [3], [1, 2, 3]):
        assert _streamed(tmp_path / "s.mcap", r, cuts) == whole.read_bytes(), cuts


def test_split_with_the_scene_cap_reached_midway(result, tmp_path, monkeypatch):
    monkeypatch.setattr(trace_mod, "MAX_SCENE_POINTS", 300)
    whole = tmp_path / "whole.mcap"
    write_trace(whole, result, report_json=b'{"r": 1}')
    ref = whole.read_bytes()
    for cuts in ([2], [5, 8], list(range(1, 13))):
        assert _streamed(tmp_path / "s.mcap", result, cuts) == ref, cuts
    with open(whole, "rb") as f:
        msg = next(m for _, ch, m in make_reader(f).iter_messages(topics=["/scene/toolpath"]))
    import json

    strip = json.loads(msg.data)["entities"][0]["lines"][0]
    assert 2 <= len(strip["points"]) <= 300 < len(result.samples)


def test_the_kept_samples_are_decimations_of_the_whole_program(result, tmp_path):
    """Independent of the writer: the samples on /conditioning are the first of every
    interval, the last and every diagnostic's worst (decimate on the whole t)."""
    import json

    path = tmp_path / "t.mcap"
    _streamed(path, result, [3, 7], rate_hz=50.0, transform_rate_hz=20.0)
    with open(path, "rb") as f:
        got = [json.loads(m.data)["sample"] for _, ch, m in
               make_reader(f, validate_crcs=True).iter_messages(topics=["/conditioning"])]
    want = decimate(result.plan.t, 50.0, [d.worst_sample for d in result.diagnostics])
    assert got == want.tolist()


def test_the_writer_keeps_no_chunk_alive(result, tmp_path):
    """Memory: after add(), nothing of the chunk's arrays is referenced by the writer."""
    w = TraceWriter(tmp_path / "m.mcap")
    refs = []
    for a, b in ((0, 5), (5, len(result.toolpath))):
        c = slice_result(result, a, b)
        refs += [weakref.ref(c.plan.t), weakref.ref(c.joints.rho), weakref.ref(c.samples.p)]
        w.add(c)
        del c
    gc.collect()
    assert all(r() is None for r in refs)
    w.close(summary_of(result))


def test_abort_leaves_no_file_and_the_old_output(result, tmp_path):
    target = tmp_path / "t.mcap"
    target.write_bytes(b"old")
    w = TraceWriter(target)
    w.add(slice_result(result, 0, 4))
    w.abort()
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.mcap"]
    with pytest.raises(ValueError):
        w.add(slice_result(result, 4, 8))


def test_ctrl_c_while_the_meshes_are_made_is_not_swallowed(result, tmp_path, monkeypatch):
    """trimesh swallows a KeyboardInterrupt in places (``except BaseException``) and goes
    on with a different mesh; the writer holds SIGINT back while the meshes are made
    and delivers it after, so the run stops instead of finishing a different trace."""
    import orthopost.geometry.machine_model as mm

    def swallowing(machine, **kw):
        try:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C arrives ...
            for _ in range(1000):  # ... while the library is busy (handler runs here)
                pass
        except BaseException:  # what trimesh does with it
            pass
        return {}

    monkeypatch.setattr(mm, "machine_parts", swallowing)
    monkeypatch.setattr(trace_mod, "_machine_parts", REAL_MACHINE_PARTS)
    target = tmp_path / "t.mcap"
    with pytest.raises(KeyboardInterrupt):
        write_trace(target, result)
    assert not target.exists() and not list(tmp_path.iterdir())
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
