"""Benchmark: MCAP trace writing speed (messages/s), orthopost's bulk writer vs a naive one.

The naive peer is what the obvious code does: ``json.dumps`` of one dict per
message and ``mcap.writer.Writer.add_message`` per message (zstd chunks too),
measured in the same run on the same kept samples.  Prints medians of
``--repeat`` runs and the ratio.

    python bench/bench_trace.py [--samples 300000] [--repeat 3]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import tempfile
import time
from types import SimpleNamespace

import numpy as np


def raster_result(n_samples: int):
    """A raster of lines across the prescribed cube at 500 mm/s: ~1 sample per ms."""
    from orthopost.densify import densify
    from orthopost.gcode.toolpath import SegmentKind, Source, toolpath_from_records
    from orthopost.kinematics import evaluate
    from orthopost.machine import default_machine
    from orthopost.timing.constant_feed import constant_feed

    machine = default_machine()
    step = 0.5
    per_line = 320  # samples per 160 mm pass
    n_lines = max(1, n_samples // per_line)
    recs, y, z = [], -80.0, 0.0
    x0, x1 = -80.0, 80.0
    start = (x0, y, z)
    for k in range(n_lines):
        end = (x1 if k % 2 == 0 else x0, y, z)
        recs.append({"kind": int(SegmentKind.LINE), "start": start, "end": end, "feed": 30000.0,
                     "line": 2 * k + 1})
        y2 = -80.0 + (k + 1) * 160.0 / n_lines
        recs.append({"kind": int(SegmentKind.LINE), "start": end, "end": (end[0], y2, z),
                     "feed": 30000.0, "line": 2 * k + 2})
        start, y = (end[0], y2, z), y2
    text = "\n".join(f"G1 X{r['end'][0]:.3f} Y{r['end'][1]:.3f}" for r in recs)
    src = Source("raster.ngc", hashlib.sha256(text.encode()).hexdigest(), len(recs), text)
    tp = toolpath_from_records(recs, src)
    smp = densify(tp, step, 1e-3)
    jt = evaluate(smp, machine)
    plan = constant_feed(tp, smp, jt, machine)
    return SimpleNamespace(source=src, machine=machine, options=SimpleNamespace(max_step=step),
                           toolpath=tp, samples=smp, joints=jt, plan=plan, checks=(), diagnostics=())


def naive_write(path, result, rate_hz, tf_rate_hz, limit_steps):
    """One dict and one json.dumps per message, mcap Writer.add_message per message."""
    from mcap.writer import Writer

    from orthopost.outputs import _trace_scene as scene
    from orthopost.outputs.trace import (SAMPLE_TOPICS, TOPICS, _fields, _nanoseconds, _sample_columns,
                                         decimate, load_schema)

    idx = decimate(result.plan.t, rate_hz)[:limit_steps]
    with_tf = np.zeros(len(idx), dtype=bool)
    with_tf[decimate(result.plan.t[idx], tf_rate_hz)] = True
    cols = _sample_columns(result, idx)
    ns = _nanoseconds(result.plan.t)[idx]
    jt = result.joints
    rho, p_k = np.asarray(jt.rho)[idx], np.asarray(jt.p_k)[idx]
    quats = scene.leg_frames(p_k, rho, result.machine.revolute_axes)
    lists = {k: v.tolist() for k, v in cols.items()}
    n = 0
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        chans = {}
        for topic in (*SAMPLE_TOPICS, "/tf"):
            sid = w.register_schema(TOPICS[topic][0], "jsonschema", load_schema(TOPICS[topic][0]))
            chans[topic] = w.register_channel(topic, "json", sid)
        fields = {tp: [name for name, _, _ in _fields(TOPICS[tp][0])] for tp in SAMPLE_TOPICS}
        for k in range(len(idx)):
            t = int(ns[k])
            for tp in SAMPLE_TOPICS:
                msg = {name: lists[name][k] for name in fields[tp]
                       if not (isinstance(lists[name][k], float) and lists[name][k] != lists[name][k])}
                w.add_message(chans[tp], t, json.dumps(msg).encode(), t)
                n += 1
            if not with_tf[k]:
                continue
            stamp = {"sec": t // 1_000_000_000, "nsec": t % 1_000_000_000}
            tfs = [{"timestamp": stamp, "parent_frame_id": "K", "child_frame_id": "platform",
                    "translation": dict(zip("xyz", (p_k[k] / 1000).tolist())),
                    "rotation": {"x": 0, "y": 0, "z": 0, "w": 1}}]
            for i in range(3):
                tr = [0.0, 0.0, 0.0]
                tr[i] = float(rho[k, i]) / 1000
                tfs.append({"timestamp": stamp, "parent_frame_id": "K", "child_frame_id": f"carriage_{i + 1}",
                            "translation": dict(zip("xyz", tr)), "rotation": {"x": 0, "y": 0, "z": 0, "w": 1}})
            for i in range(3):
                tfs.append({"timestamp": stamp, "parent_frame_id": f"carriage_{i + 1}",
                            "child_frame_id": f"leg_{i + 1}", "translation": {"x": 0, "y": 0, "z": 0},
                            "rotation": dict(zip("xyzw", quats[k, i].tolist()))})
            w.add_message(chans["/tf"], t, json.dumps({"transforms": tfs}).encode(), t)
            n += 1
        w.finish()
    return n


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=300_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--naive-steps", type=int, default=20_000,
                    help="kept samples the naive writer formats (it is slow)")
    args = ap.parse_args()

    from orthopost.outputs.trace import write_trace

    t0 = time.perf_counter()
    result = raster_result(args.samples)
    print(f"synthetic result: {len(result.samples)} samples, cycle {result.plan.cycle_time:.1f} s "
          f"(built in {time.perf_counter() - t0:.1f} s)")
    tmp = tempfile.mkdtemp()
    ours, sizes, cpu = [], [], []
    summary = None
    for _ in range(args.repeat):
        p = os.path.join(tmp, "ours.mcap")
        t0, c0 = time.perf_counter(), time.process_time()
        summary = write_trace(p, result, rate_hz=1000.0)
        dt = time.perf_counter() - t0
        cpu.append(time.process_time() - c0)
        ours.append(summary.message_count / dt)
        sizes.append(summary.bytes)
    naive = []
    for _ in range(args.repeat):
        p = os.path.join(tmp, "naive.mcap")
        t0 = time.perf_counter()
        n = naive_write(p, result, 1000.0, 100.0, args.naive_steps)
        naive.append(n / (time.perf_counter() - t0))
    mo, mn = statistics.median(ours), statistics.median(naive)
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} "
          "(wall-clock figures; a loaded machine lowers them)")
    print(f"orthopost write_trace: {summary.message_count} messages "
          f"({summary.topic_counts['/path']} kept samples x 4 sample topics, "
          f"{summary.topic_counts['/tf']} /tf, scenes), {sizes[-1] / 1e6:.1f} MB")
    print(f"  median {mo:,.0f} messages/s  (runs: {', '.join(f'{x:,.0f}' for x in ours)})")
    print(f"  process CPU time (all threads): median {statistics.median(cpu):.2f} s = "
          f"{summary.message_count / statistics.median(cpu):,.0f} messages per CPU-second")
    print(f"naive json.dumps + mcap Writer.add_message (same topics and rates, first "
          f"{args.naive_steps} kept samples): median {mn:,.0f} messages/s "
          f"(runs: {', '.join(f'{x:,.0f}' for x in naive)})")
    print(f"ratio orthopost / naive: {mo / mn:.1f}x")


if __name__ == "__main__":
    main()
