"""Laying out the trace's messages in time order, chunk by chunk.

Per-sample channels ("bulk": one message per kept sample, or per kept
transform sample) are rendered block by block from their templates into one
``(steps, bytes)`` array, every step's records side by side, so a block's
records in file order are that array's bytes (minus the records of channels
absent at a step).  Sparse messages (scenes, logs, the static transform) are
spliced in after every step of the same or earlier time; the result is cut
into chunks of about :data:`CHUNK_BYTES`.
"""

from __future__ import annotations

from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ._trace_json import Template
from ._trace_mcap import BulkMcapWriter, message_headers

__all__ = ["Bulk", "Sparse", "write_messages", "CHUNK_BYTES", "RENDER_BYTES"]

#: target uncompressed size of a chunk (bytes)
CHUNK_BYTES = 1 << 20
#: bytes of messages rendered per numpy pass (larger passes amortize numpy's per-call cost)
RENDER_BYTES = 4 << 20


@dataclass
class Bulk:
    """Messages of one channel, one per kept step (a subset of the steps)."""

    channel: int
    template: Template
    columns: object  # columns(lo, hi) -> one array per hole, for messages lo..hi-1
    step: np.ndarray  # (n,) int64, index into the step list, increasing

    @property
    def record_len(self) -> int:
        return 31 + self.template.width


@dataclass
class Sparse:
    channel: int
    log_time: int
    data: bytes


def _render_steps(bulks: list[Bulk], step_ns: np.ndarray, a: int, b: int):
    """Message records of every bulk channel for steps [a, b), in file order.

    Returns a piece ``(data, channel, log_time, length, step)``: the records'
    bytes (uint8) and, per message, its channel, log time, record length and step.
    """
    width = sum(bk.record_len for bk in bulks)
    full = np.empty((b - a, width), dtype=np.uint8)
    present = np.zeros((b - a, len(bulks)), dtype=bool)
    col = 0
    for j, bk in enumerate(bulks):
        lo, hi = np.searchsorted(bk.step, [a, b])
        if hi > lo:
            rows = bk.step[lo:hi] - a
            head = message_headers(bk.channel, step_ns[bk.step[lo:hi]], bk.template.width)
            cols = bk.columns(lo, hi)
            if hi - lo == b - a:  # every step present: render in place
                full[:, col:col + 31] = head
                bk.template.render(cols, out=full[:, col + 31:col + bk.record_len])
            else:
                full[rows, col:col + 31] = head
                full[rows, col + 31:col + bk.record_len] = bk.template.render(cols)
            present[rows, j] = True
        col += bk.record_len
    lens = np.array([bk.record_len for bk in bulks], dtype=np.int64)
    if present.all():
        data = full.reshape(-1)
    elif present[:, :-1].all():
        data = _interleave_last(full, present[:, -1], int(lens[-1]))
    else:
        data = full[np.repeat(present, lens, axis=1)]
    flat = present.reshape(-1)
    channel = np.tile(np.array([bk.channel for bk in bulks], dtype=np.int64), b - a)[flat]
    log_time = np.repeat(step_ns[a:b], len(bulks))[flat]
    length = np.tile(lens, b - a)[flat]
    step = np.repeat(np.arange(a, b, dtype=np.int64), len(bulks))[flat]
    return data, channel, log_time, length, step


def _interleave_last(full: np.ndarray, has_last: np.ndarray, last_len: int) -> np.ndarray:
    """Bytes of ``full`` (steps, width) without the last channel's columns where it is absent.

    The usual case (every channel at every step but ``/tf``, at a tenth of the
    steps) as contiguous runs joined once, instead of a byte mask over the block.
    """
    steps, width = full.shape
    head = width - last_len
    rows = np.nonzero(has_last)[0]
    flat = full.reshape(-1)
    pieces, prev = [], 0
    for r in rows.tolist():
        if r > prev:  # steps prev..r-1 without the last channel
            pieces.append(full[prev:r, :head].reshape(-1))
        pieces.append(flat[r * width:(r + 1) * width])  # step r, with it
        prev = r + 1
    if prev < steps:
        pieces.append(full[prev:, :head].reshape(-1))
    return np.concatenate(pieces) if pieces else np.zeros(0, dtype=np.uint8)


def _sparse_piece(s: Sparse):
    head = message_headers(s.channel, np.array([s.log_time], dtype=np.int64), len(s.data))
    return (np.concatenate([head.reshape(-1), np.frombuffer(s.data, dtype=np.uint8)]),
            np.array([s.channel], dtype=np.int64), np.array([s.log_time], dtype=np.int64),
            np.array([31 + len(s.data)], dtype=np.int64), None)


def _slice(piece, i: int, j: int):
    """Messages [i, j) of a piece."""
    data, channel, log_time, length, step = piece
    off = np.concatenate([[0], np.cumsum(length)])
    return (data[off[i]:off[j]], channel[i:j], log_time[i:j], length[i:j],
            None if step is None else step[i:j])


def _pieces(bulks, step_ns, sparse: list[Sparse]):
    """Yield pieces of messages in file (time) order: bulk steps rendered in large
    blocks (numpy's per-call cost amortized), sparse messages spliced in."""
    n_steps = len(step_ns)
    sparse = sorted(sparse, key=lambda s: s.log_time)
    # a sparse message goes after every step of the same or earlier time
    pos = np.searchsorted(step_ns, [s.log_time for s in sparse], side="right").tolist()
    per_step = max(sum(bk.record_len for bk in bulks), 1)
    steps_per_block = int(min(max(1, RENDER_BYTES // per_step), 65536))
    blocks = [(a, min(n_steps, a + steps_per_block)) for a in range(0, n_steps, steps_per_block)] if bulks else []
    k = 0
    # blocks are rendered one ahead on a worker thread (numpy releases the GIL),
    # while this thread hands the previous block to the chunk writer
    with ThreadPoolExecutor(max_workers=1) as pool:
        ahead = deque(pool.submit(_render_steps, bulks, step_ns, a, b) for a, b in blocks[:2])
        for i, (a, b) in enumerate(blocks):
            piece = ahead.popleft().result()
            if i + 2 < len(blocks):
                ahead.append(pool.submit(_render_steps, bulks, step_ns, *blocks[i + 2]))
            yield from _splice(piece, a, b, sparse, pos, k)
            k = _consumed(sparse, pos, k, b)
    for s in sparse[k:]:
        yield _sparse_piece(s)


def _consumed(sparse, pos, k, b):
    """Index of the first sparse message that goes after step ``b - 1``."""
    while k < len(sparse) and pos[k] < b:
        k += 1
    return k


def _splice(piece, a, b, sparse, pos, k):
    """The messages of steps [a, b) with the sparse messages that fall among them."""
    while k < len(sparse) and pos[k] <= a:
        yield _sparse_piece(sparse[k])
        k += 1
    start = 0
    while k < len(sparse) and pos[k] < b:
        cut = int(np.searchsorted(piece[4], pos[k]))
        if cut > start:
            yield _slice(piece, start, cut)
        yield _sparse_piece(sparse[k])
        start = cut
        k += 1
    if start < len(piece[1]):
        yield _slice(piece, start, len(piece[1])) if start else piece


def write_messages(writer: BulkMcapWriter, bulks, step_ns, sparse: list[Sparse]) -> None:
    """Lay out every message in time order and hand them to ``writer`` in ~CHUNK_BYTES chunks."""
    pending, size = [], 0

    def flush():
        nonlocal pending, size
        if pending:
            data = np.concatenate([p[0] for p in pending]) if len(pending) > 1 else pending[0][0]
            channel = np.concatenate([p[1] for p in pending])
            log_time = np.concatenate([p[2] for p in pending])
            length = np.concatenate([p[3] for p in pending])
            writer.add_chunk(data, channel, log_time, np.cumsum(length) - length)
        pending, size = [], 0

    for piece in _pieces(bulks, step_ns, sparse):
        while len(piece[1]):
            room = CHUNK_BYTES - size
            cum = np.cumsum(piece[3])
            take = int(np.searchsorted(cum, room, side="right"))
            if take == 0 and size == 0:
                take = 1  # one message larger than a chunk gets a chunk of its own
            if take == 0:
                flush()
                continue
            head = piece if take == len(piece[1]) else _slice(piece, 0, take)
            pending.append(head)
            size += int(cum[take - 1])
            piece = _slice(piece, take, len(piece[1])) if take < len(piece[1]) else ((), (), (), (), None)
            if size >= CHUNK_BYTES or len(piece[1]):
                flush()
    flush()
