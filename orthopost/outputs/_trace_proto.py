"""The trace's protobuf encoding: schemas, the per-sample rows' programs, the other messages.

Schemas
-------
Each channel's schema is a serialized ``google.protobuf.FileDescriptorSet`` (schema
encoding ``"protobuf"``, schema name the message's full name, message encoding
``"protobuf"``; what Foxglove reads, docs.foxglove.dev "Custom schema encodings")
holding the message's file and every file it depends on, dependencies first.

* ``foxglove.*``: Foxglove's own precompiled schemas (PyPI ``foxglove-schemas-protobuf``).
* ``orthopost.*`` (``PathSample``, ``JointSample``, ``Conditioning``, ``Bars``): made here
  with ``descriptor_pb2`` from the JSON Schema files, so both encodings have the same
  fields in the same order, with the same names and units (docs/trace.md): field number
  k + 1 for the k-th property; numbers as ``double``, integers as ``fixed32`` (a value
  outside 0 .. 2**32 - 1 is an error), booleans as ``bool``.  A JSON property that is
  not required (a value that may be missing: an unreachable sample's kinematic
  quantities, a rapid's feed) is a proto3 ``optional`` field, with explicit presence:
  where it has no value it is left out of the message and reads as **absent**, both in
  ``google.protobuf`` (``HasField`` is false) and in protobufjs, Foxglove's decoder
  (``toObject(..., {defaults: true})`` fills defaults only for fields without presence,
  so an absent optional field stays absent instead of reading 0).

Per-sample rows
---------------
The high-volume messages (the four per-sample topics and ``/tf``) are written by one
compiled pass (``_trace_proto_kernels.render_steps``) from a :class:`Row` template: literal bytes (the Message record header, field tags, fixed lengths, frame
names) and 8-byte holes (doubles, times), in the schema's field order.  Every field
has a fixed width (double, fixed32, bool), so a row has one width, except that an
optional field without a value is left out (its tag and 8 bytes).  ``/tf`` carries
``google.protobuf.Timestamp``, whose ``seconds`` and ``nanos`` are varints: they are
written as varints *padded to 5 bytes* (continuation bits on the first four), so the
``/tf`` row is fixed-width too; the protobuf encoding allows a varint of up to 10
bytes whatever its value, and the tests read them back with ``google.protobuf`` and
protobufjs.  Zero components of the transforms (a carriage's two other axes, the
identity rotation's x, y, z, a leg's translation) are left out, as a proto3 encoder
does: they read as 0.

Other messages
--------------
``foxglove.Log``, the ``foxglove.SceneUpdate`` scenes and the static ``/tf`` are built
with the protobuf library's message classes from the same content the JSON writer
builds (``_trace_scene``): a JSON ``{sec, nsec}`` time becomes a Timestamp's
``seconds``/``nanos``, a base64 string in a ``bytes`` field its bytes; the toolpath
strip's points and colours are serialized in bulk by numpy and merged in.
"""

from __future__ import annotations

import base64
import functools
import json
import struct

import numpy as np

__all__ = ["schema_data", "Row", "ProtoStepLayout", "from_json", "toolpath_scene"]

_OP_MESSAGE = 0x05
_WT_VARINT, _WT_I64, _WT_LEN, _WT_I32 = 0, 1, 2, 5


def _varint(v: int) -> bytes:
    out = bytearray()
    while True:
        b = v & 0x7F
        v >>= 7
        if v:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _tag(number: int, wire: int) -> bytes:
    return _varint((number << 3) | wire)


# -- schemas -----------------------------------------------------------------------

def _foxglove_message(name: str):
    import importlib

    short = name.split(".", 1)[1]
    return getattr(importlib.import_module(f"foxglove_schemas_protobuf.{short}_pb2"), short)


def _file_set(file_descriptor) -> bytes:
    """FileDescriptorSet bytes of a file and its dependencies (dependencies first, each once)."""
    from google.protobuf import descriptor_pb2

    out, seen = descriptor_pb2.FileDescriptorSet(), set()

    def visit(fd):
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            visit(dep)
        fd.CopyToProto(out.file.add())

    visit(file_descriptor)
    return out.SerializeToString(deterministic=True)


def sample_file(name: str):
    """``FileDescriptorProto`` of an orthopost per-sample schema (module docstring)."""
    from google.protobuf import descriptor_pb2

    from .trace import _fields

    FDP = descriptor_pb2.FieldDescriptorProto
    package, short = name.split(".", 1)
    f = descriptor_pb2.FileDescriptorProto(name=f"{package}/{short}.proto", package=package,
                                           syntax="proto3")
    msg = f.message_type.add(name=short)
    types = {"f": FDP.TYPE_DOUBLE, "i": FDP.TYPE_FIXED32, "b": FDP.TYPE_BOOL}
    for k, (field, kind, required) in enumerate(_fields(name)):
        fd = msg.field.add(name=field, number=k + 1, type=types[kind], label=FDP.LABEL_OPTIONAL,
                           json_name=field)
        if not required:  # proto3 optional: a synthetic oneof of its own, after the real ones
            fd.proto3_optional = True
            fd.oneof_index = len(msg.oneof_decl)
            msg.oneof_decl.add(name=f"_{field}")
    return f


@functools.lru_cache(maxsize=None)
def schema_data(name: str) -> bytes:
    """The FileDescriptorSet (bytes) of a trace schema name, e.g. ``"foxglove.Log"``."""
    if name.startswith("foxglove."):
        return _file_set(_foxglove_message(name).DESCRIPTOR.file)
    from google.protobuf import descriptor_pb2

    out = descriptor_pb2.FileDescriptorSet()
    out.file.append(sample_file(name))
    return out.SerializeToString(deterministic=True)


# -- per-sample rows ---------------------------------------------------------------

class Row:
    """A row template (``_trace_proto_kernels``' module docstring): whole Message records
    as a background of literal bytes, with holes at fixed offsets."""

    def __init__(self):
        self.bg = bytearray()
        self.holes: list[tuple[int, int, int, int, int]] = []  # kind, offset, tag length, column, record
        self.records: list[list[int]] = []  # [offset, width, channel]

    @property
    def width(self) -> int:
        return len(self.bg)

    def literal(self, data: bytes) -> None:
        self.bg += data

    def hole(self, kind: int, tag: bytes, col: int, width: int) -> None:
        self.bg += tag
        self.holes.append((kind, len(self.bg), len(tag), col, len(self.records) - 1))
        self.bg += bytes(width)

    def begin(self, channel: int, ns_col: int) -> None:
        """A Message record: opcode, length (set by :meth:`end`), channel, sequence, times."""
        from ._trace_proto_kernels import TIME

        self.records.append([len(self.bg), 0, channel])
        self.literal(struct.pack("<BQHI", _OP_MESSAGE, 0, channel, 0))
        self.hole(TIME, b"", ns_col, 8)
        self.hole(TIME, b"", ns_col, 8)

    def end(self) -> None:
        start = self.records[-1][0]
        width = len(self.bg) - start
        self.records[-1][1] = width
        self.bg[start + 1:start + 9] = struct.pack("<Q", width - 9)

    def arrays(self) -> tuple:
        """The kernel's arguments (``render_steps``): the background, H (holes sorted by
        kind: kind, offset, column), B (where each kind's holes start in H, and their
        number last), O (the optional holes in offset order: offset, tag length, column,
        record), M (records: offset, width, channel)."""
        from ._trace_proto_kernels import F64_OPT, KINDS

        h = np.array(self.holes, dtype=np.int64).reshape(-1, 5)
        order = np.argsort(h[:, 0], kind="stable")
        opt = h[h[:, 0] == F64_OPT]
        r = np.array(self.records, dtype=np.int64).reshape(-1, 3)
        bounds = np.searchsorted(h[order][:, 0], np.arange(KINDS + 1)).astype(np.int64)
        return (np.frombuffer(bytes(self.bg), dtype=np.uint8), np.ascontiguousarray(h[order][:, [0, 1, 3]]),
                bounds, np.ascontiguousarray(opt[:, [1, 2, 3, 4]]), np.ascontiguousarray(r))


def _sample_record(row: Row, channel: int, name: str, fcols, icols) -> None:
    from ._trace_proto_kernels import BOOL, F64, F64_OPT, U32

    from .trace import _fields

    row.begin(channel, icols.index("ns"))
    for k, (field, kind, required) in enumerate(_fields(name)):
        n = k + 1
        if kind == "f":
            row.hole(F64 if required else F64_OPT, _tag(n, _WT_I64), fcols.index(field), 8)
        elif kind == "i":
            row.hole(U32, _tag(n, _WT_I32), icols.index(field), 4)
        else:
            row.hole(BOOL, _tag(n, _WT_VARINT), icols.index(field), 1)
    row.end()


#: columns of the /tf matrices (``_trace_proto_kernels.tf_values``)
TF_FLOATS = ("x", "y", "z", "rho_1", "rho_2", "rho_3",
             *(f"q{i}_{c}" for i in (1, 2, 3) for c in "xyzw"))
TF_INTS = ("ns", "sec", "nsec")


def _tf_record(row: Row, channel: int) -> None:
    """``foxglove.FrameTransforms`` with the 7 moving frames (docs/trace.md), fixed width."""
    from ._trace_proto_kernels import F64, VARINT5

    row.begin(channel, TF_INTS.index("ns"))

    def sub(number, parts):
        """A length-delimited field from parts: bytes, or (kind, tag, col, width) holes."""
        width = sum(len(x) if isinstance(x, bytes) else len(x[1]) + x[3] for x in parts)
        return [_tag(number, _WT_LEN) + _varint(width), *parts]

    def f64(number, col):
        return (F64, _tag(number, _WT_I64), TF_FLOATS.index(col), 8)

    def string(number, text):
        return _tag(number, _WT_LEN) + _varint(len(text)) + text.encode()

    one = _tag(4, _WT_I64) + struct.pack("<d", 1.0)  # Quaternion.w = 1
    stamp = sub(1, [(VARINT5, _tag(1, _WT_VARINT), TF_INTS.index("sec"), 5),
                    (VARINT5, _tag(2, _WT_VARINT), TF_INTS.index("nsec"), 5)])

    def transform(parent, child, translation, rotation):
        return sub(1, [*stamp, string(2, parent), string(3, child), *sub(4, translation),
                       *sub(5, rotation)])

    parts = transform("K", "platform", [f64(1, "x"), f64(2, "y"), f64(3, "z")], [one])
    for i in range(3):
        parts += transform("K", f"carriage_{i + 1}", [f64(i + 1, f"rho_{i + 1}")], [one])
    for i in range(3):
        parts += transform(f"carriage_{i + 1}", f"leg_{i + 1}", [],
                           [f64(k + 1, f"q{i + 1}_{c}") for k, c in enumerate("xyzw")])
    for x in parts:
        if isinstance(x, bytes):
            row.literal(x)
        else:
            row.hole(*x)
    row.end()


#: render blocks, reused (orthopost._buffers)
_BLOCKS = None


def _blocks():
    global _BLOCKS
    if _BLOCKS is None:
        from .._buffers import Recycler

        _BLOCKS = Recycler(keep=6)
    return _BLOCKS


class ProtoStepLayout:
    """Renders steps in the protobuf encoding: ``StepLayout``'s job (``_trace_layout``).

    Parameters
    ----------
    sample : list of (channel id, schema name) of the per-sample topics present, in file order
    tf_channel : channel id of ``/tf``, or None
    """

    def __init__(self, sample, tf_channel=None):
        from ._trace_kernels import SAMPLE_FLOATS, SAMPLE_INTS
        from ._trace_proto_kernels import F64_OPT

        step, tf = Row(), Row()
        self.channels = []
        for cid, name in sample:
            _sample_record(step, cid, name, SAMPLE_FLOATS, SAMPLE_INTS)
            self.channels.append(cid)
        self.step = step if sample else None
        self.tf_channel = tf_channel
        if tf_channel is not None:
            _tf_record(tf, tf_channel)
        self.width, self.tf_width = step.width, tf.width
        self._step, self._tf = step.arrays(), tf.arrays()
        # the shortest record either template can make (every optional field left out)
        short = [w - sum(8 + h[2] for h in step.holes if h[4] == rec and h[0] == F64_OPT)
                 for rec, (_, w, _) in enumerate(step.records)]
        self.min_record = min(short + ([tf.width] if tf_channel is not None else []), default=1)
        self.step_key, self.tf_key = template_key(self._step), template_key(self._tf)

    def steps_per_block(self) -> int:
        from ._trace_layout import RENDER_BYTES

        return int(min(max(1, RENDER_BYTES // max(self.width + self.tf_width // 10, 1)), 1 << 17))

    def render(self, F, I, tf_rows, ns, p_k, rho, quats):
        """The records of ``n`` steps (``StepLayout.render``), the transforms given as the
        ``/tf`` steps' log times ``ns`` (m,), points ``p_k`` and ``rho`` (m, 3) mm and leg
        quaternions ``quats`` (m, 3, 4)."""
        from ._trace_layout import Piece
        from ._trace_proto_kernels import U32_RANGE, render_steps, tf_values

        F = np.ascontiguousarray(F, dtype=np.float64)
        I = np.ascontiguousarray(I, dtype=np.int64)
        n, m = len(I), len(tf_rows)
        s = len(self.channels)
        tf_rows = np.asarray(tf_rows, dtype=np.int64)
        TF = np.empty((m, len(TF_FLOATS)))
        TI = np.empty((m, len(TF_INTS)), dtype=np.int64)
        if m:
            tf_values(np.ascontiguousarray(ns, dtype=np.int64), np.ascontiguousarray(p_k, dtype=np.float64),
                      np.ascontiguousarray(rho, dtype=np.float64), np.ascontiguousarray(quats, dtype=np.float64),
                      TF, TI)
        tf_of = np.full(n, -1, dtype=np.int64)
        tf_of[tf_rows] = np.arange(m)
        # the block's buffer comes back once no chunk refers to it (pages already touched:
        # fresh 16 MiB blocks cost ~0.1 us per step in page faults here)
        size = n * self.width + m * self.tf_width
        out = _blocks().take(size).view(np.uint8)[:size]
        k = n * s + m
        lengths, channel, log_time = np.empty(k, np.int64), np.empty(k, np.int64), np.empty(k, np.int64)
        used = render_steps(out, lengths, channel, log_time, F.view(np.int64), I, *self._step, tf_of,
                            TF.view(np.int64), TI, *self._tf)
        if used < 0:
            raise ValueError("a sample index or line number does not fit the protobuf trace's fixed32 "
                             "field" if used == U32_RANGE else "a /tf time does not fit its 5-byte varint")
        return Piece(out[:used], channel, log_time, lengths)


# -- the default layout's rows, written out (``_trace_proto_kernels``' generated section) -------

#: the per-sample topics of the default layout, in file order
DEFAULT_SAMPLE = ("orthopost.PathSample", "orthopost.JointSample", "orthopost.Conditioning", "orthopost.Bars")
GENERATED_BEGIN = "# --- generated by _trace_proto.generated_rows(): do not edit by hand ---\n"
GENERATED_END = "# --- end of the generated section ---\n"


def template_key(template) -> str:
    """What a row template's compiled form depends on: its holes, optional holes and record
    offsets and widths (not the literal bytes, not the channel ids), as a short hash."""
    import hashlib

    bg, H, _, O, M = template
    data = (np.int64(len(bg)).tobytes() + np.ascontiguousarray(H, np.int64).tobytes() + b"|"
            + np.ascontiguousarray(O, np.int64).tobytes() + b"|"
            + np.ascontiguousarray(M[:, :2], np.int64).tobytes())
    return hashlib.sha256(data).hexdigest()[:16]


def _row_source(name: str, template) -> list[str]:
    """Source lines of ``name``: ``_trace_proto_kernels._row`` for one template, its holes
    written out (constant offsets and columns, no loop over a hole table)."""
    from ._trace_proto_kernels import BOOL, F64, F64_OPT, TIME, U32, VARINT5

    bg, H, _, _, M = template
    out = ['@numba.njit(inline="always", **OPTIONS)',
           f"def {name}(out, pos, lengths, channels, times, k, Fb, I, r, bg, O, M):",
           f'    """``_row`` of the template {template_key(template)} (generated)."""',
           "    _copy(out, pos, bg)", "    fr = Fb[r]", "    ir = I[r]"]
    holes = [tuple(int(x) for x in h) for h in H]
    out += [f"    _store_u64(out, pos + {off}, fr[{col}])" for kd, off, col in holes if kd == F64]
    opt = [(off, col) for kd, off, col in holes if kd == F64_OPT]
    if opt:
        out.append("    e = 0")
        for off, col in opt:
            out += [f"    b = fr[{col}]", f"    _store_u64(out, pos + {off}, b)",
                    "    e |= ((b >> 52) & 0x7FF) + 1  # 0x800 where b is NaN or inf"]
        out.append("    missing = (e & 0x800) != 0")
    else:
        out.append("    missing = False")
    for kd, off, col in holes:
        if kd == U32:
            out += [f"    v = ir[{col}]", "    if v < 0 or v >= 4294967296:", "        return U32_RANGE, k",
                    f"    _store_u32(out, pos + {off}, v)"]
        elif kd == BOOL:
            out.append(f"    out[pos + {off}] = 1 if ir[{col}] != 0 else 0")
        elif kd == TIME:
            out.append(f"    _store_u64(out, pos + {off}, ir[{col}])")
    for col in sorted({col for kd, _, col in holes if kd == VARINT5}):
        out += [f"    v = ir[{col}]", "    if v < 0 or v >= 34359738368:", "        return VARINT_RANGE, k",
                f"    lo{col} = ((v & 0x7F) | ((v & 0x3F80) << 1) | ((v & 0x1FC000) << 2) | ((v & 0xFE00000) << 3)",
                "           | 0x80808080)", f"    hi{col} = (v >> 28) & 0x7F"]
    for kd, off, col in holes:
        if kd == VARINT5:
            out += [f"    _store_u32(out, pos + {off}, lo{col})", f"    out[pos + {off + 4}] = hi{col}"]
    out.append("    ns = ir[0]")
    for m in range(len(M)):
        out += [f"    channels[k + {m}] = M[{m}, 2]", f"    times[k + {m}] = ns"]
    out.append("    if not missing:")
    out += [f"        lengths[k + {m}] = {int(M[m, 1])}" for m in range(len(M))]
    out += [f"        return {len(bg)}, k + {len(M)}", "    return _compact(out, pos, lengths, k, Fb, r, O, M)"]
    return out


def regenerate_rows(path: str | None = None) -> bool:
    """Rewrite the generated section of ``_trace_proto_kernels.py`` (``path``, default the
    installed module's file) with :func:`generated_rows`; returns whether it changed.
    ``python -c "from orthopost.outputs._trace_proto import regenerate_rows; regenerate_rows()"``
    after a change to a per-sample schema or to the row templates."""
    import os

    path = path or os.path.join(os.path.dirname(__file__), "_trace_proto_kernels.py")
    with open(path, encoding="utf-8") as f:
        text = f.read()
    a = text.index(GENERATED_BEGIN)
    b = text.index(GENERATED_END) + len(GENERATED_END)
    new = text[:a] + generated_rows() + text[b:]
    if new != text:
        with open(path, "w", encoding="utf-8") as f:
            f.write(new)
    return new != text


def generated_rows() -> str:
    """The generated section of ``_trace_proto_kernels``: ``_row`` written out for the
    default layout's step (the four per-sample topics) and ``/tf`` templates, and their
    :func:`template_key` (``render_body`` uses them where a layout's keys match; a test
    checks that the section is this function's output)."""
    layout = ProtoStepLayout([(k + 1, name) for k, name in enumerate(DEFAULT_SAMPLE)], len(DEFAULT_SAMPLE) + 1)
    lines = [GENERATED_BEGIN.rstrip("\n"), f'STEP_KEY = "{template_key(layout._step)}"',
             f'TF_KEY = "{template_key(layout._tf)}"', "", ""]
    lines += _row_source("_row_step", layout._step) + ["", ""] + _row_source("_row_tf", layout._tf)
    lines.append(GENERATED_END.rstrip("\n"))
    return "\n".join(lines) + "\n"


# -- the other messages --------------------------------------------------------------

_TIME_TYPES = ("google.protobuf.Timestamp", "google.protobuf.Duration")


def _fill(msg, d: dict) -> None:
    """Set ``msg`` from the JSON content ``d`` the JSON writer builds (module docstring)."""
    desc = msg.DESCRIPTOR
    if desc.full_name in _TIME_TYPES:
        msg.seconds, msg.nanos = int(d["sec"]), int(d["nsec"])
        return
    for key, value in d.items():
        f = desc.fields_by_name[key]
        if f.message_type is not None:
            if f.is_repeated:
                box = getattr(msg, key)
                for item in value:
                    _fill(box.add(), item)
            else:
                sub = getattr(msg, key)
                sub.SetInParent()
                _fill(sub, value)
        elif f.is_repeated:
            getattr(msg, key).extend(value)
        elif f.type == f.TYPE_BYTES:
            setattr(msg, key, base64.b64decode(value))
        else:
            setattr(msg, key, value)


def from_json(name: str, payload: bytes) -> bytes:
    """The protobuf bytes of the message ``name`` whose JSON content is ``payload``."""
    msg = _foxglove_message(name)()
    _fill(msg, json.loads(payload))
    return msg.SerializeToString(deterministic=True)


def toolpath_scene(p_k: np.ndarray, kappa: np.ndarray, kappa_max: float) -> bytes:
    """``foxglove.SceneUpdate`` protobuf of ``_trace_scene.toolpath_scene``'s content: the
    line strip's points (m) and colours serialized in bulk and merged into the message."""
    from . import _trace_scene as scene

    msg = _foxglove_message("foxglove.SceneUpdate")()
    _fill(msg, json.loads(scene.toolpath_placeholder(kappa_max)))
    n = len(p_k)
    # LinePrimitive.points (5) of Point3 {x 1, y 2, z 3}; colors (7) of Color {r, g, b, a}
    pts = np.zeros((n, 2 + 27), dtype=np.uint8)
    pts[:, 0], pts[:, 1] = _tag(5, _WT_LEN)[0], 27
    xyz = np.asarray(p_k, dtype=np.float64) * scene.M_PER_MM
    for k in range(3):
        pts[:, 2 + 9 * k] = _tag(k + 1, _WT_I64)[0]
        pts[:, 3 + 9 * k:11 + 9 * k] = xyz[:, k:k + 1].astype("<f8").view(np.uint8)
    rgba = scene.kappa_colors(kappa, kappa_max)
    cols = np.zeros((n, 2 + 36), dtype=np.uint8)
    cols[:, 0], cols[:, 1] = _tag(7, _WT_LEN)[0], 36
    for k in range(4):
        cols[:, 2 + 9 * k] = _tag(k + 1, _WT_I64)[0]
        cols[:, 3 + 9 * k:11 + 9 * k] = rgba[:, k:k + 1].astype("<f8").view(np.uint8)
    msg.entities[0].lines[0].MergeFromString(pts.tobytes() + cols.tobytes())
    return msg.SerializeToString(deterministic=True)
