"""The protobuf trace's body: kept samples to finished chunks in one compiled pass per chunk.

The body is the stream of the kept samples' records (``trace`` module docstring:
each step's ``/path``, ``/joints``, ``/conditioning``, ``/bars``, then its ``/tf`` where
it has one).  :class:`ProtoBody` writes it straight into the buffer of the chunk
being filled: ``_trace_proto_kernels.render_body`` gathers each step's fields from
the pipeline's arrays, computes its ``/tf`` (the legs' quaternions) where the
transform rate keeps one, renders the records from the row templates of
``_trace_proto.ProtoStepLayout`` with every record's length, channel and log time,
and cuts the chunk where :class:`~._trace_layout.Chunker` would (greedily, at record
boundaries, at most :data:`~._trace_layout.CHUNK_BYTES`): the same chunks, byte for
byte, without the render blocks, the pieces and their joins.  A full chunk goes to
:meth:`~._trace_mcap.BulkMcapWriter.add_chunk` as views of its buffer (compressed,
CRC'd and indexed on the writer's threads); the few records past the cut (the
rest of one step) are copied into the next buffer.  Buffers come back from a
:class:`~orthopost._buffers.Recycler` once their chunk is written, so the pages
are touched once per run, not once per chunk.

Only the legs' ``v . u_i`` stays with numpy (its matmul, as ``_trace_scene.leg_frames``:
BLAS may round it differently from a sum of products), between the kernel that picks
the ``/tf`` steps (``tf_candidates``) and the one that renders.
"""

from __future__ import annotations

import numpy as np

from ._trace_layout import CHUNK_BYTES

__all__ = ["Source", "ProtoBody"]


class Source:
    """The per-sample arrays a trace step is made of, from a pipeline Result or one sample.

    Attributes are the arguments of ``_trace_kernels.gather_samples`` (and
    ``_trace_proto_kernels.render_body``): ``seg`` (n,) chunk-local segments, ``line`` and
    ``feed`` (m,) per segment (m may be 0), ``speed``, ``reachable``, ``kappa``, ``det``
    (n,), ``p``, ``rho``, ``rho_dot``, ``rho_ddot``, ``psi``, ``alpha`` (rad), ``bar_force``,
    ``stress``, ``buckling`` (n, 3), ``velocity_max``, ``acceleration_max`` (3,), ``p_k`` (n, 3)
    mm, and the whole-program offsets ``first_sample`` and ``first_segment``.
    """

    ARRAYS = ("seg", "line", "feed", "speed", "reachable", "kappa", "det", "p", "rho", "rho_dot",
              "rho_ddot", "psi", "alpha", "bar_force", "stress", "buckling")

    def __init__(self, **kw):
        self.__dict__.update(kw)

    @classmethod
    def of(cls, result, first_sample: int = 0, first_segment: int = 0) -> "Source":
        """The arrays of ``result`` (themselves where they already have the kernels' dtypes)."""
        smp, jt, plan, tp, m = result.samples, result.joints, result.plan, result.toolpath, result.machine

        def f64(a):  # as they are (the kinematics' (n, 3) arrays are column-major): no copy
            return np.asarray(a, dtype=np.float64)

        if len(tp):
            line, feed = np.asarray(tp.line), f64(tp.feed)
        else:
            line, feed = np.zeros(0, np.int64), np.zeros(0)
        return cls(seg=np.asarray(smp.segment), line=line, feed=feed, speed=f64(plan.speed),
                   reachable=np.asarray(jt.reachable, dtype=bool), kappa=f64(jt.kappa),
                   det=f64(jt.det), p=f64(smp.p), rho=f64(jt.rho), rho_dot=f64(plan.rho_dot),
                   rho_ddot=f64(plan.rho_ddot), psi=f64(jt.psi), alpha=f64(jt.alpha),
                   bar_force=f64(jt.bar_force), stress=f64(jt.stress), buckling=f64(jt.buckling_margin),
                   velocity_max=f64(m.velocity_max), acceleration_max=f64(m.acceleration_max),
                   p_k=f64(jt.p_k), first_sample=int(first_sample), first_segment=int(first_segment))

    def one(self, i: int) -> "Source":
        """Sample ``i`` alone, as copies (it keeps nothing of the arrays alive): its segment
        becomes segment 0 of the copy, ``first_segment`` moved to match."""
        s = int(self.seg[i])
        kw = {name: np.array(getattr(self, name)[i:i + 1]) for name in self.ARRAYS[3:]}
        kw["p_k"] = np.array(self.p_k[i:i + 1])
        has_seg = len(self.line) > 0
        return Source(seg=np.zeros(1, dtype=self.seg.dtype), line=np.array(self.line[s:s + 1] if has_seg else self.line),
                      feed=np.array(self.feed[s:s + 1] if has_seg else self.feed),
                      velocity_max=self.velocity_max.copy(), acceleration_max=self.acceleration_max.copy(),
                      first_sample=self.first_sample + int(i), first_segment=self.first_segment + s, **kw)

    def gather(self, idx, t, ns, F, I) -> None:
        """``_trace_kernels.gather_samples`` of the samples ``idx`` into ``F`` and ``I``."""
        from ._trace_kernels import gather_samples

        gather_samples(idx, t, ns, self.first_sample, self.seg, self.first_segment, self.line, self.feed,
                       self.speed, self.reachable, self.kappa, self.det, self.p, self.rho, self.rho_dot,
                       self.rho_ddot, self.psi, self.alpha, self.bar_force, self.stress, self.buckling,
                       self.velocity_max, self.acceleration_max, F, I)


#: use the generated rows of the default layout where they apply (False: always the
#: generic ``_row``; the tests compare both)
GENERATED = True

#: chunk buffers, reused once their chunk is written (orthopost._buffers)
_CHUNKS = None


def _chunk_pool():
    global _CHUNKS
    if _CHUNKS is None:
        from .._buffers import Recycler

        _CHUNKS = Recycler(keep=8)
    return _CHUNKS


class ProtoBody:
    """Writes the protobuf body's steps into chunks for ``writer`` (module docstring).

    Parameters
    ----------
    writer : ``_trace_mcap.BulkMcapWriter``
    layout : ``_trace_proto.ProtoStepLayout`` (the step and ``/tf`` templates)
    revolute_axes : (3, 3) float64, row i = u_i
    transform_rate_hz : float, the ``/tf`` rate
    chunk_bytes : int, the chunks' size limit (default :data:`CHUNK_BYTES`)
    """

    def __init__(self, writer, layout, revolute_axes, transform_rate_hz: float,
                 chunk_bytes: int = CHUNK_BYTES):
        from ._trace_kernels import SAMPLE_FLOATS, SAMPLE_INTS
        from ._trace_proto import TF_FLOATS, TF_INTS

        self.writer = writer
        self.limit = int(chunk_bytes)
        self.tf = layout.tf_channel is not None
        self.rate = float(transform_rate_hz)
        self.axes = np.ascontiguousarray(revolute_axes, dtype=np.float64)
        from ._trace_proto_kernels import STEP_KEY, TF_KEY

        self._templates = (*layout._step, *layout._tf)
        # the default layout's rows have their holes written out (generated code)
        self._special = (GENERATED and layout.step_key == STEP_KEY, GENERATED and layout.tf_key == TF_KEY)
        group = layout.width + layout.tf_width  # a step and its /tf at full width
        if group > self.limit // 2:
            raise ValueError(f"trace chunks of {self.limit} bytes are too small for steps of {group} bytes")
        self.cap = self.limit + group
        # records in a chunk: at most its bytes over the shortest record (every optional field
        # left out), plus one step's
        self.max_records = self.cap // max(layout.min_record, 1) + len(layout.channels) + 2
        self._F1, self._I1 = np.empty((1, len(SAMPLE_FLOATS))), np.empty((1, len(SAMPLE_INTS)), np.int64)
        self._TF1, self._TI1 = np.zeros((1, len(TF_FLOATS))), np.zeros((1, len(TF_INTS)), np.int64)
        self._q = np.empty(4)
        self.prev_bin = None  # /tf interval of the latest step
        self._scratch = None  # the /tf candidates' arrays (_tf_scratch)
        self._chunk = None  # (data, lengths, channels, times) of the chunk being filled
        self.pos = self.k = 0

    def _tf_scratch(self, n: int):
        """(sel (n,), V (3, n, 3), VU (3, n)) for ``tf_candidates``, kept from call to call
        (fresh arrays of this size every streamed chunk cost page faults, ~10 MB a chunk)."""
        if self._scratch is None or len(self._scratch[0]) < n:
            cap = max(n, 2 * (0 if self._scratch is None else len(self._scratch[0])), 1024)
            self._scratch = (np.empty(cap, np.int64), np.empty((3, cap, 3)), np.empty((3, cap)))
        return self._scratch

    def _new_chunk(self):
        """Buffers for one chunk: its bytes and per record length, channel and log time,
        carved out of one pooled buffer (free again when the chunk is written)."""
        nb = -(-self.cap // 8) * 8
        buf = _chunk_pool().take(nb + 3 * 8 * self.max_records)
        raw = buf.view(np.uint8)
        meta = buf[nb // 8:nb // 8 + 3 * self.max_records].view(np.int64).reshape(3, self.max_records)
        return raw[:self.cap], meta[0], meta[1], meta[2]

    def add(self, src: Source, idx, t, ns, *, last: bool = False) -> None:
        """Write steps: samples ``idx`` of ``src`` at times ``t`` (s) and log times ``ns``
        (``last``: they end the program, the last one gets a ``/tf``)."""
        from ._trace_proto_kernels import FULL, U32_RANGE, render_body, tf_candidates

        idx = np.ascontiguousarray(idx, dtype=np.int64)
        t = np.ascontiguousarray(t, dtype=np.float64)
        ns = np.ascontiguousarray(ns, dtype=np.int64)
        n = len(idx)
        if n == 0:
            return
        sel, V, VU = self._tf_scratch(n if self.tf else 0)
        m = 0
        if self.tf:
            m, b = tf_candidates(t, self.rate, 0.0 if self.prev_bin is None else self.prev_bin,
                                 self.prev_bin is not None, last, idx, src.p_k, src.rho, sel, V)
            for i in range(3):  # v . u_i by numpy's matmul (module docstring)
                VU[i, :m] = V[i, :m] @ self.axes[i]
        else:
            b = float(np.floor(t[-1] * self.rate))
        self.prev_bin = float(b)
        if self._chunk is None:
            self._chunk = self._new_chunk()
        r = j = 0
        while True:
            data, lengths, channels, times = self._chunk
            status, r, j, pos, k, cut_pos, cut_k = render_body(
                data, self.limit, self.pos, self.k, lengths, channels, times, r, idx, t, ns,
                src.first_sample, src.seg, src.first_segment, src.line, src.feed, src.speed, src.reachable,
                src.kappa, src.det, src.p, src.rho, src.rho_dot, src.rho_ddot, src.psi, src.alpha,
                src.bar_force, src.stress, src.buckling, src.velocity_max, src.acceleration_max, src.p_k,
                sel, m, j, V, VU, self.axes, self._F1, self._F1.view(np.int64), self._I1, self._TF1,
                self._TF1.view(np.int64), self._TI1, self._q, *self._templates, *self._special)
            if status < 0:
                raise ValueError("a sample index or line number does not fit the protobuf trace's fixed32 "
                                 "field" if status == U32_RANGE else "a /tf time does not fit its 5-byte varint")
            self.pos, self.k = pos, k
            if status != FULL:
                return
            # the chunk is full: hand it on, the records past the cut start the next one
            nxt = self._new_chunk()
            c, ck = pos - cut_pos, k - cut_k
            nxt[0][:c] = data[cut_pos:pos]
            for a, b_ in zip(nxt[1:], (lengths, channels, times)):
                a[:ck] = b_[cut_k:k]
            self.writer.add_chunk(data[:cut_pos], channels[:cut_k], times[:cut_k], lengths[:cut_k])
            self._chunk, self.pos, self.k = nxt, c, ck

    def flush(self) -> None:
        """Write the chunk being filled (the body ends here)."""
        if self._chunk is not None and self.k:
            data, lengths, channels, times = self._chunk
            self.writer.add_chunk(data[:self.pos], channels[:self.k], times[:self.k], lengths[:self.k])
        self._chunk, self.pos, self.k = None, 0, 0
