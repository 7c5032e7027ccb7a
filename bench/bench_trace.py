"""Benchmark: MCAP trace writing speed (messages/s), today's writer vs peers in the same run.

Peers, on the same Result:

* **baseline** -- the writer as it was at commit ``BASELINE`` (before streaming and
  the fused step template), loaded from git (``bench/_baseline.py``), at its default
  zstd level 3 and at level 1;
* **naive** -- what the obvious code does: ``json.dumps`` of one dict per message and
  ``mcap.writer.Writer.add_message`` per message (zstd chunks too), on the first
  ``--naive-steps`` kept samples.

Today's writer is timed one-shot (``write_trace``) and streamed (``TraceWriter``
fed ``--chunks`` slices of the Result, which must give the same bytes).  Runs are
interleaved; figures are medians of ``--repeat`` runs: wall-clock messages/s and
messages per CPU-second (process CPU time, all threads), and the ratios.

    python bench/bench_trace.py [--samples 300000] [--repeat 3] [--chunks 4]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import statistics
import tempfile
import time

import numpy as np

#: the trace writer before issue #6's streaming and speed work
BASELINE = "8bdf4b0"


def _cpu() -> float:
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime


def raster_result(n_samples: int):
    """A raster of lines across the prescribed cube at 500 mm/s: ~1 sample per ms."""
    from orthopost.densify import densify
    from orthopost.gcode.toolpath import SegmentKind, Source, toolpath_from_records
    from orthopost.kinematics import evaluate
    from orthopost.machine import default_machine
    from orthopost.pipeline import Options, Result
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
    return Result(source=src, machine=machine, options=Options(max_step=step), toolpath=tp,
                  samples=smp, joints=jt, plan=plan, checks=(), diagnostics=())


def naive_write(path, result, rate_hz, tf_rate_hz, limit_steps):
    """One dict and one json.dumps per message, mcap Writer.add_message per message."""
    from mcap.writer import Writer

    from orthopost.outputs import _trace_scene as scene
    from orthopost.outputs.trace import SAMPLE_TOPICS, TOPICS, _fields, _sample_columns, decimate, load_schema

    idx = decimate(result.plan.t, rate_hz)[:limit_steps]
    with_tf = np.zeros(len(idx), dtype=bool)
    with_tf[decimate(result.plan.t[idx], tf_rate_hz)] = True
    cols = _sample_columns(result, idx)
    ns = np.rint(result.plan.t * 1e9).astype(np.int64)[idx]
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


def streamed_write(path, result, chunks: int):
    """TraceWriter over ``chunks`` slices of the Result (what a streamed run hands it)."""
    from orthopost.outputs.trace import TraceWriter
    from orthopost.stream import slice_result, summary_of

    m = len(result.toolpath)
    edges = np.unique(np.linspace(0, m, chunks + 1).round().astype(int))
    w = TraceWriter(path, rate_hz=1000.0)
    for a, b in zip(edges[:-1], edges[1:]):
        w.add(slice_result(result, int(a), int(b)))
    return w.close(summary_of(result))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=300_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--chunks", type=int, default=4, help="slices the streamed writer gets")
    ap.add_argument("--naive-steps", type=int, default=20_000,
                    help="kept samples the naive writer formats (it is slow)")
    args = ap.parse_args()

    import _baseline
    from orthopost.outputs.trace import write_trace

    base = _baseline.load(BASELINE)
    t0 = time.perf_counter()
    result = raster_result(args.samples)
    print(f"synthetic result: {len(result.samples)} samples, cycle {result.plan.cycle_time:.1f} s "
          f"(built in {time.perf_counter() - t0:.1f} s)")
    tmp = tempfile.mkdtemp()
    writers = {
        "write_trace (today, one shot)": lambda p: write_trace(p, result, rate_hz=1000.0),
        f"TraceWriter (today, {args.chunks} chunks)": lambda p: streamed_write(p, result, args.chunks),
        f"baseline {BASELINE} (zstd 3, its default)": lambda p: base.write_trace(p, result, rate_hz=1000.0),
        f"baseline {BASELINE} at zstd 1": lambda p: base.write_trace(p, result, rate_hz=1000.0, zstd_level=1),
    }
    wall = {k: [] for k in writers}
    cpu = {k: [] for k in writers}
    info = {}
    for _ in range(args.repeat):
        for name, fn in writers.items():
            p = os.path.join(tmp, f"{len(info)}.mcap")
            t0, c0 = time.perf_counter(), _cpu()
            s = fn(p)
            wall[name].append(s.message_count / (time.perf_counter() - t0))
            cpu[name].append(s.message_count / (_cpu() - c0))
            info[name] = (s, open(p, "rb").read())
            os.unlink(p)
    one, streamed = list(writers)[:2]
    same = info[one][1] == info[streamed][1]
    naive = []
    for _ in range(args.repeat):
        p = os.path.join(tmp, "naive.mcap")
        t0 = time.perf_counter()
        n = naive_write(p, result, 1000.0, 100.0, args.naive_steps)
        naive.append(n / (time.perf_counter() - t0))
    s = info[one][0]
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} "
          "(wall-clock figures suffer most from load; CPU figures less)")
    print(f"trace: {s.message_count} messages ({s.topic_counts['/path']} kept samples x 4 sample topics, "
          f"{s.topic_counts['/tf']} /tf, scenes); streamed file identical to one-shot: {same}")
    print(f"{'writer':44s} {'msgs/s (wall)':>14s} {'msgs/CPU-s':>12s} {'MB':>6s} {'chunks':>6s}")
    for name in writers:
        st = info[name][0]
        print(f"{name:44s} {statistics.median(wall[name]):14,.0f} {statistics.median(cpu[name]):12,.0f} "
              f"{st.bytes / 1e6:6.1f} {st.chunk_count:6d}")
    print(f"{'naive json.dumps + Writer.add_message':44s} {statistics.median(naive):14,.0f}")
    b3, b1 = list(writers)[2:]
    for name in (one, streamed):
        print(f"ratio {name} / baseline (zstd 3): wall {statistics.median(wall[name]) / statistics.median(wall[b3]):.2f}x, "
              f"CPU {statistics.median(cpu[name]) / statistics.median(cpu[b3]):.2f}x; / baseline at zstd 1: "
              f"CPU {statistics.median(cpu[name]) / statistics.median(cpu[b1]):.2f}x")
    print(f"ratio today / naive (wall): {statistics.median(wall[one]) / statistics.median(naive):.1f}x")


if __name__ == "__main__":
    main()
