"""Laying out the trace's messages: the per-sample steps rendered in bulk, cut into chunks.

A **step** is one kept sample: one message on each per-sample topic present
(``/path``, ``/joints``, ``/conditioning``, ``/bars``, in that order), then, at
the steps ``/tf`` keeps, a ``foxglove.FrameTransforms`` message.  All the
per-sample messages of a step are *one* row of a :class:`StepLayout`
template -- the binary Message record headers included -- so a block of steps
renders into one buffer in one compiled pass (``_trace_kernels.render_rows``)
over its rows, every value of every topic formatted in place.  ``/tf`` rows, rendered by a
template of their own, are written in place right after their steps, so a
block's messages are one buffer in file order without any join.

A :class:`Chunker` takes the messages in file order, in pieces of any size,
and cuts them greedily into chunks of at most :data:`CHUNK_BYTES` (a message
larger than that gets a chunk of its own).  Where the cuts fall depends only
on the sequence of messages, never on how it was handed over: a trace
written chunk by chunk (streaming) gets the same chunks as one written at once.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from ._trace_json import Hole, Template
from ._trace_mcap import BulkMcapWriter, message_headers

__all__ = ["CHUNK_BYTES", "RENDER_BYTES", "Piece", "StepLayout", "Chunker", "sparse_piece"]

#: target uncompressed size of a chunk (bytes); zstd level 1 compresses 4 MiB
#: chunks a little better than 1 MiB ones, and the per-chunk work is amortized
CHUNK_BYTES = 4 << 20
#: bytes of step messages rendered per numpy pass (larger passes amortize numpy's per-call cost)
RENDER_BYTES = 16 << 20

_OP_MESSAGE = 0x05
_MESSAGE_FIXED = 2 + 4 + 8 + 8  # Message record content before the payload


@dataclass
class Piece:
    """Consecutive Message records: their bytes and, per message, channel, log time, record length."""

    data: np.ndarray  # (bytes,) uint8
    channel: np.ndarray  # (k,) int64
    log_time: np.ndarray  # (k,) int64 ns
    length: np.ndarray  # (k,) int64

    def __len__(self) -> int:
        return len(self.channel)


def _record_template(channel: int, json_parts: list, json_width: int) -> list:
    """Template parts of one whole Message record: header (log and publish time holes) + JSON."""
    head = struct.pack("<BQHI", _OP_MESSAGE, _MESSAGE_FIXED + json_width, channel, 0)
    return [head, Hole("t"), Hole("t"), *json_parts]


class StepLayout:
    """Renders steps: the sample topics' records as one template row, ``/tf`` records beside.

    Parameters
    ----------
    sample : list of (channel id, JSON template parts, column names) for the
        per-sample topics present, in file order; the names give the column
        of each hole, in order
    tf : (channel id, JSON template) of ``/tf``, or None
    """

    def __init__(self, sample, tf=None):
        from ._trace_kernels import SAMPLE_FLOATS, SAMPLE_INTS

        parts, names, self.channels, self.lengths = [], [], [], []
        for cid, json_parts, cols in sample:
            width = Template(json_parts).width
            parts += _record_template(cid, json_parts, width)
            names += ["ns", "ns", *cols]
            self.channels.append(cid)
            self.lengths.append(31 + width)
        self.step = Template(parts) if sample else None
        self.names = names
        # each hole's column in the matrices of _trace_kernels.gather_samples
        self.columns = np.array([SAMPLE_FLOATS.index(name) if hole.kind == "f" else SAMPLE_INTS.index(name)
                                 for name, hole in zip(names, self.step.holes)] if sample else [],
                                dtype=np.int64)
        self.width = sum(self.lengths)
        self.tf_channel = tf[0] if tf else None
        self.tf = Template(_record_template(tf[0], list(tf[1].parts), tf[1].width)) if tf else None
        self.tf_width = self.tf.width if tf else 0

    def steps_per_block(self) -> int:
        return int(min(max(1, RENDER_BYTES // max(self.width + self.tf_width // 10, 1)), 1 << 17))

    def render(self, F: np.ndarray, I: np.ndarray, tf_rows: np.ndarray, tf_columns) -> Piece:
        """The records of ``n`` steps.

        Parameters
        ----------
        F, I : (n, .) float64 and int64, the steps' fields (``_trace_kernels.gather_samples``;
            ``I[:, 0]`` is each step's log time, ns)
        tf_rows : (m,) int, increasing, the steps that carry a ``/tf`` message
        tf_columns : the ``/tf`` JSON template's columns for those m steps
        """
        ns = I[:, 0]
        n, m = len(ns), len(tf_rows)
        s = len(self.channels)
        tf_rows = np.asarray(tf_rows, dtype=np.int64)
        w, wt = self.width, self.tf_width
        # step r starts after r steps and the /tf messages of the steps before it; each
        # /tf message right after its step: rows rendered in place, nothing joined after
        tf_before = np.zeros(n, dtype=np.int64)
        if m:
            np.add.at(tf_before, tf_rows[tf_rows + 1 < n] + 1, 1)
            np.cumsum(tf_before, out=tf_before)
        step_off = np.arange(n, dtype=np.int64) * w + tf_before * wt
        data = np.empty(n * w + m * wt, dtype=np.uint8)
        if self.step is not None and n:
            self.step.render_matrix_at(data, step_off, F, I, self.columns)
        if m:
            t = ns[tf_rows]
            self.tf.render_at(data, step_off[tf_rows] + w, [t, t, *tf_columns])
        present = np.zeros((n, s + 1), dtype=bool)
        present[:, :s] = True
        present[tf_rows, s] = True
        flat_present = present.reshape(-1)
        channel = np.tile(np.array([*self.channels, self.tf_channel or 0], dtype=np.int64), n)[flat_present]
        length = np.tile(np.array([*self.lengths, self.tf_width], dtype=np.int64), n)[flat_present]
        log_time = np.repeat(np.asarray(ns, dtype=np.int64), s + 1)[flat_present]
        return Piece(data, channel, log_time, length)


def sparse_piece(items) -> Piece:
    """Messages given one by one: ``items`` of (channel, log time ns, payload bytes)."""
    datas, chans, times, lens = [], [], [], []
    for channel, log_time, payload in items:
        head = message_headers(channel, np.array([log_time], dtype=np.int64), len(payload))
        datas += [head.tobytes(), payload]
        chans.append(channel)
        times.append(log_time)
        lens.append(31 + len(payload))
    return Piece(np.frombuffer(b"".join(datas), dtype=np.uint8), np.array(chans, dtype=np.int64),
                 np.array(times, dtype=np.int64), np.array(lens, dtype=np.int64))


def join_pieces(pieces) -> Piece:
    pieces = [p for p in pieces if len(p)]
    if not pieces:
        return Piece(np.zeros(0, np.uint8), *(np.zeros(0, np.int64) for _ in range(3)))
    if len(pieces) == 1:
        return pieces[0]
    return Piece(np.concatenate([p.data for p in pieces]),
                 *(np.concatenate([getattr(p, f) for p in pieces]) for f in ("channel", "log_time", "length")))


class Chunker:
    """Cuts a stream of messages into chunks for ``writer`` (see the module docstring)."""

    def __init__(self, writer: BulkMcapWriter, chunk_bytes: int = CHUNK_BYTES):
        self.writer = writer
        self.chunk_bytes = chunk_bytes
        self._pending: list[tuple] = []  # (data, channel, log_time, length) slices
        self._size = 0

    def add(self, piece: Piece) -> None:
        k = len(piece)
        if k == 0:
            return
        off = np.zeros(k + 1, dtype=np.int64)
        np.cumsum(piece.length, out=off[1:])
        i = 0
        while i < k:
            room = self.chunk_bytes - self._size
            # messages i..j-1 fit in the room left
            j = int(np.searchsorted(off, off[i] + room, side="right")) - 1
            if j == i and self._size == 0:
                j = i + 1  # one message larger than a chunk gets a chunk of its own
            if j == i:
                self.flush()
                continue
            self._pending.append((piece.data[off[i]:off[j]], piece.channel[i:j], piece.log_time[i:j],
                                  piece.length[i:j]))
            self._size += int(off[j] - off[i])
            i = j
            if self._size >= self.chunk_bytes or i < k:
                self.flush()

    def flush(self) -> None:
        """Write the messages pending as one chunk."""
        if not self._pending:
            return
        p = self._pending
        data = p[0][0] if len(p) == 1 else np.concatenate([x[0] for x in p])
        channel, log_time, length = (np.concatenate([x[f] for x in p]) for f in (1, 2, 3))
        self.writer.add_chunk(data, channel, log_time, length)
        self._pending, self._size = [], 0
