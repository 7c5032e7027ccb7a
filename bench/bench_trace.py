"""Benchmark: MCAP trace writing speed, today's writer against the previous one in the same run.

Input (``--source``): ``hsm`` (default) -- a ``bench/gen_hsm.py`` program of ``--lines`` lines
run through the whole-file pipeline at ``--max-step`` (what ``bench/e2e.py`` posts: CAM values
with all their digits), or ``raster`` -- a synthetic raster at 500 mm/s (~1 sample per ms,
``--samples``; round numbers, so its JSON compresses better than real output).

Peers, on the same Result:

* **previous** -- the writer as it was at commit ``BASELINE`` (the numpy renderer, before
  the compiled kernels, zstd level 1; ``--baseline COMMIT`` for another), loaded from git
  (``bench/_baseline.py``); its chunks
  must hold the same records as today's (the script checks: only the compressed bytes
  differ, today's zstd parameters being tuned);
* **naive** -- what the obvious code does: ``json.dumps`` of one dict per message and
  ``mcap.writer.Writer.add_message`` per message (zstd chunks too), on the first
  ``--naive-steps`` kept samples.

Today's JSON writer is timed one-shot (``write_trace``) and streamed (``TraceWriter`` fed
``--chunks`` slices of the Result, which must give the same bytes), at the default trace
rate (100 Hz: every kept sample also has a ``/tf``) and at 1 kHz.  Runs are interleaved,
after one untimed run of each (numba's compiled kernels load once per process); figures
are medians of ``--repeat`` runs: messages per CPU-second (process CPU time, all threads:
the zstd workers included), CPU µs per message and per kept sample, bytes per message
(file, and the uncompressed Message records), messages/s wall, and the ratios.

Both message encodings are timed in the same run (``--encodings``, default ``json,protobuf``):
the JSON writer as above, and the protobuf writer one-shot and streamed (which must give the
same bytes too), with their ratio.  Because a trace has fixed costs (the machine's meshes,
the scenes, the attachments: ~0.2-0.4 CPU-s whatever the program's length), each encoding
is also timed on a short program (``--small-lines``, default 1 000) and the *marginal* cost
per kept sample is printed: (CPU(program) - CPU(short)) / (kept(program) - kept(short)),
the figure that scales to a 1 M-line post.  ``--proto-compression`` times the whole protobuf
writer with each chunk compression (zstd's FAST_PARAMETERS, lz4, none) in the same run, and
the per-byte figures of each (and of the file's write) on the run's own chunks.

Then, on today's chunks of the default rate: zstd's CPU per byte and ratio for the trace's
parameters against plain levels and faster settings, and the CRC-32 (ISA-L against zlib);
and what the product levers cost (``--levers``): today's writer at lower ``/tf`` and trace
rates against the defaults, in the same run (the defaults are product decisions: these
figures are for deciding, the script changes nothing).

    python bench/bench_trace.py [--source hsm --lines 50000 | --source raster --samples 1000000]
                                [--repeat 3] [--chunks 4] [--no-levers] [--encodings json,protobuf]
                                [--proto-compression] [--only-encodings] [--against COMMIT]

``--against COMMIT`` times only today's writer against the writer of ``COMMIT`` (``HEAD``
before a change, say), each encoding one-shot and streamed, interleaved in the same run,
with the marginal CPU per kept sample and whether both give the same file.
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

#: the trace writer before its compiled kernels (numpy renderer, 4 MiB chunks, zstd 1)
BASELINE = "5125a1f"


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


def slices(result, chunks: int) -> list:
    """``chunks`` slices of the Result, what a streamed run hands the writer (made once,
    outside the timings)."""
    from orthopost.stream import slice_result

    m = len(result.toolpath)
    edges = np.unique(np.linspace(0, m, chunks + 1).round().astype(int))
    return [slice_result(result, int(a), int(b)) for a, b in zip(edges[:-1], edges[1:])]


def streamed_write(path, parts, summary, rate_hz: float, encoding: str = "json"):
    """TraceWriter over the slices ``parts`` of a Result, closed with its ``summary``."""
    from orthopost.outputs.trace import TraceWriter

    w = TraceWriter(path, rate_hz=rate_hz, encoding=encoding)
    for part in parts:
        w.add(part)
    return w.close(summary)


def _digests(path):
    """(SHA-256 of the file, SHA-256 of its chunks' uncompressed records in file order)."""
    import zstandard
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as f:
        whole = hashlib.sha256(f.read()).hexdigest()
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for r in StreamReader(f, emit_chunks=True).records:
            if isinstance(r, Chunk):
                h.update(_chunk_data(r))
                h.update(b"|chunk|")
    return whole, h.hexdigest()


def hsm_result(lines: int, max_step: float):
    """A gen_hsm program of ``lines`` lines (written to a temporary file) through the whole-file
    pipeline."""
    import gen_hsm

    from orthopost.pipeline import Options, run

    path = os.path.join(tempfile.mkdtemp(), f"hsm-{lines}.ngc")
    gen_hsm.write(path, lines)
    return run(path, options=Options(max_step=max_step))


def _chunk_data(r) -> bytes:
    """A Chunk record's uncompressed records, whatever its compression."""
    import zstandard

    if r.compression == "zstd":
        return zstandard.ZstdDecompressor().decompress(r.data, max_output_size=r.uncompressed_size)
    if r.compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(r.data)
    return bytes(r.data)


def _records_bytes(path) -> int:
    """Uncompressed bytes of the file's chunks (its Message records)."""
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as f:
        return sum(r.uncompressed_size for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk))


def _chunks(path, limit: int = 8) -> list[bytes]:
    """Up to ``limit`` full-size chunks of the body, uncompressed."""
    import zstandard
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    from orthopost.outputs._trace_layout import CHUNK_BYTES

    out = []
    with open(path, "rb") as f:
        for r in StreamReader(f, emit_chunks=True).records:
            if isinstance(r, Chunk) and r.uncompressed_size > CHUNK_BYTES * 3 // 4 and len(out) < limit:
                out.append(_chunk_data(r))
    return out


def compression_figures(path, repeat: int) -> None:
    """zstd settings and CRC-32 on the body chunks of ``path`` (thread CPU, best of ``repeat``)."""
    import zlib

    import zstandard

    from orthopost.outputs import _trace_mcap as M

    chunks = _chunks(path)
    if not chunks:
        print("\n(no full-size chunks to measure compression on)")
        return
    total = sum(map(len, chunks))

    def best(fn):
        times = []
        for _ in range(max(repeat, 3)):
            c0 = time.thread_time()
            out = fn()
            times.append(time.thread_time() - c0)
        return min(times), out

    def fast(**kw):
        return zstandard.ZstdCompressionParameters(strategy=zstandard.STRATEGY_FAST, **{**M.FAST_PARAMETERS, **kw})

    settings = {
        "trace's FAST_PARAMETERS (default)": fast(),
        "zstd level 1": zstandard.ZstdCompressionParameters.from_level(1),
        "zstd level 3": zstandard.ZstdCompressionParameters.from_level(3),
        "zstd level -1": zstandard.ZstdCompressionParameters.from_level(-1),
        "zstd level -3": zstandard.ZstdCompressionParameters.from_level(-3),
        "FAST, hash_log 9": fast(hash_log=9),
        "FAST, hash_log 12": fast(hash_log=12),
        "FAST, min_match 6": fast(min_match=6),
        "FAST, acceleration 2 (target_length)": fast(target_length=2),
    }
    print(f"\nzstd on {len(chunks)} body chunks of the default rate ({total / 1e6:.1f} MB; thread CPU, "
          f"best of {max(repeat, 3)}):")
    print(f"{'setting':40s} {'ns/byte':>8s} {'ratio':>7s} {'vs default CPU':>15s}")
    ref = None
    for name, prm in settings.items():
        cc = zstandard.ZstdCompressor(compression_params=prm)
        dt, z = best(lambda: sum(len(cc.compress(c)) for c in chunks))
        ref = ref or dt
        print(f"{name:40s} {dt / total * 1e9:8.3f} {total / z:7.2f} {dt / ref:14.2f}x")
    from orthopost.outputs._trace_mcap import crc32

    dt_isal, _ = best(lambda: [crc32(c) for c in chunks])
    dt_zlib, _ = best(lambda: [zlib.crc32(c) for c in chunks])
    print(f"CRC-32 of the chunks: {dt_isal / total * 1e9:.3f} ns/byte ({crc32.__module__}) against zlib's "
          f"{dt_zlib / total * 1e9:.3f}")


def encodings(result, parts, summary, small, tmp, repeat: int, names) -> dict:
    """Both encodings one-shot and streamed at the default rates, interleaved, with the
    marginal cost per kept sample over the short program ``small``; returns the files."""
    from orthopost.outputs.trace import DEFAULT_RATE_HZ, _whole_summary, write_trace

    cases = {}
    for enc in names:
        cases[f"{enc} write_trace"] = (enc, lambda p, e=enc: write_trace(p, result, encoding=e))
        cases[f"{enc} TraceWriter ({len(parts)} chunks)"] = (
            enc, lambda p, e=enc: streamed_write(p, parts, summary, DEFAULT_RATE_HZ, e))
        cases[f"{enc} short program"] = (enc, lambda p, e=enc: write_trace(p, small, encoding=e))
    cpu = {k: [] for k in cases}
    info, files = {}, {}
    for rep in range(repeat + 1):
        for name, (enc, fn) in cases.items():
            p = os.path.join(tmp, f"enc-{len(files)}.mcap")
            c0 = _cpu()
            s = fn(p)
            if rep:
                cpu[name].append(_cpu() - c0)
            if rep == repeat:
                info[name] = (s, *_digests(p))
            files[name] = p
    print(f"\n--- encodings at the default rates (trace {DEFAULT_RATE_HZ:g} Hz, /tf 25 Hz), medians of {repeat}, "
          f"load {os.getloadavg()[0]:.1f}:")
    print(f"{'writer':34s} {'CPU s':>7s} {'us/msg':>7s} {'us/kept':>8s} {'marginal us/kept':>17s} {'B/kept':>7s} "
          f"{'MB':>7s}")
    out = {}
    for enc in names:
        small_s = info[f"{enc} short program"][0]
        small_c = statistics.median(cpu[f"{enc} short program"])
        for name in (f"{enc} write_trace", f"{enc} TraceWriter ({len(parts)} chunks)", f"{enc} short program"):
            s, c = info[name][0], statistics.median(cpu[name])
            kept = s.topic_counts["/path"]
            marg = ((c - small_c) / (kept - small_s.topic_counts["/path"]) * 1e6
                    if kept != small_s.topic_counts["/path"] else float("nan"))
            print(f"{name:34s} {c:7.2f} {c / s.message_count * 1e6:7.3f} {c / kept * 1e6:8.2f} {marg:17.2f} "
                  f"{s.bytes / kept:7.0f} {s.bytes / 1e6:7.1f}")
            out[name] = (c, marg)
        one, streamed = f"{enc} write_trace", f"{enc} TraceWriter ({len(parts)} chunks)"
        print(f"{enc}: streamed file identical to one-shot: {info[one][1] == info[streamed][1]}")
    if "json" in names and "protobuf" in names:
        cj, mj = out["json write_trace"]
        cp, mp = out["protobuf write_trace"]
        print(f"protobuf / json: CPU {cp / cj:.2f}x ({cj / cp:.2f}x less), marginal per kept sample "
              f"{mp / mj:.2f}x ({mj / mp:.2f}x less)")
    return files


def proto_compression(result, small, tmp, repeat: int) -> None:
    """The protobuf writer with each chunk compression, whole-writer CPU (same run,
    interleaved), and per-byte figures on the run's own chunks."""
    import zstandard

    from orthopost.outputs import _trace_mcap as M
    from orthopost.outputs import trace as T

    choices = {"zstd PROTO_PARAMETERS (default)": ("zstd", None, M.PROTO_PARAMETERS),
               "zstd FAST_PARAMETERS (JSON's)": ("zstd", None, M.FAST_PARAMETERS),
               "zstd level 1": ("zstd", 1, None), "zstd level -5": ("zstd", -5, None),
               "lz4": ("lz4", None, None), "none": ("", None, None)}
    saved = T.CHUNK_COMPRESSION["protobuf"], M.PROTO_PARAMETERS
    cpu = {k: [] for k in choices}
    small_cpu = {k: [] for k in choices}
    info = {}
    try:
        for rep in range(repeat + 1):
            for name, (comp, level, params) in choices.items():
                T.CHUNK_COMPRESSION["protobuf"] = comp
                M.PROTO_PARAMETERS = params or saved[1]
                p = os.path.join(tmp, "comp.mcap")
                c0 = _cpu()
                s = T.write_trace(p, result, encoding="protobuf", zstd_level=level)
                c1 = _cpu()
                s0 = T.write_trace(p + ".small", small, encoding="protobuf", zstd_level=level)
                if rep:
                    cpu[name].append(c1 - c0)
                    small_cpu[name].append(_cpu() - c1)
                info[name] = (s, s0)
                if comp == "":
                    os.replace(p, os.path.join(tmp, "raw.mcap"))
    finally:
        T.CHUNK_COMPRESSION["protobuf"], M.PROTO_PARAMETERS = saved
    print(f"\nprotobuf chunk compression, whole writer (medians of {repeat}, load {os.getloadavg()[0]:.1f}):")
    print(f"{'compression':26s} {'CPU s':>7s} {'us/kept':>8s} {'marginal us/kept':>17s} {'MB':>7s} {'B/kept':>7s}")
    for name in choices:
        s, s0 = info[name]
        c, c0 = statistics.median(cpu[name]), statistics.median(small_cpu[name])
        kept, kept0 = s.topic_counts["/path"], s0.topic_counts["/path"]
        print(f"{name:26s} {c:7.2f} {c / kept * 1e6:8.2f} {(c - c0) / (kept - kept0) * 1e6:17.2f} "
              f"{s.bytes / 1e6:7.1f} {s.bytes / kept:7.0f}")
    chunks = _chunks(os.path.join(tmp, "raw.mcap"))
    if not chunks:
        return
    total = sum(map(len, chunks))

    def best(fn):
        times = []
        for _ in range(max(repeat, 3)):
            c0 = time.thread_time()
            out = fn()
            times.append(time.thread_time() - c0)
        return min(times), out

    import lz4.frame

    fast = zstandard.ZstdCompressionParameters(strategy=zstandard.STRATEGY_FAST, **M.FAST_PARAMETERS)
    proto = zstandard.ZstdCompressionParameters(strategy=zstandard.STRATEGY_FAST, **M.PROTO_PARAMETERS)
    cc = {"zstd PROTO_PARAMETERS": zstandard.ZstdCompressor(compression_params=proto),
          "zstd FAST_PARAMETERS": zstandard.ZstdCompressor(compression_params=fast),
          "zstd level 1": zstandard.ZstdCompressor(level=1), "zstd level -5": zstandard.ZstdCompressor(level=-5)}
    print(f"on {len(chunks)} protobuf body chunks ({total / 1e6:.1f} MB; thread CPU, best of {max(repeat, 3)}):")
    for name, c in cc.items():
        dt, z = best(lambda: sum(len(c.compress(x)) for x in chunks))
        print(f"  {name:24s} {dt / total * 1e9:6.3f} ns/byte, ratio {total / z:5.2f}")
    dt, z = best(lambda: sum(len(lz4.frame.compress(x, compression_level=0, store_size=False)) for x in chunks))
    print(f"  {'lz4 (frame, level 0)':24s} {dt / total * 1e9:6.3f} ns/byte, ratio {total / z:5.2f}")
    p = os.path.join(tmp, "write.bin")
    times = []
    for _ in range(3):
        c0 = _cpu()
        with open(p, "wb") as f:
            for x in chunks:
                f.write(x)
            f.flush()
            os.fsync(f.fileno())
        times.append(_cpu() - c0)
        os.unlink(p)
    print(f"  writing them to a file (write + fsync, process CPU): {min(times) / total * 1e9:.3f} ns/byte")


def against(result, parts, summary, small, tmp, repeat: int, commit: str, names) -> None:
    """Today's writer against the writer of ``commit`` (``bench/_baseline.py``), each encoding
    one-shot and streamed, interleaved in the same run: CPU (process, all threads), the
    marginal CPU per kept sample over the short program, and whether the files are the same."""
    import _baseline

    from orthopost.outputs.trace import DEFAULT_RATE_HZ, write_trace

    base = _baseline.load(commit)
    writers = {}
    for enc in names:
        for who, mod_write, mod_writer in (("today", write_trace, None), (commit, base.write_trace, base.TraceWriter)):
            writers[(enc, who, "write_trace")] = (lambda p, e=enc, w=mod_write: w(p, result, encoding=e))
            writers[(enc, who, "short")] = (lambda p, e=enc, w=mod_write: w(p, small, encoding=e))

            def stream(p, e=enc, cls=mod_writer):
                if cls is None:
                    return streamed_write(p, parts, summary, DEFAULT_RATE_HZ, e)
                w = cls(p, rate_hz=DEFAULT_RATE_HZ, encoding=e)
                for part in parts:
                    w.add(part)
                return w.close(summary)
            writers[(enc, who, f"TraceWriter ({len(parts)} chunks)")] = stream
    cpu = {k: [] for k in writers}
    info = {}
    for rep in range(repeat + 1):
        for key, fn in writers.items():
            p = os.path.join(tmp, "against.mcap")
            c0 = _cpu()
            s = fn(p)
            if rep:
                cpu[key].append(_cpu() - c0)
            info[key] = (s, _digests(p)[0])
            os.unlink(p)
    print(f"\n--- today's writer against {commit}'s, same run, interleaved, medians of {repeat}, "
          f"load {os.getloadavg()[0]:.1f}:")
    print(f"{'encoding':9s} {'writer':24s} {'today CPU s':>11s} {commit[:10]:>11s} {'ratio':>6s} "
          f"{'today us/kept':>13s} {'marginal today':>14s} {'marginal base':>13s} {'same file':>9s}")
    for enc in names:
        for what in ("write_trace", f"TraceWriter ({len(parts)} chunks)"):
            c_new, c_old = (statistics.median(cpu[(enc, who, what)]) for who in ("today", commit))
            s_new = info[(enc, "today", what)][0]
            kept = s_new.topic_counts.get("/path", 0) or 1
            small_kept = info[(enc, "today", "short")][0].topic_counts.get("/path", 0)
            m_new, m_old = ((statistics.median(cpu[(enc, who, what)]) - statistics.median(cpu[(enc, who, "short")]))
                            / max(kept - small_kept, 1) * 1e6 for who in ("today", commit))
            same = info[(enc, "today", what)][1] == info[(enc, commit, what)][1]
            print(f"{enc:9s} {what:24s} {c_new:11.3f} {c_old:11.3f} {c_new / c_old:6.2f} {c_new / kept * 1e6:13.2f} "
                  f"{m_new:14.2f} {m_old:13.2f} {str(same):>9s}")


def levers(result, parts, summary, tmp, repeat: int) -> None:
    """Today's writer at lower /tf and trace rates against the defaults (same run, interleaved)."""
    from orthopost.outputs.trace import DEFAULT_RATE_HZ, DEFAULT_TRANSFORM_RATE_HZ, write_trace

    cases = [(DEFAULT_RATE_HZ, DEFAULT_TRANSFORM_RATE_HZ), (DEFAULT_RATE_HZ, 50.0), (DEFAULT_RATE_HZ, 25.0),
             (DEFAULT_RATE_HZ, 10.0), (50.0, 50.0), (25.0, 25.0), (10.0, 10.0)]
    cpu = {c: [] for c in cases}
    info = {}
    for rep in range(repeat + 1):
        for rate, tf in cases:
            p = os.path.join(tmp, "lever.mcap")
            c0 = _cpu()
            s = write_trace(p, result, rate_hz=rate, transform_rate_hz=tf)
            if rep:
                cpu[(rate, tf)].append(_cpu() - c0)
            info[(rate, tf)] = s
            os.unlink(p)
    ref = statistics.median(cpu[cases[0]])
    print(f"\nproduct levers (today's writer in the default encoding, medians of {repeat}; the defaults are "
          f"{DEFAULT_RATE_HZ:g} Hz / tf {DEFAULT_TRANSFORM_RATE_HZ:g} Hz and stay so):")
    print(f"{'trace Hz':>8s} {'tf Hz':>6s} {'kept':>8s} {'messages':>9s} {'CPU s':>7s} {'us/msg':>7s} "
          f"{'us/kept':>8s} {'MB':>7s} {'CPU vs default':>15s}")
    for c in cases:
        s, dc = info[c], statistics.median(cpu[c])
        kept = s.topic_counts["/path"]
        print(f"{c[0]:8g} {c[1]:6g} {kept:8d} {s.message_count:9d} {dc:7.2f} {dc / s.message_count * 1e6:7.3f} "
              f"{dc / kept * 1e6:8.2f} {s.bytes / 1e6:7.1f} {dc / ref:14.2f}x")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--source", choices=("hsm", "raster"), default="hsm")
    ap.add_argument("--lines", type=int, default=50_000, help="HSM program lines (--source hsm)")
    ap.add_argument("--max-step", type=float, default=0.1, help="mm, densification of the HSM program")
    ap.add_argument("--samples", type=int, default=1_000_000, help="raster samples (--source raster)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--chunks", type=int, default=4, help="slices the streamed writer gets")
    ap.add_argument("--naive-steps", type=int, default=20_000,
                    help="kept samples the naive writer formats (it is slow)")
    ap.add_argument("--no-levers", action="store_true", help="skip the rate figures")
    ap.add_argument("--baseline", default=BASELINE, help="commit of the previous writer (default %(default)s)")
    ap.add_argument("--encodings", default="json,protobuf", help="encodings compared (comma-separated)")
    ap.add_argument("--small-lines", type=int, default=1000, help="the short program of the marginal cost")
    ap.add_argument("--proto-compression", action="store_true",
                    help="time the protobuf writer with each chunk compression")
    ap.add_argument("--only-encodings", action="store_true",
                    help="only the encodings' figures (and --proto-compression), not the JSON history")
    ap.add_argument("--against", metavar="COMMIT",
                    help="only today's writer against COMMIT's (e.g. HEAD), each encoding one-shot and streamed")
    args = ap.parse_args()

    import _baseline
    from orthopost.outputs.trace import DEFAULT_RATE_HZ, write_trace

    base = _baseline.load(args.baseline)
    t0 = time.perf_counter()
    result = hsm_result(args.lines, args.max_step) if args.source == "hsm" else raster_result(args.samples)
    what = f"HSM program, {args.lines} lines" if args.source == "hsm" else "synthetic raster"
    print(f"{what}: {len(result.samples)} samples, cycle {result.plan.cycle_time:.1f} s "
          f"(built in {time.perf_counter() - t0:.1f} s)")
    from orthopost.outputs.trace import _whole_summary

    parts, summary = slices(result, args.chunks), _whole_summary(result)
    tmp = tempfile.mkdtemp()
    small = hsm_result(args.small_lines, args.max_step) if args.source == "hsm" else raster_result(20_000)
    names = [e.strip() for e in args.encodings.split(",") if e.strip()]
    if args.against:
        against(result, parts, summary, small, tmp, args.repeat, args.against, names)
        return
    encodings(result, parts, summary, small, tmp, args.repeat, names)
    if args.proto_compression:
        proto_compression(result, small, tmp, args.repeat)
    if args.only_encodings:
        return
    kept_file = os.path.join(tmp, "default.mcap")
    for rate in (DEFAULT_RATE_HZ, 1000.0):
        writers = {
            "write_trace (today, one shot)": lambda p, r=rate: write_trace(p, result, rate_hz=r, encoding="json"),
            f"TraceWriter (today, {args.chunks} chunks)": lambda p, r=rate: streamed_write(p, parts, summary, r),
            f"previous {args.baseline}": lambda p, r=rate: base.write_trace(p, result, rate_hz=r),
        }
        wall = {k: [] for k in writers}
        cpu = {k: [] for k in writers}
        info = {}
        for rep in range(args.repeat + 1):
            for name, fn in writers.items():
                p = os.path.join(tmp, f"{len(info)}.mcap")
                t0, c0 = time.perf_counter(), _cpu()
                s = fn(p)
                dt, dc = time.perf_counter() - t0, _cpu() - c0
                if rep:  # the first round loads the compiled kernels: untimed
                    wall[name].append(s.message_count / dt)
                    cpu[name].append(s.message_count / dc)
                info[name] = (s, *_digests(p), _records_bytes(p))
                if rate == DEFAULT_RATE_HZ and name == next(iter(writers)):
                    os.replace(p, kept_file)
                else:
                    os.unlink(p)
        one, streamed, prev = list(writers)
        s = info[one][0]
        kept = s.topic_counts["/path"]
        print(f"\n--- trace rate {rate:g} Hz: {s.message_count} messages ({kept} kept "
              f"samples x 4 sample topics, {s.topic_counts['/tf']} /tf, scenes)")
        print(f"streamed file identical to one-shot: {info[one][1] == info[streamed][1]}; "
              f"the same messages in the same chunks as the previous writer's (uncompressed chunk "
              f"records): {info[one][2] == info[prev][2]}; the same file bytes: {info[one][1] == info[prev][1]}"
              + ("" if info[one][1] == info[prev][1] else " (its zstd settings against today's)"))
        print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} "
              "(wall-clock figures suffer most from load; CPU figures less)")
        print(f"{'writer':34s} {'msgs/CPU-s':>11s} {'CPU us/msg':>10s} {'us/kept':>8s} {'B/msg file':>10s} "
              f"{'B/msg raw':>9s} {'msgs/s wall':>11s} {'MB':>6s} {'chunks':>6s}")
        for name in writers:
            st = info[name][0]
            c = statistics.median(cpu[name])
            print(f"{name:34s} {c:11,.0f} {1e6 / c:10.3f} {1e6 / c * st.message_count / kept:8.2f} "
                  f"{st.bytes / st.message_count:10.1f} {info[name][3] / st.message_count:9.1f} "
                  f"{statistics.median(wall[name]):11,.0f} {st.bytes / 1e6:6.1f} {st.chunk_count:6d}")
        for name in (one, streamed):
            print(f"ratio {name} / previous: CPU {statistics.median(cpu[name]) / statistics.median(cpu[prev]):.2f}x, "
                  f"wall {statistics.median(wall[name]) / statistics.median(wall[prev]):.2f}x")
    compression_figures(kept_file, args.repeat)
    if not args.no_levers:
        levers(result, parts, summary, tmp, args.repeat)
    naive = []
    for _ in range(args.repeat):
        p = os.path.join(tmp, "naive.mcap")
        t0, c0 = time.perf_counter(), _cpu()
        n = naive_write(p, result, 1000.0, 100.0, args.naive_steps)
        naive.append(n / (_cpu() - c0))
    print(f"\nnaive json.dumps + Writer.add_message (1 kHz, first {args.naive_steps} kept samples): "
          f"{statistics.median(naive):,.0f} msgs/CPU-s; today at 1 kHz is "
          f"{statistics.median(cpu[one]) / statistics.median(naive):.0f}x that")


if __name__ == "__main__":
    main()
