"""Reading a trace back for the trace tools (``orthopost trace info | export | plot``).

Uses the ``mcap`` package's reader with CRC validation.  Both message
encodings are read: JSON with ``json``, protobuf with ``google.protobuf``'s
message classes made from the channel's own schema (its FileDescriptorSet).  A
protobuf message is turned into the dict its JSON twin would decode to: fields
with explicit presence only when present (an absent value stays absent),
``google.protobuf.Timestamp`` / ``Duration`` as ``{"sec", "nsec"}``, bytes as
base64 text, enums as integers.  Any problem with the file -- missing, not MCAP,
truncated, corrupt chunk, a message that does not decode -- is raised as
:class:`TraceError` with a one-line reason, which the CLI turns into an
``IO001`` / ``IO006`` diagnostic and exit code 2.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass, field

import numpy as np

__all__ = ["TraceError", "TraceInfo", "open_info", "read_topic", "decode_message", "flatten", "columns"]


class TraceError(Exception):
    """The file cannot be read as a trace; ``code`` is ``IO001`` or ``IO006``."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code


@dataclass
class TraceInfo:
    """The summary of a trace file."""

    path: str
    channels: dict  # topic -> (schema name, schema JSON (dict or None), message count); a protobuf
    # channel's "schema JSON" is {"title": name, "properties": {field: {}}} in field order
    message_count: int
    start_ns: int
    end_ns: int
    chunk_count: int
    attachments: list = field(default_factory=list)  # (name, media type, size)
    metadata: dict = field(default_factory=dict)  # name -> {key: value}


def _reader_errors():
    import zstandard
    from mcap.exceptions import McapError

    errors = (McapError, zstandard.ZstdError, ValueError, KeyError, EOFError, IndexError,
              AssertionError, TypeError, UnicodeDecodeError, struct.error)
    try:
        from google.protobuf.message import DecodeError

        errors += (DecodeError,)
    except ImportError:  # pragma: no cover - protobuf is a dependency
        pass
    # what a damaged file raises somewhere in the mcap reader, zstd, lz4, json or protobuf
    return errors


def _message_class(schema):
    """The message class of a protobuf schema record (its FileDescriptorSet)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fds = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


_TIME_TYPES = ("google.protobuf.Timestamp", "google.protobuf.Duration")


def message_dict(msg) -> dict:
    """A decoded protobuf message as the dict of its JSON twin (module docstring)."""
    import base64

    desc = msg.DESCRIPTOR
    if desc.full_name in _TIME_TYPES:
        return {"sec": int(msg.seconds), "nsec": int(msg.nanos)}
    out = {}
    for f in desc.fields:
        name = f.name
        value = getattr(msg, name)
        if f.is_repeated:
            if f.message_type is not None:
                out[name] = [message_dict(v) for v in value]
            elif f.type == f.TYPE_BYTES:
                out[name] = [base64.b64encode(v).decode("ascii") for v in value]
            else:
                out[name] = list(value)
            continue
        if f.has_presence and not msg.HasField(name):
            continue  # absent: left out, as the JSON message leaves it out
        if f.message_type is not None:
            out[name] = message_dict(value)
        elif f.type == f.TYPE_BYTES:
            out[name] = base64.b64encode(value).decode("ascii")
        else:
            out[name] = value
    return out


def _flat_decoder(cls):
    """A fast decoder for a message of scalar fields only (orthopost's per-sample
    schemas), else :func:`message_dict` of the parsed message."""
    fields = cls.DESCRIPTOR.fields
    if any(f.message_type is not None or f.is_repeated or f.type == f.TYPE_BYTES for f in fields):
        return lambda data: message_dict(cls.FromString(data))
    spec = [(f.name, f.has_presence) for f in fields]

    def decode(data):
        m = cls.FromString(data)
        return {name: getattr(m, name) for name, presence in spec if not presence or m.HasField(name)}
    return decode


_DECODERS: dict = {}


def decode_message(schema, channel, data) -> dict:
    """One message of ``channel`` (an ``mcap`` Channel record, its ``schema``) as the dict
    of its JSON form, whatever its encoding (the module docstring)."""
    if channel.message_encoding != "protobuf":
        return json.loads(data)
    key = (schema.name, bytes(schema.data))
    decode = _DECODERS.get(key)
    if decode is None:
        decode = _DECODERS.setdefault(key, _flat_decoder(_message_class(schema)))
    return decode(data)


def _proto_spec(schema) -> dict:
    """{"title": name, "properties": {field: {}}} of a protobuf schema (its fields in order)."""
    return {"title": schema.name, "properties": {f.name: {} for f in _message_class(schema).DESCRIPTOR.fields}}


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
            elif sch is not None and sch.encoding == "protobuf":
                spec = _proto_spec(sch)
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
        decoders: dict = {}
        for schema, channel, msg in reader.iter_messages(topics=[topic]):
            decode = decoders.get(channel.id)
            if decode is None:
                if channel.message_encoding == "protobuf":
                    if schema is None or schema.encoding != "protobuf":
                        raise ValueError(f"protobuf channel {channel.topic} without a protobuf schema")
                    decode = _flat_decoder(_message_class(schema))
                else:
                    decode = json.loads
                decoders[channel.id] = decode
            times.append(msg.log_time)
            rows.append(decode(msg.data))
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
