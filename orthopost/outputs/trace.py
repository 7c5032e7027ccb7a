"""The MCAP trace: per-sample machine quantities for review in Foxglove.

Entry points: :func:`write_trace` (a whole pipeline Result) and
:class:`TraceWriter` (the same file written chunk by chunk while a program
streams through the pipeline; ``write_trace`` is its one-chunk case, and any
split of a program gives the same bytes).  Topics, fields and units are
documented in ``docs/trace.md``; every channel's JSON Schema is a file under
``orthopost/outputs/schemas/`` (the orthopost channels' field order is their
schema's property order).

Decimation
----------
Samples are densified in space (every 0.5 mm), so in time they are sparse at
low feed and dense at rapid feed.  The trace keeps, for every interval
``[k/rate, (k+1)/rate)`` of planned machine time, the **first sample** that
falls into it -- actual samples, never interpolated values, each message
stamped with its sample's own planned time -- plus the last sample and the
worst sample of every diagnostic, so decimation never hides a violation.
``/tf`` uses the same rule at ``transform_rate_hz`` over the first samples of
the intervals (and the last sample), skipping unreachable samples.

Layout
------
Times are nanoseconds from program start (``round(t * 1e9)``, never
decreasing along the samples).  The data section holds first the *body*: the
kept samples' messages in time order (each sample's per-sample topics, then
its ``/tf``), written while the chunks arrive.  What needs the whole program
follows at close, in chunks of its own sorted by time: the worst samples of
the diagnostics that decimation did not keep already, the static messages at
t = 0 (``/tf``'s machine frame, the three scenes) and one ``/diagnostics`` log
per diagnostic; then the attachments and metadata, the summary and indexes.
Those last chunks overlap the body in time, which MCAP allows: readers in log
time order (Foxglove, ``mcap`` readers with the index) merge them by the
chunk and message indexes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import signal
import threading
from dataclasses import dataclass
from importlib import resources
from typing import TYPE_CHECKING

import numpy as np

from .. import diagnostics as _diag
from .._version import __version__
from .atomic import atomic_open

if TYPE_CHECKING:  # the writer's modules (mcap, zstandard) load with the first writer, so
    # importing this module for its constants (the CLI's --trace-rate default) stays cheap
    from ._trace_json import Template
    from ._trace_layout import Piece

__all__ = ["TOPICS", "DEFAULT_RATE_HZ", "DEFAULT_TRANSFORM_RATE_HZ", "DEFAULT_ENCODING", "ENCODINGS",
           "TraceSummary", "TraceWriter", "write_trace", "load_schema", "decimate"]

#: topic -> (schema name, what it carries); the default set is all of them
TOPICS: dict[str, tuple[str, str]] = {
    "/path": ("orthopost.PathSample", "tool position, feed and speed per kept sample"),
    "/joints": ("orthopost.JointSample", "actuator positions, velocities, accelerations, utilisation"),
    "/conditioning": ("orthopost.Conditioning", "psi_1..3, kappa, alpha_1..3, det N"),
    "/bars": ("orthopost.Bars", "bar forces, stresses, buckling margins"),
    "/tf": ("foxglove.FrameTransforms", "platform, carriages and legs, for the 3D panel"),
    "/diagnostics": ("foxglove.Log", "every diagnostic, at its time"),
    "/scene/toolpath": ("foxglove.SceneUpdate", "the toolpath as a line strip coloured by kappa"),
    "/scene/workspace": ("foxglove.SceneUpdate", "the prescribed workspace cube"),
    "/scene/machine": ("foxglove.SceneUpdate", "rails, carriages, legs, platform"),
}
SAMPLE_TOPICS = ("/path", "/joints", "/conditioning", "/bars")

#: default trace rate (Hz of planned machine time, ``--trace-rate``): smooth plots in
#: Foxglove, and with ``/tf`` at the same rate a moving machine in the 3D panel.  A
#: densified path has a sample every ~0.1-0.5 mm, i.e. every millisecond or so at
#: cutting feeds: 1 kHz kept nearly all of them (a 1 M-line program: ~40 M messages,
#: ~4 GB).  Decimation always keeps the first and last samples and the worst sample of
#: every diagnostic, so the lower rate hides no violation.
DEFAULT_RATE_HZ = 100.0
#: default ``/tf`` rate (Hz, ``--transform-rate``); never above the trace rate.  25 Hz moves
#: the machine in the 3D panel at a film's frame rate, and a ``/tf`` message is about half
#: the bytes of a kept sample: at 100 Hz it cost ~20 % more writer CPU for no visible gain
#: (docs/trace.md, "What cuts the CPU per message")
DEFAULT_TRANSFORM_RATE_HZ = 25.0

#: message encodings of the trace (``--trace-encoding``): protobuf (Foxglove's own
#: schemas for its messages, FileDescriptorSets made in ``_trace_proto`` for orthopost's)
#: or JSON (JSON Schemas under ``schemas/``); docs/trace.md, "Message encoding"
ENCODINGS = ("protobuf", "json")
#: the default encoding
DEFAULT_ENCODING = "protobuf"
#: chunk compression of each encoding (docs/trace.md, "Speed")
CHUNK_COMPRESSION = {"json": "zstd", "protobuf": "zstd"}

#: largest number of points of the toolpath line strip (~140 bytes of JSON each)
MAX_SCENE_POINTS = 100_000


def load_schema(name: str) -> bytes:
    """The JSON Schema file of a schema name (e.g. ``"foxglove.Log"``), as bytes."""
    return resources.files(__package__).joinpath("schemas", f"{name}.json").read_bytes()


@dataclass(frozen=True)
class TraceSummary:
    """What :func:`write_trace` (or :meth:`TraceWriter.close`) wrote.

    Attributes
    ----------
    path : str
    message_count : int
    topic_counts : dict topic -> messages
    start_ns, end_ns : int, first and last log time
    chunk_count : int
    bytes : int, file size
    attachments : tuple of attachment names
    """

    path: str
    message_count: int
    topic_counts: dict
    start_ns: int
    end_ns: int
    chunk_count: int
    bytes: int
    attachments: tuple


def decimate(t: np.ndarray, rate_hz: float, keep=()) -> np.ndarray:
    """Indices of the samples kept at ``rate_hz`` (see the module docstring).

    Parameters
    ----------
    t : (n,) float64, s, non-decreasing
    rate_hz : float > 0
    keep : indices that must be kept (e.g. diagnostics' worst samples)

    Returns
    -------
    (k,) int64, sorted, unique: the first sample of every interval, the last
    sample and ``keep``
    """
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise ValueError(f"trace rate must be a positive number of Hz, got {rate_hz!r}")
    n = len(t)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    first = _bin_firsts(np.asarray(t, dtype=np.float64), rate_hz, None)
    first[-1] = True
    keep = np.asarray([k for k in keep if k is not None and 0 <= k < n], dtype=np.int64)
    first[keep] = True
    return np.nonzero(first)[0].astype(np.int64)


def _bin_firsts(t: np.ndarray, rate_hz: float, prev_bin) -> np.ndarray:
    """(n,) bool: sample i is the first of its interval (``prev_bin``: the interval of the
    sample before t[0], None at the program's start)."""
    b = np.floor(t * rate_hz)
    first = np.empty(len(t), dtype=bool)
    if len(t):
        first[0] = prev_bin is None or b[0] != prev_bin
        first[1:] = b[1:] != b[:-1]
    return first


# -- the per-sample channels -----------------------------------------------------

def _fields(schema_name: str) -> list[tuple[str, str, bool]]:
    """(name, hole kind, required) of each property of an orthopost channel schema, in order.

    A number that is not required is left out of a message where it has no
    value (an unreachable sample, a rapid's feed)."""
    schema = json.loads(load_schema(schema_name))
    required = set(schema.get("required", ()))
    return [(name, {"number": "f", "integer": "i", "boolean": "b"}[spec["type"]], name in required)
            for name, spec in schema["properties"].items()]


def _template(fields) -> Template:
    from ._trace_json import Hole, Template

    parts: list = []
    for k, (name, kind, required) in enumerate(fields):
        parts.append(("{" if k == 0 else ",") + json.dumps(name) + ":")
        if kind == "i":
            parts.append(Hole("i", 11))
        else:
            parts.append(Hole(kind, omit_nonfinite=(kind == "f" and not required)))
    parts.append("}")
    return Template(parts)


def _sample_columns(result, idx: np.ndarray, first_sample: int = 0, first_segment: int = 0
                   ) -> dict[str, np.ndarray]:
    """Every orthopost channel field at the samples ``idx`` of ``result``, by field name.

    ``idx`` are ``result``'s own (chunk-local) sample indices; ``sample`` and
    ``segment`` are written as whole-program indices (``first_sample`` and
    ``first_segment`` are the chunk's offsets, 0 for a whole program).
    """
    smp, jt, plan, tp, m = result.samples, result.joints, result.plan, result.toolpath, result.machine
    seg = np.asarray(smp.segment)[idx].astype(np.int64)
    cols = {
        "t": np.asarray(plan.t, dtype=np.float64)[idx],
        "sample": np.asarray(idx, dtype=np.int64) + first_sample,
        "segment": seg + first_segment,
        "line": np.asarray(tp.line, dtype=np.int64)[seg] if len(tp) else np.zeros(len(idx), np.int64),
        "feed": np.asarray(tp.feed, dtype=np.float64)[seg] if len(tp) else np.full(len(idx), np.nan),
        "speed": np.asarray(plan.speed, dtype=np.float64)[idx],
        "reachable": np.asarray(jt.reachable)[idx],
        "kappa": np.asarray(jt.kappa)[idx],
        "det": np.asarray(jt.det)[idx],
    }
    p = np.asarray(smp.p)[idx]
    for k, axis in enumerate("xyz"):
        cols[axis] = p[:, k]
    per_axis = {
        "rho": np.asarray(jt.rho)[idx],
        "rho_dot": np.asarray(plan.rho_dot)[idx],
        "rho_ddot": np.asarray(plan.rho_ddot)[idx],
        "psi": np.asarray(jt.psi)[idx],
        "alpha": np.degrees(np.asarray(jt.alpha)[idx]),
        "bar_force": np.asarray(jt.bar_force)[idx],
        "stress": np.asarray(jt.stress)[idx],
        "buckling_margin": np.asarray(jt.buckling_margin)[idx],
    }
    per_axis["v_util"] = np.abs(per_axis["rho_dot"]) / m.velocity_max
    per_axis["a_util"] = np.abs(per_axis["rho_ddot"]) / m.acceleration_max
    for name, a in per_axis.items():
        for k in range(3):
            cols[f"{name}_{k + 1}"] = a[:, k]
    return cols


@dataclass
class _Rows:
    """What the trace needs of some samples: every field (the two matrices of
    ``_trace_kernels.gather_samples``) and the transforms' inputs."""

    F: np.ndarray  # (k, len(SAMPLE_FLOATS)) float64; column 0 is t, s
    I: np.ndarray  # (k, len(SAMPLE_INTS)) int64; column 0 is the log time, 1 the sample
    p_k: np.ndarray  # (k, 3) mm
    rho: np.ndarray  # (k, 3) mm

    def __len__(self) -> int:
        return len(self.I)

    @property
    def t(self) -> np.ndarray:
        return self.F[:, 0]

    @property
    def ns(self) -> np.ndarray:
        return self.I[:, 0]

    @property
    def sample(self) -> np.ndarray:
        return self.I[:, 1]

    @staticmethod
    def of(result, idx, t, ns, first_sample, first_segment) -> "_Rows":
        """Samples ``idx`` of ``result`` (chunk-local), at times ``t`` (s) and ``ns``; the
        fields are those of :func:`_sample_columns`, gathered by one compiled pass (a row
        never keeps a chunk alive: every array is new)."""
        from ._trace_body import Source

        return _Rows.of_source(Source.of(result, first_sample, first_segment), idx, t, ns)

    @staticmethod
    def of_source(src, idx, t, ns) -> "_Rows":
        """Samples ``idx`` of a ``_trace_body.Source`` at times ``t`` (s) and ``ns``."""
        from ._trace_kernels import SAMPLE_FLOATS, SAMPLE_INTS

        idx = np.ascontiguousarray(idx, dtype=np.int64)
        k = len(idx)
        F = np.empty((k, len(SAMPLE_FLOATS)))
        I = np.empty((k, len(SAMPLE_INTS)), dtype=np.int64)
        src.gather(idx, np.ascontiguousarray(t, dtype=np.float64), np.ascontiguousarray(ns, dtype=np.int64), F, I)
        return _Rows(F, I, src.p_k[idx], src.rho[idx])

    @staticmethod
    def concat(rows: list) -> "_Rows":
        return _Rows(*(np.concatenate([getattr(r, f) for r in rows]) for f in ("F", "I", "p_k", "rho")))


# -- content -----------------------------------------------------------------

def _diagnostic_time(d, t: np.ndarray, sample_line: np.ndarray) -> float:
    """Planned time of a diagnostic: its own, its worst or first sample's, or where its line runs."""
    if d.time is not None and math.isfinite(d.time):
        return float(d.time)
    for k in (d.worst_sample, d.first_sample):
        if k is not None and 0 <= k < len(t):
            return float(t[k])
    if d.line is not None and len(t):
        hit = np.nonzero(sample_line >= d.line)[0]
        if hit.size:
            return float(t[hit[0]])
        return float(t[-1])
    return 0.0


class ScenePoints:
    """Chooses the samples of the toolpath line strip, at most ``cap``, chunk by chunk.

    Every sample has a priority: the first and the last sample always stay;
    a segment end (a corner) ranks above every other sample, corners among
    themselves by the trailing zero bits of their ordinal (1, 2, 3, ...) and
    other samples by those of their index.  The strip draws the samples of
    priority >= L for the smallest L that fits the cap: all samples when they
    fit; else every corner plus every 2**L-th sample; if the corners alone are
    too many, every 2**(L-64)-th corner.  The count at a given L only grows
    as samples arrive, so raising L whenever the samples so far exceed the cap
    ends at the same L as deciding on the whole program: the choice does not
    depend on the chunks, and memory stays at about ``cap`` points.
    """

    _CORNER = 64
    _ALWAYS = 1 << 20

    def __init__(self, cap: int = MAX_SCENE_POINTS):
        if cap < 2:
            raise ValueError("the toolpath scene needs room for at least 2 points")
        self.cap, self.level = cap, 0
        self._corners = 0  # corners seen so far
        self._g = np.zeros(0, np.int64)
        self._prio = np.zeros(0, np.int64)
        self._p = np.zeros((0, 3))
        self._kappa = np.zeros(0)
        self._last = None  # (g, p_k, kappa) of the latest sample

    def add(self, g: np.ndarray, p_k: np.ndarray, kappa: np.ndarray, corner: np.ndarray) -> None:
        """Samples ``g`` (whole-program indices, consecutive, continuing the previous
        call's) with their points (n, 3) mm in K, condition numbers and corner flags."""
        if len(g) == 0:
            return
        from ._trace_kernels import scene_select

        g = np.asarray(g, dtype=np.int64)
        if len(g) > 1 and int(g[-1] - g[0]) != len(g) - 1:
            raise ValueError("scene samples must be consecutive")
        corner = np.ascontiguousarray(corner, dtype=bool)
        keep = np.empty(len(g), dtype=np.int64)
        prio = np.empty(len(g), dtype=np.int64)
        # the priorities (see the class docstring) and the samples at the level, one pass
        k, self._corners = scene_select(int(g[0]), corner, self._corners, self.level, self._ALWAYS,
                                        self._CORNER, keep, prio)
        sel = keep[:k]
        self._last = (int(g[-1]), np.asarray(p_k[-1], dtype=np.float64), float(kappa[-1]))
        self._g = np.concatenate([self._g, g[sel]])
        self._prio = np.concatenate([self._prio, prio[:k]])
        self._p = np.concatenate([self._p, np.asarray(p_k, dtype=np.float64)[sel]])
        self._kappa = np.concatenate([self._kappa, np.asarray(kappa, dtype=np.float64)[sel]])
        self._thin()

    def _thin(self) -> None:
        budget = self.cap - 2  # room besides the first and the last sample
        inner = (self._g > 0) & (self._g < self._last[0])
        if int(inner.sum()) <= budget:
            return
        prio = self._prio[inner]
        # the smallest level >= the current one at which at most `budget` inner samples
        # stay: counts of each priority, summed from the top (one pass, where raising the
        # level one step at a time took a pass per step)
        counts = np.bincount(prio[prio >= self.level] - self.level)
        at_least = np.cumsum(counts[::-1])[::-1]  # at_least[j]: samples of priority >= level + j
        self.level += int(np.argmax(np.append(at_least, 0) <= budget))
        keep = self._prio >= self.level
        self._g, self._prio, self._p, self._kappa = (a[keep] for a in (self._g, self._prio, self._p, self._kappa))

    def points(self):
        """(indices (k,), points (k, 3), kappa (k,)) of the strip, in sample order."""
        if self._last is None:
            return np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0)
        g_last, p_last, k_last = self._last
        inner = self._g != g_last
        return (np.append(self._g[inner], g_last), np.vstack([self._p[inner], p_last[None]]),
                np.append(self._kappa[inner], k_last))


def _corner_flags(samples, lo: int) -> np.ndarray:
    """(n - lo,) bool: samples lo.. of ``samples`` that end a segment with samples."""
    n = len(samples)
    count = np.asarray(samples.seg_count)
    ends = (np.asarray(samples.seg_first) + count - 1)[count > 0]
    flag = np.zeros(n, dtype=bool)
    flag[ends[(ends >= 0) & (ends < n)]] = True
    return flag[lo:]


def _scene_points(result, cap: int = MAX_SCENE_POINTS) -> np.ndarray:
    """Indices of the samples drawn in the toolpath line strip of a whole Result (see
    :class:`ScenePoints`)."""
    sp = ScenePoints(cap)
    n = len(result.samples)
    sp.add(np.arange(n), np.asarray(result.joints.p_k), np.asarray(result.joints.kappa),
           _corner_flags(result.samples, 0))
    return sp.points()[0]


def _read_bytes(path) -> bytes | None:
    try:
        with open(path, "rb") as f:
            return f.read()
    except (OSError, TypeError):
        return None


class _ProgramFile:
    """An attachment copied from the program file at close, piece by piece (a program read
    in pieces keeps no text: a 10 M-line one is ~300 MB), checked against its sha256."""

    def __init__(self, path: str, sha256: str):
        self.path, self.sha256 = path, sha256


def _attachments(summary, report_json):
    """(name, media type, bytes or :class:`_ProgramFile`) of the program, the machine file
    and the report, in that order."""
    out = []
    src = summary.source
    name = os.path.basename(src.path) or "program.ngc"
    if src.text is not None:
        out.append((name, "text/plain", src.text.encode("utf-8")))
    elif src.path and os.path.isfile(src.path):
        out.append((name, "text/plain", _ProgramFile(src.path, src.sha256)))
    m = summary.machine
    data = _read_bytes(m.source)
    if data is None and m.source.startswith("<embedded"):
        from ..machine.load import DEFAULT_MACHINE_FILE, _default_bytes

        data, name = _default_bytes(), DEFAULT_MACHINE_FILE
    else:
        name = os.path.basename(m.source)
    if data is not None:
        out.append((name or "machine.toml", "application/toml", data))
    if report_json is not None:
        out.append(("report.json", "application/json", bytes(report_json)))
    return out


def _metadata(summary, rate_hz, transform_rate_hz, topics, encoding="json"):
    m, src = summary.machine, summary.source
    try:
        options = json.dumps(dataclasses.asdict(summary.options), default=str, sort_keys=True)
    except TypeError:  # not a dataclass (e.g. a test's namespace)
        options = json.dumps(vars(summary.options), default=str, sort_keys=True)
    lim = m.limits
    return {
        "orthopost": {
            "version": __version__,
            "program": src.path,
            "program_sha256": src.sha256,
            "program_lines": str(src.n_lines),
            "machine": m.source,
            "machine_name": m.name,
            "machine_sha256": m.sha256,
            "options": options,
            "rate_hz": repr(float(rate_hz)),
            "transform_rate_hz": repr(float(transform_rate_hz)),
            "topics": json.dumps(list(topics)),
            "encoding": encoding,
            "plan_mode": str(summary.mode),
            "cycle_time_s": repr(float(summary.cycle_time)),
            "passed": json.dumps(not _diag.has_errors(summary.diagnostics)),
            "display_frame": "K (kinematic frame: actuator axes, origin at the isotropic point), metres",
        },
        "limits": {
            "psi_min": repr(lim.psi_min), "psi_max": repr(lim.psi_max),
            "kappa_max": repr(lim.kappa_max), "alpha_max_deg": repr(math.degrees(lim.alpha_max)),
            "velocity_max_mm_s": json.dumps(m.velocity_max.tolist()),
            "acceleration_max_mm_s2": json.dumps(m.acceleration_max.tolist()),
            "stroke_min_mm": json.dumps(list(m.joints.stroke_min)),
            "stroke_max_mm": json.dumps(list(m.joints.stroke_max)),
            "allowable_stress_mpa": repr(m.bars.allowable_stress),
            "prescribed_min_k_mm": json.dumps(list(m.workspace.prescribed_min)),
            "prescribed_max_k_mm": json.dumps(list(m.workspace.prescribed_max)),
            "frame_rotation": json.dumps(m.rotation.tolist()),
            "frame_origin_mm": json.dumps(m.origin.tolist()),
        },
    }


def _machine_parts(machine):
    """The machine's meshes, with Ctrl-C held back until they are made.

    They are made in plain numpy now (``geometry._glb``, no trimesh import at the
    close), but the guard stays for any mesh library behind ``machine_parts``:
    trimesh catches ``BaseException`` in places (optional imports, merging a
    mesh's colours) and carries on without what failed, so a KeyboardInterrupt
    landing there was swallowed and the run finished with a *different*
    trace.  In the main thread SIGINT is recorded meanwhile and re-delivered after.
    """
    def parts():
        from ..geometry.machine_model import machine_parts

        return machine_parts(machine)

    if threading.current_thread() is not threading.main_thread():
        return parts()
    caught = []
    try:
        previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    except ValueError:  # not the main interpreter's thread
        return parts()
    try:
        return parts()
    finally:
        signal.signal(signal.SIGINT, previous)
        if caught:
            if callable(previous):
                previous(signal.SIGINT, None)
            elif previous == signal.SIG_DFL:
                os.kill(os.getpid(), signal.SIGINT)


def _topic_list(topics) -> list[str]:
    if topics is None:
        return list(TOPICS)
    if isinstance(topics, str):  # "--trace-topics /path,/conditioning"
        topics = [t.strip() for t in topics.split(",") if t.strip()]
    topics = list(dict.fromkeys(topics))
    unknown = [t for t in topics if t not in TOPICS]
    if unknown:
        raise ValueError(f"unknown trace topic(s) {', '.join(unknown)}; known: {', '.join(TOPICS)}")
    return topics


class TraceWriter:
    """Writes one MCAP trace chunk by chunk: ``add(chunk)`` for each chunk in order, then
    ``close(summary)``; ``abort()`` after a failure (see ``orthopost.stream`` for chunks).

    The file is a temporary beside ``path`` until :meth:`close` renames it
    (atomic); :meth:`abort` deletes it and leaves ``path`` as it was.  Memory
    stays bounded: the body is written as the chunks come (a chunk's kept
    samples are rendered and compressed, then dropped); what is kept for the
    close is the last sample, one row per diagnostic's worst sample and the
    toolpath scene's points (at most :data:`MAX_SCENE_POINTS`).

    Parameters
    ----------
    path : output file (``.mcap``)
    rate_hz : float, samples kept per second of planned machine time (``--trace-rate``),
        default :data:`DEFAULT_RATE_HZ`
    topics : iterable of topic names, or one comma-separated string (``--trace-topics``);
        default all of :data:`TOPICS`
    transform_rate_hz : float, rate of ``/tf`` (at most ``rate_hz``: a higher one is lowered
        to it), default :data:`DEFAULT_TRANSFORM_RATE_HZ`
    zstd_level : chunk compression level, or None (the default): zstd's fast strategy
        with a small hash table (``_trace_mcap.FAST_PARAMETERS``), faster than level 1 and
        about as small on trace JSON (used where the encoding's chunks are zstd:
        :data:`CHUNK_COMPRESSION`)
    inputs : the run's input paths; the trace is never written over one of them
    encoding : ``"protobuf"`` or ``"json"`` (:data:`ENCODINGS`), default :data:`DEFAULT_ENCODING`

    Raises
    ------
    ValueError for a bad rate or an unknown topic (misuse), before any file is
    made; OSError (including :class:`~orthopost.outputs.atomic.OutputRefused`)
    when the file cannot be written.
    """

    def __init__(self, path, *, rate_hz: float = DEFAULT_RATE_HZ, topics=None,
                 transform_rate_hz: float = DEFAULT_TRANSFORM_RATE_HZ, zstd_level: int | None = None,
                 inputs=(), encoding: str = DEFAULT_ENCODING):
        from . import _trace_layout
        from . import _trace_scene as scene
        from ._trace_layout import Chunker, StepLayout
        from ._trace_mcap import BulkMcapWriter

        if encoding not in ENCODINGS:
            raise ValueError(f"unknown trace encoding {encoding!r}; known: {', '.join(ENCODINGS)}")
        self.encoding = encoding
        self.topics = _topic_list(topics)
        decimate(np.zeros(0), rate_hz)  # validates the rate before anything is written
        self.rate_hz = float(rate_hz)
        self.transform_rate_hz = min(float(transform_rate_hz), self.rate_hz)
        decimate(np.zeros(0), self.transform_rate_hz)
        self.path = os.fspath(path)
        self._cm = atomic_open(path, inputs=inputs)
        self._f = self._cm.__enter__()
        self._done = False
        try:
            from ._trace_mcap import FAST_PARAMETERS, PROTO_PARAMETERS

            self._writer = BulkMcapWriter(self._f, zstd_level=zstd_level, library=f"orthopost {__version__}",
                                          compression=CHUNK_COMPRESSION[encoding],
                                          zstd_parameters=PROTO_PARAMETERS if encoding == "protobuf"
                                          else FAST_PARAMETERS)
            proto = encoding == "protobuf"
            if proto:
                from . import _trace_proto
            schema_ids, self.channel_ids = {}, {}
            for topic in self.topics:
                name = TOPICS[topic][0]
                if name not in schema_ids:
                    schema_ids[name] = (self._writer.add_schema(name, "protobuf", _trace_proto.schema_data(name))
                                        if proto else self._writer.add_schema(name, "jsonschema", load_schema(name)))
                self.channel_ids[topic] = self._writer.add_channel(topic, encoding, schema_ids[name])
            sample = []
            for topic in SAMPLE_TOPICS:
                if topic in self.channel_ids:
                    fields = _fields(TOPICS[topic][0])
                    sample.append((self.channel_ids[topic], TOPICS[topic][0]) if proto else
                                  (self.channel_ids[topic], list(_template(fields).parts),
                                   [name for name, _, _ in fields]))
            if proto:
                self._layout = _trace_proto.ProtoStepLayout(sample, self.channel_ids.get("/tf"))
            else:
                tf = (self.channel_ids["/tf"], scene.transforms_template()) if "/tf" in self.channel_ids else None
                self._layout = StepLayout(sample, tf)
            self._chunk_bytes = _trace_layout.CHUNK_BYTES
            self._chunker = Chunker(self._writer, self._chunk_bytes)
        except BaseException:
            self.abort()
            raise
        # carried from chunk to chunk
        self._next = 0  # whole-program index of the first sample not yet seen
        self._prev_bin = None  # decimation interval of the latest sample
        self._prev_tf_bin = None  # /tf interval of the latest body step (JSON)
        self._body = None  # the protobuf body's chunks (_trace_body.ProtoBody), from the first chunk
        self._ns_max = 0  # running maximum of the log times
        # the latest sample: (_trace_body.Source of it alone, [0], t, ns, it is an interval's
        # first, its whole-program index)
        self._held = None
        self._start = None  # time of sample 0 when the first chunk had no other sample
        self._candidates: dict[int, tuple] = {}  # worst sample -> (_Rows, in the body)
        self._machine = None
        self._scene = ScenePoints(MAX_SCENE_POINTS) if "/scene/toolpath" in self.channel_ids else None

    # -- the body ---------------------------------------------------------------------
    def add(self, chunk) -> None:
        """Write the kept samples of the next chunk (a pipeline Result; a whole program
        is its own one chunk)."""
        if self._done:
            raise ValueError("trace writer is closed")
        span = getattr(chunk, "span", None)
        g0 = span.first_sample if span is not None else 0
        seg0 = span.first_segment if span is not None else 0
        self._machine = chunk.machine
        t_all = np.asarray(chunk.plan.t, dtype=np.float64)
        n = len(t_all)
        s0 = max(0, self._next - g0)  # the first sample is the previous chunk's last: skip it
        worst = sorted({int(d.worst_sample) for d in chunk.diagnostics if d.worst_sample is not None})
        if s0 >= n:
            return
        if n == 1 and span is not None and not span.last:
            # only the shared sample (segments without samples): the next chunk starts with
            # the same sample and knows the segment it belongs to; its time is this one's
            # (the next starts after this chunk's dwells)
            if s0 == 0 and self._start is None:
                self._start = float(t_all[0])
            return
        t = t_all[s0:]
        if s0 == 0 and self._start is not None:
            t = t.copy()
            t[0], self._start = self._start, None
        if not np.isfinite(t).all():
            raise ValueError("plan.t must be finite to write a trace")
        from ._trace_body import ProtoBody, Source
        from ._trace_kernels import times_and_firsts

        src = Source.of(chunk, g0, seg0)
        if self.encoding == "protobuf" and self._body is None:
            self._body = ProtoBody(self._writer, self._layout, chunk.machine.revolute_axes,
                                   self.transform_rate_hz, self._chunk_bytes)
        # log times rint(t * 1e9), never decreasing, and the decimation intervals' first
        # samples (as _bin_firsts), in one pass
        ns = np.empty(len(t), dtype=np.int64)
        first = np.empty(len(t), dtype=bool)
        times_and_firsts(np.ascontiguousarray(t), self.rate_hz,
                         0.0 if self._prev_bin is None else self._prev_bin, self._prev_bin is not None,
                         self._ns_max, ns, first)

        # the diagnostics' worst samples, kept aside until the close says which are needed
        for g in worst:
            j = g - g0
            if s0 <= j < n and g not in self._candidates:
                i = j - s0
                self._candidates[g] = (_Rows.of_source(src, [j], t[i:i + 1], ns[i:i + 1]), bool(first[i]))
            elif self._held is not None and g == self._held[5]:
                self._candidates.setdefault(g, (_Rows.of_source(*self._held[:4]), self._held[4]))

        if self._held is not None and self._held[4]:
            self._emit_held()
        body = np.nonzero(first[:-1])[0]  # local to t; the chunk's last sample is held back
        if self._body is not None:
            self._body.add(src, body + s0, t[body], ns[body])
        else:
            block = self._layout.steps_per_block()
            for a in range(0, len(body), block):
                sel = body[a:a + block]
                self._emit(_Rows.of_source(src, sel + s0, t[sel], ns[sel]))
        self._held = (src.one(n - 1), np.zeros(1, np.int64), t[-1:].copy(), ns[-1:].copy(), bool(first[-1]),
                      g0 + n - 1)

        if self._scene is not None:
            jt = chunk.joints
            self._scene.add(np.arange(g0 + s0, g0 + n), np.asarray(jt.p_k)[s0:], np.asarray(jt.kappa)[s0:],
                            _corner_flags(chunk.samples, s0))
        self._prev_bin = float(np.floor(t[-1] * self.rate_hz))
        self._ns_max = int(ns[-1])
        self._next = g0 + n

    def _emit_held(self, *, last: bool = False) -> None:
        """Append the held sample as a body step."""
        src, idx, t, ns = self._held[:4]
        if self._body is not None:
            self._body.add(src, idx, t, ns, last=last)
        else:
            self._emit(_Rows.of_source(src, idx, t, ns), last=last)

    def _emit(self, rows: _Rows, *, last: bool = False) -> None:
        """Append body steps (``last``: these end the program; the last one gets a /tf)."""
        from . import _trace_scene as scene

        tf_rows = np.zeros(0, np.int64)
        tb = np.floor(rows.t * self.transform_rate_hz)
        tf_first = _bin_firsts(rows.t, self.transform_rate_hz, self._prev_tf_bin)
        if last:
            tf_first[-1] = True
        self._prev_tf_bin = float(tb[-1])
        if self._layout.tf_channel is None:
            self._chunker.add(self._render(rows, tf_rows))
            return
        sel = np.nonzero(tf_first)[0]
        rho, p_k = rows.rho[sel], rows.p_k[sel]
        quats = scene.leg_frames(p_k, rho, self._machine.revolute_axes)
        ok = (np.isfinite(rho).all(axis=1) & np.isfinite(p_k).all(axis=1)
              & np.isfinite(quats).all(axis=(1, 2)))
        tf_rows = sel[ok]
        self._chunker.add(self._render(rows, tf_rows, p_k[ok], rho[ok], quats[ok]))

    def _render(self, rows: _Rows, tf_rows, p_k=None, rho=None, quats=None) -> Piece:
        """The records of body steps ``rows``, those of ``tf_rows`` with their ``/tf``
        (tool points, actuator positions (m, 3) mm, leg quaternions (m, 3, 4))."""
        from . import _trace_scene as scene

        if self.encoding == "protobuf":
            if p_k is None:
                p_k, rho, quats = np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3, 4))
            return self._layout.render(rows.F, rows.I, tf_rows, rows.ns[tf_rows], p_k, rho, quats)
        tf_cols = [] if p_k is None else scene.transforms_columns(rows.ns[tf_rows], p_k, rho, quats)
        return self._layout.render(rows.F, rows.I, tf_rows, tf_cols)

    # -- the end ---------------------------------------------------------------------
    def close(self, summary, *, report_json: bytes | None = None) -> TraceSummary:
        """Finish the file and rename it over ``path``.

        Parameters
        ----------
        summary : ``orthopost.stream.Summary`` of the program (``summary_of(result)``
            for a whole Result): source, machine, options, mode, cycle_time,
            diagnostics (whole-program sample indices, ``time`` set)
        report_json : bytes of the JSON report, attached as ``report.json`` when given
        """
        if self._done:
            raise ValueError("trace writer is closed")
        try:
            stats, atts = self._finish(summary, report_json)
            self._f.flush()
            self._done = True
            self._cm.__exit__(None, None, None)
        except BaseException:
            self.abort()
            raise
        by_id = {v: k for k, v in self.channel_ids.items()}
        counts = {by_id[c]: n for c, n in stats["channel_message_counts"].items()}
        return TraceSummary(path=self.path, message_count=stats["message_count"],
                            topic_counts={tp: counts.get(tp, 0) for tp in self.topics},
                            start_ns=stats["message_start_time"], end_ns=stats["message_end_time"],
                            chunk_count=stats["chunk_count"], bytes=stats["bytes"],
                            attachments=tuple(a[0] for a in atts))

    def abort(self) -> None:
        """Stop after a failure: no file is left and ``path`` keeps its old content."""
        if self._done:
            return
        self._done = True
        with contextlib.suppress(Exception):
            self._writer.close()
        exc = RuntimeError("trace aborted")
        with contextlib.suppress(RuntimeError):
            self._cm.__exit__(RuntimeError, exc, None)

    def _finish(self, summary, report_json):
        from . import _trace_scene as scene
        from ._trace_layout import join_pieces, sparse_piece

        m = summary.machine if self._machine is None else self._machine
        self._machine = m
        ids = self.channel_ids
        if self._held is not None:
            self._emit_held(last=True)
            last_g = self._held[5]
        else:
            last_g = -1
        if self._body is not None:
            self._body.flush()
        self._chunker.flush()

        # what needs the whole program, in time order: (ns, group, order, piece)
        late = []
        if self._layout.step is not None:
            body = {g for g, (_, in_body) in self._candidates.items() if in_body} | {last_g}
            wanted = sorted({int(d.worst_sample) for d in summary.diagnostics
                             if d.worst_sample is not None} - body)
            # a worst sample that no chunk's diagnostics named (a diagnostic found only
            # over the whole program) cannot be written any more: its log still is
            have = [g for g in wanted if g in self._candidates]
            if have:
                rows = _Rows.concat([self._candidates[g][0] for g in have])
                piece = self._render(rows, np.zeros(0, np.int64))
                per = len(self._layout.channels)
                for r in range(len(have)):
                    late.append((int(rows.ns[r]), 0, r, _slice(piece, r * per, (r + 1) * per)))
        if self.encoding == "protobuf":
            from . import _trace_proto

            def encode(topic, payload):
                return _trace_proto.from_json(TOPICS[topic][0], payload)
            toolpath = _trace_proto.toolpath_scene
        else:
            def encode(topic, payload):
                return payload
            toolpath = scene.toolpath_scene
        statics = []
        if "/tf" in ids:
            statics.append((ids["/tf"], 0, encode("/tf", scene.static_transforms(m.rotation, m.origin))))
        if "/scene/workspace" in ids:
            statics.append((ids["/scene/workspace"], 0,
                            encode("/scene/workspace", scene.workspace_scene(m.prescribed_box))))
        if "/scene/machine" in ids:
            statics.append((ids["/scene/machine"], 0, encode("/scene/machine", scene.machine_scene(
                m.L, m.stroke, _machine_parts(m)))))
        if self._scene is not None:
            _, pts, kappa = self._scene.points()
            statics.append((ids["/scene/toolpath"], 0, toolpath(pts, kappa, m.limits.kappa_max)))
        for k, item in enumerate(statics):
            late.append((0, 1, k, sparse_piece([item])))
        if "/diagnostics" in ids:
            for k, d in enumerate(summary.diagnostics):
                time = float(d.time) if d.time is not None and math.isfinite(d.time) else 0.0
                ns = max(int(round(time * 1e9)), 0)
                late.append((ns, 2, k, sparse_piece([(ids["/diagnostics"], ns, encode("/diagnostics", scene.log_message(
                    ns, scene.LEVELS.get(int(d.severity), 0), f"{d.code}: {d.message}",
                    f"orthopost.{d.check}", d.file or summary.source.path, d.line or 0)))])))
        late.sort(key=lambda x: x[:3])
        self._chunker.add(join_pieces([x[3] for x in late]))
        self._chunker.flush()

        atts = _attachments(summary, report_json)
        for name, media, data in atts:
            if isinstance(data, _ProgramFile):
                with open(data.path, "rb") as f:
                    digest = self._writer.add_attachment_file(name, media, f,
                                                              os.fstat(f.fileno()).st_size)
                if digest != data.sha256:
                    raise OSError(f"{data.path}: the program changed while it was processed "
                                  "(its sha256 differs from the one read); the trace is not written")
            else:
                self._writer.add_attachment(name, media, data)
        for name, data in _metadata(summary, self.rate_hz, self.transform_rate_hz, self.topics,
                                    self.encoding).items():
            self._writer.add_metadata(name, data)
        return self._writer.finish(), atts


def _slice(piece: Piece, i: int, j: int) -> Piece:
    """Messages [i, j) of a piece."""
    from ._trace_layout import Piece

    off = np.concatenate([[0], np.cumsum(piece.length)])
    return Piece(piece.data[off[i]:off[j]], piece.channel[i:j], piece.log_time[i:j], piece.length[i:j])


def _whole_summary(result):
    """The Summary of a whole Result, each diagnostic's ``time`` set (its own, else its
    worst or first sample's, else when the program reaches its line)."""
    from ..stream import summary_of

    s = summary_of(result)
    if all(d.time is not None and math.isfinite(d.time) for d in s.diagnostics):
        return s
    t = np.asarray(result.plan.t, dtype=np.float64)
    tp = result.toolpath
    sample_line = (np.asarray(tp.line, dtype=np.int64)[np.asarray(result.samples.segment)]
                   if len(tp) else np.zeros(len(t), np.int64))
    diags = tuple(d if d.time is not None and math.isfinite(d.time)
                  else d.with_(time=_diagnostic_time(d, t, sample_line)) for d in s.diagnostics)
    return dataclasses.replace(s, diagnostics=diags)


def write_trace(path, result, *, rate_hz: float = DEFAULT_RATE_HZ, topics=None,
                report_json: bytes | None = None, inputs=(),
                transform_rate_hz: float = DEFAULT_TRANSFORM_RATE_HZ,
                zstd_level: int | None = None, encoding: str = DEFAULT_ENCODING) -> TraceSummary:
    """Write the MCAP trace of one pipeline :class:`~orthopost.pipeline.Result`, atomically.

    The one-chunk case of :class:`TraceWriter` (same parameters):
    ``add(result); close(summary_of(result), report_json=report_json)``.

    Raises
    ------
    ValueError for a bad rate or an unknown topic (misuse); OSError (including
    :class:`~orthopost.outputs.atomic.OutputRefused`) when the file cannot be written.
    """
    w = TraceWriter(path, rate_hz=rate_hz, topics=topics, transform_rate_hz=transform_rate_hz,
                    zstd_level=zstd_level, inputs=inputs, encoding=encoding)
    try:
        w.add(result)
        summary = _whole_summary(result)
    except BaseException:
        w.abort()
        raise
    return w.close(summary, report_json=report_json)
