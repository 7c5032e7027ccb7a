"""Benchmark: the joint-space program writer, against the writer of an earlier commit.

Figures on one HSM-style program from ``bench/gen_hsm.py`` run through the
pipeline (CPU time of all threads, ``time.process_time``; medians of ``--repeat``
runs, the two writers alternating so that both see the same machine load), per
sample and per kept point (the program's points):

* **writer**: :func:`write_joint_program` (selection, text, read back, replay,
  write) of this tree against ``--baseline`` (a git revision: its five modules of
  the writer -- program, _selection, replay, _program_kernels, _program_text --
  loaded from ``git show`` into scratch modules beside the package, so their
  kernels are the baseline's too; default ceddf8f, the writer before this round of
  speed-ups; d6f5d88 is the numpy writer before the compiled kernels), CPU and wall,
  the ratio, and whether both wrote the same bytes;
* **stages** of both: point selection, text, reading the text back, replay (each
  through its public function: the selection and the replay each make the path
  geometry here, which the writer makes once per chunk);
* **streamed**: :class:`JointProgramWriter` fed chunks of ``--chunk-segments``
  segments (``orthopost.stream.slice_result``), both trees, and whether its bytes
  equal the one-shot writer's (the run's ``Summary`` made once, outside the timing,
  as ``orthopost post``'s stream hands it over);
* **in the post** (``--post FILE``, e.g. /tmp/pf/h100k.ngc): the writer inside a real
  streamed ``post`` (``orthopost.api.post(stream=True)``, fresh processes): posts
  with the program only and with no output at all, both trees alternating; the
  difference of the medians is the program's CPU in the post (all threads, user +
  system), and the figures of the post's threads that make the program (the
  program-only post's writer runs on the main thread; the kernels' two threads and
  the replay thread) and its page faults, beside the standalone streamed figure.

    python bench/bench_program.py [--lines 50000] [--max-step 0.1] [--repeat 3]
                                  [--baseline ceddf8f] [--chunk-segments 20000]
                                  [--post FILE [--post-repeat 3]]

The compiled kernels of both are compiled (or loaded from numba's cache; the
baseline's are cached beside their scratch files) before anything is timed.
"""

from __future__ import annotations

import argparse
import importlib.util
import itertools
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
ROOT = os.path.dirname(os.path.dirname(os.path.realpath(__file__)))

#: the writer before this round of speed-ups (d6f5d88: the numpy writer, before the kernels)
BASELINE = "ceddf8f"
#: the writer's modules, in the order they import each other
MODULES = ("_program_kernels", "_program_text", "replay", "_selection", "program")


def cpu_wall(fn):
    t, w = time.process_time(), time.perf_counter()
    out = fn()
    return time.process_time() - t, time.perf_counter() - w, out


def load_baseline(rev: str):
    """The writer's modules of revision ``rev`` as ``orthopost.outputs._bench_base_*``,
    their relative imports of each other rewired; the sources are written to a
    scratch folder (numba caches the compiled kernels beside them)."""
    import orthopost.outputs as pkg

    folder = os.path.join(tempfile.gettempdir(), f"orthopost-bench-{rev}")
    os.makedirs(folder, exist_ok=True)
    pattern = re.compile(r"(from \.)(" + "|".join(MODULES) + r")( import)|"
                         r"(from \. import )(" + "|".join(MODULES) + r")\b")
    mods = {}
    for short in MODULES:
        try:
            src = subprocess.run(["git", "-C", ROOT, "show", f"{rev}:orthopost/outputs/{short}.py"],
                                 check=True, capture_output=True, text=True).stdout
        except (OSError, subprocess.CalledProcessError) as exc:
            print(f"baseline {rev} not available ({exc}); only this tree is measured")
            return None
        src = pattern.sub(lambda m: (m[1] + "_bench_base_" + m[2] + m[3]) if m[1]
                          else (m[4] + "_bench_base_" + m[5]), src)
        path = os.path.join(folder, f"_bench_base_{short}.py")
        old = None
        if os.path.exists(path):
            with open(path) as f:
                old = f.read()
        if old != src:  # (an unchanged file keeps its mtime: numba's cache stays valid)
            with open(path, "w") as f:
                f.write(src)
        full = f"orthopost.outputs._bench_base_{short}"
        spec = importlib.util.spec_from_file_location(full, path)
        mod = importlib.util.module_from_spec(spec)
        mod.__package__ = "orthopost.outputs"
        sys.modules[full] = mod
        spec.loader.exec_module(mod)
        setattr(pkg, f"_bench_base_{short}", mod)
        mods[short] = mod
    return mods


def stages(program_mod, replay_mod, res):
    """CPU seconds of the four stages of one write (selection, text, read back, replay)."""
    m = res.machine
    t_sel, _, sel = cpu_wall(lambda: program_mod.select_points(res))
    t_txt, _, prog = cpu_wall(lambda: program_mod.build_joint_program(res, selection=sel))
    t_parse, _, (mv, _) = cpu_wall(lambda: replay_mod.parse_joint_program(
        prog.text, m.post.axis_letters, m.joints.encoder_offset))
    t_rep, _, rep = cpu_wall(lambda: replay_mod.replay(mv, res))
    return {"select": t_sel, "text": t_txt, "read back": t_parse, "replay": t_rep}, rep


def med(values):
    return statistics.median(values)


#: one post in a fresh process: ``--post``'s child (argv: file, output or "", baseline rev
#: or "", max step); prints its CPU, page faults and per-thread figures as one JSON line
POST_CHILD = r"""
import json, os, resource, sys, threading, time
src, out, rev, step = sys.argv[1], sys.argv[2] or None, sys.argv[3], float(sys.argv[4])
sys.path.insert(0, os.path.join(sys.argv[5], "bench"))
if rev:
    import bench_program
    mods = bench_program.load_baseline(rev)
    sys.modules["orthopost.outputs.program"] = mods["program"]
from orthopost import api
from orthopost.pipeline import Options
r0 = resource.getrusage(resource.RUSAGE_SELF)
rep = api.post(src, out, force=True, stream=True, options=Options(max_step=step))
r1 = resource.getrusage(resource.RUSAGE_SELF)
n = int(getattr(rep.summary, "n_samples", 0) or 0)
tick = os.sysconf("SC_CLK_TCK")
names = {t.native_id: t.name for t in threading.enumerate()}
threads = {}
for tid in os.listdir("/proc/self/task"):
    f = open(f"/proc/self/task/{tid}/stat").read().rsplit(")", 1)[1].split()
    name = names.get(int(tid), "other").rstrip("0123456789").rstrip("_")
    a = threads.setdefault(name, [0.0, 0.0, 0])
    a[0] += int(f[11]) / tick; a[1] += int(f[12]) / tick; a[2] += int(f[7])
print(json.dumps(dict(n=n, user=r1.ru_utime - r0.ru_utime, sys=r1.ru_stime - r0.ru_stime,
                      minflt=r1.ru_minflt - r0.ru_minflt, threads=threads)))
"""


def in_post(args, trees, standalone):
    """``--post``: the writer inside streamed posts of ``args.post`` (module docstring)."""
    import json

    names = [name for name, _, _ in trees]
    runs = {(name, kind): [] for name in names for kind in ("program", "none")}
    with tempfile.TemporaryDirectory() as d:
        outs = {name: os.path.join(d, f"{i}.ngc") for i, name in enumerate(names)}
        for _ in range(args.post_repeat):  # alternating: trees and with / without the program
            for name in names:
                for kind in ("program", "none"):
                    rev = "" if name == names[0] else args.baseline
                    cmd = [sys.executable, "-c", POST_CHILD, args.post,
                           outs[name] if kind == "program" else "", rev, str(args.max_step), ROOT]
                    res = subprocess.run(cmd, capture_output=True, text=True, check=True)
                    runs[name, kind].append(json.loads(res.stdout.strip().splitlines()[-1]))
        same = None
        if len(names) == 2:
            with open(outs[names[0]], "rb") as f, open(outs[names[1]], "rb") as g:
                same = f.read() == g.read()
    n = max(r["n"] for rs in runs.values() for r in rs) or 1
    print(f"in the post ({os.path.basename(args.post)}, {n} samples; fresh processes, medians of "
          f"{args.post_repeat}; CPU = user + system, all threads):")
    for name in names:
        p, z = runs[name, "program"], runs[name, "none"]
        cpu = med(r["user"] + r["sys"] for r in p) - med(r["user"] + r["sys"] for r in z)
        user = med(r["user"] for r in p) - med(r["user"] for r in z)
        flt = med(r["minflt"] for r in p) - med(r["minflt"] for r in z)
        print(f"  {name:>10}: program {cpu:5.2f} s CPU = {cpu / n * 1e6:5.3f} us/sample "
              f"(user {user / n * 1e6:5.3f}), {flt:+.0f} page faults "
              f"(post with it {med(r['user'] + r['sys'] for r in p):.2f} s, without "
              f"{med(r['user'] + r['sys'] for r in z):.2f} s); streamed alone (the bench's "
              f"program) {standalone.get(name, float('nan')):5.3f} us/sample")
        for th in ("MainThread", "orthopost-program", "orthopost-replay"):
            # (the main thread's figures run from the process's start: less the no-output
            # post's, so that the imports and the chain's share on it cancel)
            vals = [r["threads"].get(th, [0.0, 0.0, 0]) for r in p]
            base = [r["threads"].get(th, [0.0, 0.0, 0]) for r in z]
            u, sy, fl = (med(v[i] for v in vals) - med(v[i] for v in base) for i in range(3))
            print(f"      {th:>18}: user {u / n * 1e6:+6.3f} sys {sy / n * 1e6:+6.3f} us/sample, "
                  f"{fl:+.0f} page faults (with the program less without)")
    if same is not None:
        print(f"  same program bytes: {same}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--lines", type=int, default=50000)
    ap.add_argument("--max-step", type=float, default=0.1)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", default=BASELINE)
    ap.add_argument("--chunk-segments", type=int, default=20000)
    ap.add_argument("--post", default=None, help="also measure the writer inside posts of FILE")
    ap.add_argument("--post-repeat", type=int, default=3)
    args = ap.parse_args()

    from gen_hsm import generate

    from orthopost.outputs import program as new_program
    from orthopost.outputs import replay as new_replay
    from orthopost.pipeline import Options, run

    base = load_baseline(args.baseline) if args.baseline else None
    trees = [("this tree", new_program, new_replay)]
    if base is not None:
        trees.append((args.baseline, base["program"], base["replay"]))
    with tempfile.TemporaryDirectory() as d:
        src = os.path.join(d, "hsm.ngc")
        with open(src, "w") as f:
            f.write(generate(args.lines, seed=1))
        t_pipe, _, res = cpu_wall(lambda: run(src, options=Options(max_step=args.max_step)))
        n = len(res.samples)
        print(f"program: {args.lines} lines, {len(res.toolpath)} segments, {n} samples at "
              f"{args.max_step} mm (pipeline {t_pipe:.2f} s CPU); load average "
              + " ".join(f"{x:.1f}" for x in os.getloadavg()))
        if not np.isfinite(res.joints.rho).all():
            print("some samples unreachable; pick another seed")
            return

        outs = {name: os.path.join(d, f"{i}.ngc") for i, (name, _, _) in enumerate(trees)}
        for name, prog_mod, _ in trees:  # compile / load the kernels
            summ = prog_mod.write_joint_program(outs[name], res)
        k = summ.n_points
        print(f"kept points: {k} ({k / n:.3f} per sample), {summ.n_blocks} blocks, "
              f"max deviation {summ.max_deviation * 1e3:.3f} um, written {summ.written}")
        times = {name: ([], []) for name, _, _ in trees}
        for _ in range(args.repeat):  # alternating
            for name, prog_mod, _ in trees:
                t, w, _ = cpu_wall(lambda p=prog_mod, o=outs[name]: p.write_joint_program(o, res))
                times[name][0].append(t)
                times[name][1].append(w)
        print(f"writer (write_joint_program), medians of {args.repeat}:")
        for name, _, _ in trees:
            c, w = med(times[name][0]), med(times[name][1])
            print(f"  {name:>10}: {c / n * 1e6:6.3f} us/sample CPU ({c / k * 1e6:6.3f} us/point), "
                  f"{w / n * 1e6:6.3f} wall; {c:.2f} s CPU")
        if base is not None:
            new, old = trees[0][0], trees[1][0]
            with open(outs[new], "rb") as f, open(outs[old], "rb") as g:
                same = f.read() == g.read()
            print(f"  ratio     : {med(times[old][0]) / med(times[new][0]):.2f}x less CPU, "
                  f"{med(times[old][1]) / med(times[new][1]):.2f}x less wall; same bytes: {same}")

        runs = {name: [] for name, _, _ in trees}
        for _ in range(args.repeat):  # alternating, medians per stage
            for name, prog_mod, rep_mod in trees:
                s, rep = stages(prog_mod, rep_mod, res)
                runs[name].append(s)
        print("stages, CPU us/sample (us/point):")
        s_med = {name: {key: med(r[key] for r in rs) for key in rs[0]} for name, rs in runs.items()}
        for name, s in s_med.items():
            print(f"  {name:>10}: " + "  ".join(f"{key} {v / n * 1e6:5.3f} ({v / k * 1e6:5.3f})"
                                               for key, v in s.items()))
        if base is not None:
            s_new, s_old = s_med[trees[0][0]], s_med[trees[1][0]]
            print("  ratio     : " + "  ".join(
                f"{key} {s_old[key] / max(s_new[key], 1e-9):4.2f}x" for key in s_new))
        print(f"  replay: {rep.n_checked} points checked")

        try:
            from orthopost.stream import slice_result, summary_of
        except ImportError:
            print("streamed: orthopost.stream not available")
            return
        m = len(res.toolpath)
        bounds = list(range(0, m, max(args.chunk_segments, 1))) + [m]
        chunks = [slice_result(res, a, b) for a, b in itertools.pairwise(bounds)]

        # (the run's Summary is the stream's: made once, outside the timing -- summary_of
        # re-derives the whole program's utilisation, ~0.3 us/sample, which orthopost
        # post never pays: its stream builds the Summary as it goes)
        summary = summary_of(res)

        def streamed(prog_mod, path):
            w = prog_mod.JointProgramWriter(path)
            for c in chunks:
                w.add(c)
            return w.close(summary)

        st = {name: [] for name, _, _ in trees}
        for _ in range(args.repeat):
            for name, prog_mod, _ in trees:
                st[name].append(cpu_wall(lambda p=prog_mod, o=outs[name]: streamed(p, o + ".s"))[:2])
        print(f"streamed ({len(chunks)} chunks of {args.chunk_segments} segments):")
        standalone = {}
        for name, _, _ in trees:
            c, w = med(r[0] for r in st[name]), med(r[1] for r in st[name])
            standalone[name] = c / n * 1e6
            with open(outs[trees[0][0]], "rb") as f, open(outs[name] + ".s", "rb") as g:
                same = f.read() == g.read()
            print(f"  {name:>10}: {c / n * 1e6:6.3f} us/sample CPU ({c / k * 1e6:6.3f} us/point), "
                  f"{w / n * 1e6:6.3f} wall; same bytes as this tree's one-shot writer: {same}")
        if base is not None:
            new, old = trees[0][0], trees[1][0]
            print(f"  ratio     : {med(r[0] for r in st[old]) / med(r[0] for r in st[new]):.2f}x "
                  "less CPU")
        if args.post:
            in_post(args, trees, standalone)
        print("load average at the end: " + " ".join(f"{x:.1f}" for x in os.getloadavg()))


if __name__ == "__main__":
    main()
