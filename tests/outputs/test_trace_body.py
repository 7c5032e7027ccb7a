"""The protobuf trace's body as ``_trace_body`` writes it: chunk cuts, message indexes,
the /tf quaternions and the O_DIRECT file writes, each against a reference written here.

* Chunks: the MCAP records of every chunk (``mcap``'s own record classes) are cut greedily
  at record boundaries (a chunk holds records while they fit ``CHUNK_BYTES``; the next
  record would not have fitted), whatever the chunk size, and the body's records in file
  order do not depend on it; a streamed run gives the one-shot file at small chunks too.
* MessageIndex records: per the MCAP specification, one per channel present, in channel
  id order, holding (log time, offset in the chunk) of that channel's messages in chunk
  order -- recomputed here by walking the chunk's records.
* /tf: the legs' quaternions are the bits of the numpy leg frames of commit 5125a1f (the
  reference of ``test_trace_kernels``) at the samples the trace keeps.
* Files: ``_DirectSink`` writes the bytes it is given, in order, through buffers of any
  size, and a stream without a file descriptor is written as before.
"""

from __future__ import annotations

import io
import struct

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk, MessageIndex
from mcap.stream_reader import StreamReader
from mcap_protobuf.decoder import DecoderFactory

from orthopost.outputs import _trace_layout, _trace_mcap
from orthopost.outputs.trace import TraceWriter, write_trace
from orthopost.pipeline import run
from orthopost.stream import slice_result, summary_of

from .test_trace_kernels import _numpy_leg_frames
from .test_trace_stream import PROGRAM


def _chunk_records(path):
    """[(uncompressed chunk bytes, its MessageIndex records)] in file order."""
    out = []
    with open(path, "rb") as f:
        for r in StreamReader(f, emit_chunks=True, validate_crcs=True).records:
            if isinstance(r, Chunk):
                import zstandard

                out.append((zstandard.ZstdDecompressor().decompress(r.data, max_output_size=r.uncompressed_size),
                            []))
            elif isinstance(r, MessageIndex):
                out[-1][1].append(r)
    return out


def _walk(data: bytes):
    """(offset, length, channel, log time) of every Message record of a chunk (MCAP spec:
    opcode u8, length u64, then channel u16, sequence u32, log time u64, publish time u64)."""
    recs, at = [], 0
    while at < len(data):
        op, length = struct.unpack_from("<BQ", data, at)
        assert op == 0x05
        channel, _, log_time = struct.unpack_from("<HIQ", data, at + 9)
        recs.append((at, 9 + length, channel, log_time))
        at += 9 + length
    assert at == len(data)
    return recs


@pytest.fixture(scope="module")
def result():
    """A pipeline run (rapids, feeds, dwells, diagnostics), sliceable as streaming slices it."""
    return run("prog.ngc", text=PROGRAM)


@pytest.fixture(scope="module")
def small_chunks(result, tmp_path_factory):
    """The same trace at the default chunk size and at 5 000-byte chunks (many cuts)."""
    d = tmp_path_factory.mktemp("body")
    big = d / "big.mcap"
    write_trace(big, result, encoding="protobuf")
    mp = pytest.MonkeyPatch()
    mp.setattr(_trace_layout, "CHUNK_BYTES", 5000)
    try:
        small = d / "small.mcap"
        write_trace(small, result, encoding="protobuf")
        streamed = d / "streamed.mcap"
        m = len(result.toolpath)
        w = TraceWriter(streamed, encoding="protobuf")
        for a, b in ((0, 3), (3, 4), (4, m)):
            w.add(slice_result(result, a, b))
        w.close(summary_of(result))
    finally:
        mp.undo()
    return big, small, streamed


def test_chunks_are_cut_greedily_at_record_boundaries(small_chunks):
    big, small, _ = small_chunks
    chunks = _chunk_records(small)
    assert len(chunks) > 20
    body = []
    for k, (data, _) in enumerate(chunks):
        recs = _walk(data)
        assert len(data) <= 5000 or len(recs) == 1
        body.append((data, recs))
    # the body: the chunks before the close's (those start again at t = 0)
    ends = [i for i in range(1, len(body)) if body[i][1][0][3] < body[i - 1][1][-1][3]]
    n_body = ends[0] if ends else len(body)
    assert n_body > 10
    for k in range(n_body - 1):
        data, _ = body[k]
        assert len(data) + body[k + 1][1][0][1] > 5000, "the next record would have fitted"
    # the same records as at the default chunk size, in the same order
    ref = _chunk_records(big)
    ref_body = b"".join(d for d, _ in ref[:next(i for i in range(1, len(ref))
                                              if _walk(ref[i][0])[0][3] < _walk(ref[i - 1][0])[-1][3])])
    assert b"".join(d for d, _ in body[:n_body]) == ref_body


def test_streamed_small_chunks_are_the_one_shot_file(small_chunks):
    _, small, streamed = small_chunks
    assert small.read_bytes() == streamed.read_bytes()


@pytest.mark.parametrize("which", [0, 1])
def test_message_indexes_follow_the_spec(small_chunks, which):
    for data, indexes in _chunk_records(small_chunks[which]):
        recs = _walk(data)
        want = {}
        for off, _, channel, log_time in recs:
            want.setdefault(channel, []).append((log_time, off))
        assert [ix.channel_id for ix in indexes] == sorted(want)
        for ix in indexes:
            assert ix.records == want[ix.channel_id]


def test_leg_quaternions_are_the_numpy_leg_frames_bits(small_chunks, result):
    with open(small_chunks[1], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        tf = [(m.log_time, d) for _, ch, m, d in reader.iter_decoded_messages(topics=["/tf"]) if m.log_time > 0
              or len(d.transforms) > 1]
    ns = np.rint(np.asarray(result.plan.t) * 1e9).astype(np.int64)
    want, _ = _numpy_leg_frames(np.asarray(result.joints.p_k), np.asarray(result.joints.rho),
                                np.asarray(result.machine.revolute_axes))
    assert len(tf) > 3
    for log_time, msg in tf:
        k = int(np.searchsorted(ns, log_time))
        legs = {t.child_frame_id: t.rotation for t in msg.transforms}
        for i in range(3):
            q = legs[f"leg_{i + 1}"]
            assert np.array_equal([q.x, q.y, q.z, q.w], want[k, i]), (log_time, i)


@pytest.mark.parametrize("size", [1 << 16, 1 << 20])
def test_direct_sink_writes_what_it_is_given(tmp_path, monkeypatch, size):
    monkeypatch.setattr(_trace_mcap._DirectSink, "SIZE", size)
    rng = np.random.default_rng(3)
    parts = [rng.integers(0, 256, n, dtype=np.uint8).tobytes()
             for n in (8, 1, 4095, 4096, 70_000, 3 * size + 17, 13, size, 5)]
    path = tmp_path / "out.bin"
    with open(path, "wb") as f:
        s = _trace_mcap._CrcStream(f)
        for p in parts:
            s.write(p)
        s.close()
        f.write(b"tail")  # the descriptor is an ordinary one again
    assert path.read_bytes() == b"".join(parts) + b"tail"
    assert s.pos == sum(map(len, parts))


def test_a_stream_without_a_descriptor_is_written_directly():
    buf = io.BytesIO()
    s = _trace_mcap._CrcStream(buf)
    assert s.sink is None
    s.write(b"abc")
    s.write(np.arange(5, dtype=np.uint8))
    s.close()
    assert buf.getvalue() == b"abc" + bytes(range(5))


def test_the_generated_rows_are_the_generators_output():
    """_trace_proto_kernels' generated section is what _trace_proto.generated_rows() makes
    from today's schemas and templates (regenerate it after a schema change)."""
    import inspect

    from orthopost.outputs import _trace_proto, _trace_proto_kernels

    text = inspect.getsource(_trace_proto_kernels)
    a = text.index(_trace_proto.GENERATED_BEGIN)
    b = text.index(_trace_proto.GENERATED_END) + len(_trace_proto.GENERATED_END)
    assert text[a:b] == _trace_proto.generated_rows(), (
        "stale generated rows: run orthopost.outputs._trace_proto.regenerate_rows()")


def test_generated_and_generic_rows_give_the_same_file(result, tmp_path, monkeypatch):
    from orthopost.outputs import _trace_body

    fast, slow = tmp_path / "fast.mcap", tmp_path / "slow.mcap"
    write_trace(fast, result, encoding="protobuf", rate_hz=1000.0, transform_rate_hz=1000.0)
    monkeypatch.setattr(_trace_body, "GENERATED", False)
    write_trace(slow, result, encoding="protobuf", rate_hz=1000.0, transform_rate_hz=1000.0)
    assert fast.read_bytes() == slow.read_bytes()
    w = TraceWriter(tmp_path / "x.mcap", encoding="protobuf")
    try:
        w.add(result)
        assert w._body._special == (False, False)
    finally:
        w.abort()
    monkeypatch.setattr(_trace_body, "GENERATED", True)
    w = TraceWriter(tmp_path / "y.mcap", encoding="protobuf")
    try:
        w.add(result)
        assert w._body._special == (True, True)  # the default topics: the generated rows
    finally:
        w.abort()
