"""An MCAP writer for messages laid out in bulk by numpy.

Why not ``mcap.writer.Writer.add_message``: it does Python work per message
(a record object, a struct pack per field, index bookkeeping) and tops out
near 250 k messages/s on this project's machines before any JSON is built;
the trace needs >= 500 k/s.  Here a whole chunk's Message records arrive as
one byte buffer with numpy arrays of channel ids, log times and record lengths
(see :func:`message_headers`); the chunk's MessageIndex records are made by a
compiled pass (``_trace_proto_kernels.message_indexes``) on the compression
workers; everything else -- Header, Schema, Channel, Chunk, ChunkIndex,
Attachment, Metadata, Statistics, summary, Footer -- is serialized by the
``mcap`` package's own record classes, and the file layout follows the MCAP
specification:

    magic, Header, Schema*, Channel*, (Chunk, MessageIndex*)*, Attachment*,
    Metadata*, DataEnd  |  summary: Schema*, Channel*, Statistics, ChunkIndex*,
    AttachmentIndex*, MetadataIndex*, SummaryOffset*  |  Footer, magic

CRCs: every chunk's uncompressed CRC, the data-section CRC in DataEnd, the
summary CRC in the Footer, and each attachment's CRC.  Two independent readers
check the result in the tests (Python ``mcap`` with CRC validation and npm
``@mcap/core``).
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import struct
import threading
import zlib
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from typing import BinaryIO

import numpy as np
import zstandard

try:  # ISA-L's CRC-32: the same values as zlib's, ~5x faster (SIMD)
    from isal.isal_zlib import crc32
except ImportError:  # pragma: no cover - isal is a dependency; zlib gives the same bytes
    from zlib import crc32
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

__all__ = ["BulkMcapWriter", "MESSAGE_HEADER", "message_headers"]

MAGIC = b"\x89MCAP0\r\n"
#: zstd parameters of the trace's chunks (the default, ``zstd_level=None``): the "fast"
#: strategy of level 1 with a 1 KiB-entry hash table (``hash_log`` 10 instead of level 1's
#: 14) and a 512 KiB window.  On trace JSON the small table stays in the core's cache and
#: still finds the repeats that matter (every message's field names a row before):
#: 1.2-1.8x level 1's speed here, and as small or smaller files (10.97x against 10.20x
#: on 100 Hz chunks, 9.0x against 7.9x on an HSM program's, 8.4x against 8.7x at 1 kHz).
#: Any zstd decoder reads them (a window of 2**19 bytes, far below every decoder's limit).
FAST_PARAMETERS = dict(window_log=19, hash_log=10, chain_log=16, search_log=1, min_match=7,
                       target_length=0)
#: zstd parameters of protobuf chunks: FAST_PARAMETERS with an acceleration of 8
#: (``target_length`` of the fast strategy: the search steps over bytes faster where it
#: finds no match).  Binary doubles have few repeats: on an HSM program's protobuf chunks
#: 0.78 ns/byte at ratio 1.72, against FAST_PARAMETERS' 1.8-2.5 ns/byte at ratio 1.87
#: (docs/trace.md, "Speed")
PROTO_PARAMETERS = dict(FAST_PARAMETERS, target_length=8)
#: chunks compressed at once (each on its own thread)
COMPRESS_THREADS = 2

#: Message record header: opcode, record length, channel id, sequence, log time, publish time
MESSAGE_HEADER = np.dtype([("op", "u1"), ("len", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                           ("log_time", "<u8"), ("publish_time", "<u8")])
assert MESSAGE_HEADER.itemsize == 31
_MESSAGE_FIXED = 2 + 4 + 8 + 8  # record content before the payload


def message_headers(channel: int, log_time: np.ndarray, payload_len: int | np.ndarray) -> np.ndarray:
    """(n, 31) uint8: Message record headers for ``n`` messages of one channel.

    ``log_time`` (n,) int64 ns is also used as publish time.
    """
    n = len(log_time)
    h = np.empty(n, dtype=MESSAGE_HEADER)
    h["op"] = Opcode.MESSAGE
    h["len"] = _MESSAGE_FIXED + np.asarray(payload_len, dtype=np.uint64)
    h["channel"] = channel
    h["sequence"] = 0
    h["log_time"] = log_time
    h["publish_time"] = log_time
    return h.view(np.uint8).reshape(n, MESSAGE_HEADER.itemsize)


class _DirectSink:
    """Sequential writes to a file descriptor opened for writing at offset 0, through
    ``O_DIRECT`` (Linux): the bytes are copied into page-aligned staging buffers and
    each full buffer is written on an I/O thread, bypassing the page cache.

    Why: a trace is GBs (a 1 M-line post: ~2.8 GB), and a buffered write costs the
    writer the copy into the page cache, the allocation and accounting of its pages
    and, when memory is short, their reclaim: 0.3-2.8 CPU-ns per byte on this project's
    machines against ~0.05 for ``O_DIRECT`` plus the copy into the staging buffer
    (docs/trace.md, "Speed").  The file's bytes are the same either way.

    :meth:`close` writes the last, partial block with ``O_DIRECT`` cleared (a direct
    write must be whole blocks), after which the descriptor is an ordinary one again.
    :meth:`open` returns None where ``O_DIRECT`` cannot be set (not Linux, tmpfs, a
    file object without a descriptor); a direct write the file system refuses (EINVAL)
    turns the rest into ordinary writes.
    """

    BLOCK = 4096  # every direct write: a multiple of it, from an address aligned to it
    SIZE = 8 << 20  # one staging buffer
    COUNT = 3  # staging buffers: one filling, the others written

    @classmethod
    def open(cls, f: BinaryIO):
        flag = getattr(os, "O_DIRECT", 0)
        if not flag or os.environ.get("ORTHOPOST_TRACE_DIRECT", "1") == "0":
            return None
        try:
            fd = f.fileno()
            f.flush()
            if os.lseek(fd, 0, os.SEEK_CUR) != 0:
                return None
            import fcntl

            flags = fcntl.fcntl(fd, fcntl.F_GETFL)
            fcntl.fcntl(fd, fcntl.F_SETFL, flags | flag)
        except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
            return None
        return cls(fd, flags)

    def __init__(self, fd: int, flags: int):
        import mmap

        self.fd, self._flags = fd, flags
        self.direct = True
        self._free = deque(np.frombuffer(mmap.mmap(-1, self.SIZE), dtype=np.uint8) for _ in range(self.COUNT))
        self._buf = self._free.popleft()
        self._fill = 0
        self._io = ThreadPoolExecutor(max_workers=1, thread_name_prefix="orthopost-trace-io")
        self._jobs: deque = deque()  # (future, buffer) in write order

    def write(self, data) -> None:
        src = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data.reshape(-1).view(np.uint8)
        n, at = len(src), 0
        while at < n:
            take = min(n - at, self.SIZE - self._fill)
            self._buf[self._fill:self._fill + take] = src[at:at + take]
            self._fill += take
            at += take
            if self._fill == self.SIZE:
                self._submit()

    def _submit(self) -> None:
        buf, size = self._buf, self._fill
        self._jobs.append((self._io.submit(self._write_all, buf, size), buf))
        while not self._free:
            job, done = self._jobs.popleft()
            job.result()  # raises the I/O thread's error here
            self._free.append(done)
        self._buf, self._fill = self._free.popleft(), 0

    def _write_all(self, buf: np.ndarray, size: int) -> None:
        """Write ``buf[:size]`` (the I/O thread, in order; size a multiple of BLOCK unless
        the direct writes were given up)."""
        view = memoryview(buf)[:size]
        while len(view):
            try:
                n = os.write(self.fd, view)
            except OSError as e:
                if e.errno != errno.EINVAL or not self.direct:
                    raise
                self._undirect()  # the file system takes no direct writes: ordinary ones
                continue
            if n <= 0:
                raise OSError(errno.EIO, "the trace file took no bytes")
            view = view[n:]
            if len(view) and self.direct:
                self._undirect()  # a short direct write leaves an unaligned offset

    def _undirect(self) -> None:
        import fcntl

        fcntl.fcntl(self.fd, fcntl.F_SETFL, self._flags)
        self.direct = False

    def close(self) -> None:
        """Write everything staged and clear ``O_DIRECT`` (the descriptor stays open)."""
        try:
            whole = self._fill // self.BLOCK * self.BLOCK
            rest = self._buf[whole:self._fill].copy()
            if whole:
                self._fill = whole
                buf = self._buf
                self._jobs.append((self._io.submit(self._write_all, buf, whole), buf))
            while self._jobs:
                self._jobs.popleft()[0].result()
            if self.direct:
                self._undirect()
            if len(rest):
                self._write_all(rest, len(rest))
        finally:
            self._io.shutdown(wait=True)

    def abort(self) -> None:
        """Stop after an error (the file is about to be deleted)."""
        self._io.shutdown(wait=True, cancel_futures=True)
        self._jobs.clear()
        with contextlib.suppress(OSError):
            if self.direct:
                self._undirect()


class _CrcStream:
    """Write-through wrapper that tracks the offset and the running CRC of what was written
    (to a :class:`_DirectSink` where one can be opened, else to the file object)."""

    def __init__(self, f: BinaryIO):
        self.f = f
        self.pos = 0
        self.crc = 0
        self.sink = _DirectSink.open(f)

    def write(self, data) -> None:
        if self.sink is not None:
            self.sink.write(data)
        else:
            self.f.write(data)
        self.pos += len(data)
        self.crc = crc32(data, self.crc)

    def close(self) -> None:
        if self.sink is not None:
            self.sink.close()
            self.sink = None

    def abort(self) -> None:
        if self.sink is not None:
            self.sink.abort()
            self.sink = None


class BulkMcapWriter:
    """Writes one MCAP file; call in order: schemas/channels, chunks, attachments/metadata, finish.

    Parameters
    ----------
    f : binary file open for writing
    zstd_level : zstd compression level of the chunks, or None (the default) for
        :data:`FAST_PARAMETERS`
    library : the Header's library string
    compression : the chunks' compression: ``"zstd"`` (the default), ``"lz4"`` (an LZ4
        frame, the MCAP specification's lz4) or ``""`` (none)
    zstd_parameters : the zstd parameters when ``zstd_level`` is None (default
        :data:`FAST_PARAMETERS`)
    """

    def __init__(self, f: BinaryIO, *, zstd_level: int | None = None, library: str = "orthopost",
                 profile: str = "", compression: str = "zstd", zstd_parameters: dict | None = None):
        if compression not in ("zstd", "lz4", ""):
            raise ValueError(f"unknown chunk compression {compression!r}")
        self._compression = compression
        self._zstd_parameters = dict(FAST_PARAMETERS if zstd_parameters is None else zstd_parameters)
        self._out = _CrcStream(f)
        self._rb = RecordBuilder()
        self._zstd_level = zstd_level
        # chunks are compressed (and CRC'd) on worker threads while the caller
        # lays out the next ones (zstd and zlib release the GIL); each chunk is
        # compressed on its own and written in call order, so the bytes never
        # depend on the threads' timing
        self._pool = ThreadPoolExecutor(max_workers=COMPRESS_THREADS)
        self._local = threading.local()  # each worker's zstd compressor
        self._pending: deque = deque()
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}
        self._n_messages = 0
        self._t0: int | None = None
        self._t1 = 0
        self._out.write(MAGIC)
        self._emit(Header(profile=profile, library=library))

    # -- records ------------------------------------------------------------
    def _emit(self, record) -> int:
        """Serialize ``record`` to the file; returns its length."""
        record.write(self._rb)
        data = self._rb.end()
        self._out.write(data)
        return len(data)

    def close(self) -> None:
        """Stop the compression and I/O threads without finishing the file (after an error)."""
        self._pool.shutdown(cancel_futures=True)
        self._out.abort()

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._emit(schema)
        return schema.id

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: dict[str, str] | None = None) -> int:
        channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata=dict(metadata or {}))
        self._channels.append(channel)
        self._counts[channel.id] = 0
        self._emit(channel)
        return channel.id

    def add_chunk(self, records, channel: np.ndarray, log_time: np.ndarray, length: np.ndarray) -> None:
        """Queue one chunk (compressed, CRC'd and indexed in the background, written in call order).

        Parameters
        ----------
        records : bytes-like, the chunk's uncompressed content: Message records only (not
            copied: it must stay unchanged until the chunk is written)
        channel : (k,) int, channel id of each message, in file order
        log_time : (k,) int64 ns, log time of each message (non-decreasing)
        length : (k,) int64, length in bytes of each Message record (they fill ``records``)
        """
        if len(channel) == 0:
            return
        records = np.ascontiguousarray(records, dtype=np.uint8)  # zstd and zlib read it in place
        channel = np.ascontiguousarray(channel, dtype=np.int64)
        log_time = np.ascontiguousarray(log_time, dtype=np.int64)
        job = self._pool.submit(self._compress, records, channel, log_time,
                                np.ascontiguousarray(length, dtype=np.int64))
        self._pending.append((job, len(records), int(log_time[0]), int(log_time[-1])))
        while len(self._pending) > COMPRESS_THREADS + 1:
            self._write_chunk(*self._pending.popleft())

    def _compress(self, records: np.ndarray, channel, log_time, length):
        """A worker's job: (the compressed records, their CRC, (the chunk's MessageIndex
        records, the channels present, where each one's record starts, its messages))."""
        from ._trace_proto_kernels import message_indexes

        k = len(channel)
        most = min(k, int(channel.max()) + 1)  # channels present, at most
        index = np.empty(15 * most + 16 * k, dtype=np.uint8)
        ids, starts, counts = (np.empty(most, np.int64) for _ in range(3))
        size, c = message_indexes(channel, log_time, length, index, ids, starts, counts)
        index = (index[:size], ids[:c].tolist(), starts[:c].tolist(), counts[:c].tolist())
        if self._compression == "":
            return records, crc32(records), index
        if self._compression == "lz4":
            import lz4.frame

            return lz4.frame.compress(records, compression_level=0, store_size=False), crc32(records), index
        # one compressor per worker thread, reused chunk after chunk (its tables and window
        # allocated once; each compress() is a frame of its own: the same bytes)
        cctx = getattr(self._local, "cctx", None)
        if cctx is None:
            if self._zstd_level is None:
                params = zstandard.ZstdCompressionParameters(strategy=zstandard.STRATEGY_FAST,
                                                             **self._zstd_parameters)
                cctx = zstandard.ZstdCompressor(compression_params=params)
            else:
                cctx = zstandard.ZstdCompressor(level=self._zstd_level)
            self._local.cctx = cctx
        return cctx.compress(records), crc32(records), index

    def _drain(self) -> None:
        while self._pending:
            self._write_chunk(*self._pending.popleft())

    def _write_chunk(self, job, size, t0, t1) -> None:
        compressed, crc, (index, ids, starts, counts) = job.result()
        start = self._out.pos
        # the Chunk record as mcap's Chunk.write lays it out (same bytes), its data written
        # as they are instead of copied twice through a RecordBuilder
        comp = self._compression.encode()
        n = len(compressed)
        length = 8 + 8 + 8 + 4 + 4 + len(comp) + 8 + n
        self._out.write(struct.pack("<BQQQQII", Opcode.CHUNK, length, t0, t1, size, crc, len(comp))
                        + comp + struct.pack("<Q", n))
        self._out.write(compressed)
        length += 9
        # one MessageIndex record per channel present in the chunk, in channel id order
        # (made on the worker: _trace_proto_kernels.message_indexes)
        index_start = self._out.pos
        self._out.write(index)
        offsets = {cid: index_start + a for cid, a in zip(ids, starts)}
        for cid, m in zip(ids, counts):
            self._counts[cid] += m
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=t0, message_end_time=t1, chunk_start_offset=start,
            chunk_length=length, message_index_offsets=offsets,
            message_index_length=len(index), compression=self._compression,
            compressed_size=n, uncompressed_size=size))
        self._n_messages += sum(counts)
        self._t0 = t0 if self._t0 is None else min(self._t0, t0)
        self._t1 = max(self._t1, t1)

    def add_attachment(self, name: str, media_type: str, data: bytes, *, log_time: int = 0,
                       create_time: int = 0) -> None:
        self._drain()
        offset = self._out.pos
        length = self._emit(Attachment(create_time=create_time, log_time=log_time, name=name,
                                       media_type=media_type, data=data))
        self._attachment_indexes.append(AttachmentIndex(
            offset=offset, length=length, log_time=log_time, create_time=create_time,
            data_size=len(data), name=name, media_type=media_type))

    def add_attachment_file(self, name: str, media_type: str, f: BinaryIO, size: int, *,
                            log_time: int = 0, create_time: int = 0, piece: int = 1 << 20):
        """An Attachment whose data are the next ``size`` bytes of the binary file ``f``,
        copied ``piece`` bytes at a time: the record is the same bytes as
        :meth:`add_attachment`'s, but the data never sit in memory whole (a 10 M-line
        program is ~300 MB).  Returns the sha256 digest of the data (the caller compares
        it with what it expects); raises OSError if ``f`` ends before ``size`` bytes."""
        import hashlib

        self._drain()
        offset = self._out.pos
        nb, mb = name.encode("utf-8"), media_type.encode("utf-8")
        fields = (struct.pack("<QQI", log_time, create_time, len(nb)) + nb
                  + struct.pack("<I", len(mb)) + mb + struct.pack("<Q", size))
        length = len(fields) + size + 4
        self._out.write(struct.pack("<BQ", Opcode.ATTACHMENT, length))
        crc, digest, left = crc32(fields), hashlib.sha256(), size
        self._out.write(fields)
        while left:
            data = f.read(min(piece, left))
            if not data:
                raise OSError(f"{name}: the file ended {left} bytes early while it was attached")
            self._out.write(data)
            crc = crc32(data, crc)
            digest.update(data)
            left -= len(data)
        self._out.write(struct.pack("<I", crc))
        self._attachment_indexes.append(AttachmentIndex(
            offset=offset, length=1 + 8 + length, log_time=log_time, create_time=create_time,
            data_size=size, name=name, media_type=media_type))
        return digest.hexdigest()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._drain()
        offset = self._out.pos
        length = self._emit(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    # -- the end ---------------------------------------------------------------
    def finish(self) -> dict:
        """Write DataEnd, the summary and the footer; return the statistics as a dict."""
        self._drain()
        self._pool.shutdown()
        self._emit(DataEnd(data_section_crc=self._out.crc))
        summary_start = self._out.pos
        rb = self._rb
        groups: list[SummaryOffset] = []

        def group(opcode, records):
            if not records:
                return
            begin = rb.count
            for r in records:
                r.write(rb)
            groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                        group_length=rb.count - begin))

        stats = Statistics(
            message_count=self._n_messages, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=self._t0 or 0, message_end_time=self._t1,
            channel_message_counts=dict(self._counts))
        group(Opcode.SCHEMA, self._schemas)
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + rb.count
        for g in groups:
            g.write(rb)
        summary = rb.end()
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._out.write(summary)
        self._emit(Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                          summary_crc=crc))
        self._out.write(MAGIC)
        self._out.close()  # everything written, the descriptor an ordinary one again
        return {"message_count": self._n_messages, "chunk_count": len(self._chunk_indexes),
                "channel_message_counts": dict(self._counts), "bytes": self._out.pos,
                "message_start_time": self._t0 or 0, "message_end_time": self._t1}
