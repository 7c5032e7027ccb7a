"""Reading a trace back for the trace tools (``orthopost trace info | export | plot``).

Uses the ``mcap`` package's reader with CRC validation.  Any problem with the
file -- missing, not MCAP, truncated, corrupt chunk, a message that is not
JSON -- is raised as :class:`TraceError` with a one-line reason, which the CLI
turns into an ``IO001`` / ``IO006`` diagnostic and exit code 2.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field

import numpy as np

__all__ = ["TraceError", "TraceInfo", "open_info", "read_topic", "flatten", "columns"]


class TraceError(Exception):
    """The file cannot be read as a trace; ``code`` is ``IO001`` or ``IO006``."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code


@dataclass
class TraceInfo:
    """The summary of a trace file."""

    path: str
    channels: dict  # topic -> (schema name, schema JSON (dict or None), message count)
    message_count: int
    start_ns: int
    end_ns: int
    chunk_count: int
    attachments: list = field(default_factory=list)  # (name, media type, size)
    metadata: dict = field(default_factory=dict)  # name -> {key: value}


def _reader_errors():
    import zstandard
    from mcap.exceptions import McapError

    # what a damaged file raises somewhere in the mcap reader, zstd or json
    return (McapError, zstandard.ZstdError, ValueError, KeyError, EOFError, IndexError,
            AssertionError, TypeError, UnicodeDecodeError, struct.error)


def _open(path):
    try:
        return open(path, "rb")
    except OSError as exc:
        raise TraceError("IO001", f"cannot read {path}: {exc.strerror or exc}") from None


def open_info(path) -> TraceInfo:
    """Summary, attachments and metadata of ``path`` (no message is decoded)."""
    from mcap.reader import make_reader

    f = _open(path)
    try:
        reader = make_reader(f, validate_crcs=True)
        s = reader.get_summary()
        if s is None or s.statistics is None:
            raise TraceError("IO006", f"{path}: MCAP file without summary statistics (not written by orthopost?)")
        counts = s.statistics.channel_message_counts
        channels = {}
        for cid, ch in s.channels.items():
            sch = s.schemas.get(ch.schema_id)
            spec = None
            if sch is not None and sch.encoding == "jsonschema":
                try:
                    spec = json.loads(sch.data)
                except ValueError:
                    spec = None
            channels[ch.topic] = (sch.name if sch else "", spec, int(counts.get(cid, 0)))
        atts = [(a.name, a.media_type, a.data_size) for a in s.attachment_indexes]
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        return TraceInfo(str(path), channels, int(s.statistics.message_count),
                         int(s.statistics.message_start_time), int(s.statistics.message_end_time),
                         int(s.statistics.chunk_count), atts, meta)
    except TraceError:
        raise
    except _reader_errors() as exc:
        raise TraceError("IO006", f"{path}: not a readable MCAP trace ({type(exc).__name__}: {exc})") from None
    finally:
        f.close()


def read_topic(path, topic: str) -> tuple[np.ndarray, list[dict]]:
    """(log times (n,) int64 ns, decoded JSON messages) of one topic, in time order."""
    from mcap.reader import make_reader

    f = _open(path)
    try:
        reader = make_reader(f, validate_crcs=True)
        times, rows = [], []
        for _, _, msg in reader.iter_messages(topics=[topic]):
            times.append(msg.log_time)
            rows.append(json.loads(msg.data))
        return np.array(times, dtype=np.int64), rows
    except _reader_errors() as exc:
        raise TraceError("IO006", f"{path}: not a readable MCAP trace ({type(exc).__name__}: {exc})") from None
    finally:
        f.close()


def flatten(obj, prefix: str = "") -> dict:
    """Nested JSON objects -> one level with dotted keys; lists stay JSON text."""
    out = {}
    for k, v in obj.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        elif isinstance(v, list):
            out[key] = json.dumps(v, separators=(",", ":"))
        else:
            out[key] = v
    return out


def columns(rows: list[dict], names) -> dict[str, np.ndarray]:
    """Numeric columns (float64, NaN for null) of decoded sample messages."""
    out = {}
    for name in names:
        vals = [r.get(name) for r in rows]
        out[name] = np.array([np.nan if v is None else float(v) for v in vals], dtype=np.float64)
    return out
