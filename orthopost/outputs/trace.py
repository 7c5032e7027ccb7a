"""The MCAP trace: per-sample machine quantities for review in Foxglove.

Entry point: :func:`write_trace`.  Topics, fields and units are documented in
``docs/trace.md``; every channel's JSON Schema is a file under
``orthopost/outputs/schemas/`` (the orthopost channels' field order is their
schema's property order).

Decimation
----------
Samples are densified in space (every 0.5 mm), so in time they are sparse at
low feed and dense at rapid feed.  The trace keeps, for every interval
``[k/rate, (k+1)/rate)`` of planned machine time, the **first sample** that
falls into it -- actual samples, never interpolated values, each message
stamped with its sample's own planned time -- plus the first and last sample
and the worst sample of every diagnostic, so decimation never hides a
violation.  ``/tf`` uses the same rule at ``transform_rate_hz`` over the
samples already kept (a subset of them), skipping unreachable samples.

Times are nanoseconds from program start (``round(t * 1e9)``), never
decreasing in file order; sparse messages (scenes, logs, static transform)
sit after every sample message of the same or earlier time.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass
from importlib import resources

import numpy as np

from .. import diagnostics as _diag
from .._version import __version__
from . import _trace_scene as scene
from ._trace_json import Hole, Template
from ._trace_layout import Bulk, Sparse, write_messages
from ._trace_mcap import BulkMcapWriter
from .atomic import atomic_open

__all__ = ["TOPICS", "TraceSummary", "write_trace", "load_schema", "decimate"]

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

#: largest number of points of the toolpath line strip (~140 bytes of JSON each)
MAX_SCENE_POINTS = 100_000


def load_schema(name: str) -> bytes:
    """The JSON Schema file of a schema name (e.g. ``"foxglove.Log"``), as bytes."""
    return resources.files(__package__).joinpath("schemas", f"{name}.json").read_bytes()


@dataclass(frozen=True)
class TraceSummary:
    """What :func:`write_trace` wrote.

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
    (k,) int64, sorted, unique
    """
    if not (rate_hz > 0 and math.isfinite(rate_hz)):
        raise ValueError(f"trace rate must be a positive number of Hz, got {rate_hz!r}")
    n = len(t)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    b = np.floor(np.asarray(t, dtype=np.float64) * rate_hz)
    first = np.ones(n, dtype=bool)
    first[1:] = b[1:] != b[:-1]
    first[-1] = True
    keep = np.asarray([k for k in keep if k is not None and 0 <= k < n], dtype=np.int64)
    first[keep] = True
    return np.nonzero(first)[0].astype(np.int64)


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
    parts: list = []
    for k, (name, kind, required) in enumerate(fields):
        parts.append(("{" if k == 0 else ",") + json.dumps(name) + ":")
        if kind == "i":
            parts.append(Hole("i", 11))
        else:
            parts.append(Hole(kind, omit_nonfinite=(kind == "f" and not required)))
    parts.append("}")
    return Template(parts)


def _sample_columns(result, idx: np.ndarray) -> dict[str, np.ndarray]:
    """Every orthopost channel field at the kept samples ``idx``, by field name."""
    smp, jt, plan, tp, m = result.samples, result.joints, result.plan, result.toolpath, result.machine
    seg = np.asarray(smp.segment)[idx].astype(np.int64)
    cols = {
        "t": np.asarray(plan.t, dtype=np.float64)[idx],
        "sample": idx,
        "segment": seg,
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


class _SampleBlocks:
    """Per-sample columns computed block by block (a long program's columns for every
    kept sample at once would take gigabytes); the four sample channels render the
    same block one after the other, so the last block is cached."""

    def __init__(self, result, idx: np.ndarray):
        self.result, self.idx = result, idx
        self._key, self._cols = None, None

    def columns(self, lo: int, hi: int, names) -> list:
        if self._key != (lo, hi):
            self._key, self._cols = (lo, hi), _sample_columns(self.result, self.idx[lo:hi])
        return [self._cols[n] for n in names]


# -- content -----------------------------------------------------------------

def _nanoseconds(t: np.ndarray) -> np.ndarray:
    t = np.asarray(t, dtype=np.float64)
    if t.size and not np.isfinite(t).all():
        raise ValueError("plan.t must be finite to write a trace")
    ns = np.rint(np.maximum(t, 0.0) * 1e9).astype(np.int64)
    return np.maximum.accumulate(ns) if ns.size else ns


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


def _scene_points(result, cap: int = MAX_SCENE_POINTS) -> np.ndarray:
    """Indices of the samples drawn in the toolpath line strip, at most ``cap``.

    All samples when they fit; else segment ends (the corners) first, filled up
    with a regular stride; if the corners alone are too many, evenly spaced ones.
    """
    n = len(result.samples)
    if n <= cap:
        return np.arange(n)
    smp = result.samples
    ends = np.asarray(smp.seg_first) + np.asarray(smp.seg_count) - 1
    ends = np.unique(np.concatenate([[0, n - 1], ends[np.asarray(smp.seg_count) > 0]]))
    if len(ends) >= cap:
        return ends[np.unique(np.linspace(0, len(ends) - 1, cap).round().astype(np.int64))]
    stride = int(math.ceil(n / (cap - len(ends))))
    return np.unique(np.concatenate([np.arange(0, n, stride), ends]))


def _read_bytes(path) -> bytes | None:
    try:
        with open(path, "rb") as f:
            return f.read()
    except (OSError, TypeError):
        return None


def _attachments(result, report_json):
    out = []
    src = result.source
    text = src.text.encode("utf-8") if src.text is not None else _read_bytes(src.path)
    if text is not None:
        out.append((os.path.basename(src.path) or "program.ngc", "text/plain", text))
    m = result.machine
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


def _metadata(result, rate_hz, transform_rate_hz, topics):
    m, src = result.machine, result.source
    try:
        options = json.dumps(dataclasses.asdict(result.options), default=str, sort_keys=True)
    except TypeError:  # not a dataclass (e.g. a test's namespace)
        options = json.dumps(vars(result.options), default=str, sort_keys=True)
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
            "plan_mode": str(result.plan.mode),
            "cycle_time_s": repr(float(result.plan.cycle_time)),
            "passed": json.dumps(not _diag.has_errors(result.diagnostics)),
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


def write_trace(path, result, *, rate_hz: float = 1000.0, topics=None,
                report_json: bytes | None = None, inputs=(),
                transform_rate_hz: float = 100.0, zstd_level: int = 3) -> TraceSummary:
    """Write the MCAP trace of one pipeline :class:`~orthopost.pipeline.Result`, atomically.

    Parameters
    ----------
    path : output file (``.mcap``)
    result : pipeline Result (source, machine, options, toolpath, samples, joints, plan, diagnostics)
    rate_hz : float, samples kept per second of planned machine time (``--trace-rate``)
    topics : iterable of topic names, or one comma-separated string (``--trace-topics``);
        default all of :data:`TOPICS`
    report_json : bytes of the JSON report, attached as ``report.json`` when given
    inputs : the run's input paths; the trace is never written over one of them
    transform_rate_hz : float, rate of ``/tf`` (at most ``rate_hz``), default 100 Hz
    zstd_level : chunk compression level

    Raises
    ------
    ValueError for a bad rate or an unknown topic (misuse); OSError (including
    :class:`~orthopost.outputs.atomic.OutputRefused`) when the file cannot be written.
    """
    if topics is None:
        topics = list(TOPICS)
    else:
        if isinstance(topics, str):  # "--trace-topics /path,/conditioning"
            topics = [t.strip() for t in topics.split(",") if t.strip()]
        topics = list(dict.fromkeys(topics))
        unknown = [t for t in topics if t not in TOPICS]
        if unknown:
            raise ValueError(f"unknown trace topic(s) {', '.join(unknown)}; known: {', '.join(TOPICS)}")
    decimate(np.zeros(0), rate_hz)  # validates the rate before anything is written
    transform_rate_hz = min(float(transform_rate_hz), float(rate_hz))

    with atomic_open(path, inputs=inputs) as f:
        writer = BulkMcapWriter(f, zstd_level=zstd_level, library=f"orthopost {__version__}")
        try:
            channel_ids, atts, stats = _fill(writer, result, topics, rate_hz, transform_rate_hz,
                                             report_json)
        finally:
            writer.close()
    by_id = {v: k for k, v in channel_ids.items()}
    counts = {by_id[c]: n for c, n in stats["channel_message_counts"].items()}
    return TraceSummary(path=os.fspath(path), message_count=stats["message_count"],
                        topic_counts={tp: counts.get(tp, 0) for tp in topics},
                        start_ns=stats["message_start_time"], end_ns=stats["message_end_time"],
                        chunk_count=stats["chunk_count"], bytes=stats["bytes"],
                        attachments=tuple(a[0] for a in atts))


def _fill(writer: BulkMcapWriter, result, topics, rate_hz, transform_rate_hz, report_json):
    """Write every record of the trace through ``writer``.

    Returns (topic -> channel id, attachments written, writer statistics).
    """
    t = np.asarray(result.plan.t, dtype=np.float64)
    keep = [0, len(t) - 1] + [d.worst_sample for d in result.diagnostics]
    idx = decimate(t, rate_hz, keep)
    step_ns = _nanoseconds(t)[idx]
    tp = result.toolpath
    sample_line = (np.asarray(tp.line, dtype=np.int64)[np.asarray(result.samples.segment)]
                   if len(tp) else np.zeros(len(t), np.int64))

    schema_ids, channel_ids = {}, {}
    for topic in topics:
        name = TOPICS[topic][0]
        if name not in schema_ids:
            schema_ids[name] = writer.add_schema(name, "jsonschema", load_schema(name))
        channel_ids[topic] = writer.add_channel(topic, "json", schema_ids[name])

    bulks: list[Bulk] = []
    all_steps = np.arange(len(idx), dtype=np.int64)
    blocks = _SampleBlocks(result, idx)
    for topic in SAMPLE_TOPICS:
        if topic in channel_ids:
            fields = _fields(TOPICS[topic][0])
            names = [name for name, _, _ in fields]
            bulks.append(Bulk(channel_ids[topic], _template(fields),
                               lambda lo, hi, names=names: blocks.columns(lo, hi, names), all_steps))
    m = result.machine
    jt = result.joints
    if "/tf" in channel_ids and len(idx):
        sub = decimate(t[idx], transform_rate_hz)
        rho = np.asarray(jt.rho)[idx[sub]]
        p_k = np.asarray(jt.p_k)[idx[sub]]
        quats = scene.leg_frames(p_k, rho, m.revolute_axes)
        ok = (np.isfinite(rho).all(axis=1) & np.isfinite(p_k).all(axis=1)
              & np.isfinite(quats).all(axis=(1, 2)))
        sub, rho, p_k, quats = sub[ok], rho[ok], p_k[ok], quats[ok]
        tf_ns = step_ns[sub]
        bulks.append(Bulk(channel_ids["/tf"], scene.transforms_template(),
                           lambda lo, hi: scene.transforms_columns(tf_ns[lo:hi], p_k[lo:hi], rho[lo:hi],
                                                                   quats[lo:hi]), sub))

    sparse: list[Sparse] = []
    if "/tf" in channel_ids:
        sparse.append(Sparse(channel_ids["/tf"], 0, scene.static_transforms(m.rotation, m.origin)))
    if "/scene/workspace" in channel_ids:
        sparse.append(Sparse(channel_ids["/scene/workspace"], 0, scene.workspace_scene(m.prescribed_box)))
    if "/scene/machine" in channel_ids:
        from ..geometry.machine_model import machine_parts  # the machine's meshes as GLB

        sparse.append(Sparse(channel_ids["/scene/machine"], 0,
                             scene.machine_scene(m.L, m.stroke, machine_parts(m))))
    if "/scene/toolpath" in channel_ids:
        pts = _scene_points(result)
        sparse.append(Sparse(channel_ids["/scene/toolpath"], 0, scene.toolpath_scene(
            np.asarray(jt.p_k)[pts], np.asarray(jt.kappa)[pts], m.limits.kappa_max)))
    if "/diagnostics" in channel_ids:
        for d in result.diagnostics:
            ns = max(int(round(_diagnostic_time(d, t, sample_line) * 1e9)), 0)
            sparse.append(Sparse(channel_ids["/diagnostics"], ns, scene.log_message(
                ns, scene.LEVELS.get(int(d.severity), 0), f"{d.code}: {d.message}",
                f"orthopost.{d.check}", d.file or result.source.path, d.line or 0)))

    write_messages(writer, bulks, step_ns, sparse)
    atts = _attachments(result, report_json)
    for name, media, data in atts:
        writer.add_attachment(name, media, data)
    for name, data in _metadata(result, rate_hz, transform_rate_hz, topics).items():
        writer.add_metadata(name, data)
    return channel_ids, atts, writer.finish()
