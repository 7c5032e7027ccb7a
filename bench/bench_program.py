"""Benchmark: the joint-space program writer, against the writer of an earlier commit.

Figures on one HSM-style program from ``bench/gen_hsm.py`` run through the
pipeline (CPU time, ``time.process_time``; medians of ``--repeat`` runs, the
two writers alternating so that both see the same machine load):

* **writer**: µs per sample of :func:`write_joint_program` (selection, text,
  replay, write), CPU (all threads) and wall -- this tree's against ``--baseline``
  (a git revision, loaded from ``git show`` into a scratch module; default: the
  numpy writer before the compiled kernels, d6f5d88; 8bdf4b0 is the one before
  issue 6's first speed-up), the ratio, and whether both wrote the same bytes;
* **stages** of both: point selection, text, reading the text back, replay;
* **streamed**: µs per sample of :class:`JointProgramWriter` fed chunks of
  ``--chunk-segments`` segments (``orthopost.stream.slice_result``), and whether
  its bytes equal the one-shot writer's.

    python bench/bench_program.py [--lines 50000] [--max-step 0.1] [--repeat 3]
                                  [--baseline d6f5d88] [--chunk-segments 5000]

The compiled kernels are compiled (or loaded from numba's cache) before anything is
timed.
"""

from __future__ import annotations

import argparse
import importlib.util
import itertools
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: the last commit with the numpy writer (before the compiled kernels); 8bdf4b0 is the one
#: before issue 6's first (numpy) speed-up
BASELINE = "d6f5d88"


def cpu(fn):
    t = time.process_time()
    out = fn()
    return time.process_time() - t, out


def cpu_wall(fn):
    t, w = time.process_time(), time.perf_counter()
    out = fn()
    return time.process_time() - t, time.perf_counter() - w, out


def load_baseline(rev: str):
    """The program, selection and replay modules of revision ``rev``, as
    ``orthopost.outputs._bench_base_*`` (their relative imports rewired to each other)."""
    names = {"replay": "_bench_base_replay", "_selection": "_bench_base_selection",
             "program": "_bench_base_program"}
    mods = {}
    for short in ("replay", "_selection", "program"):
        try:
            src = subprocess.run(["git", "-C", ROOT, "show", f"{rev}:orthopost/outputs/{short}.py"],
                                 check=True, capture_output=True, text=True).stdout
        except (OSError, subprocess.CalledProcessError) as exc:
            print(f"baseline {rev} not available ({exc}); only this tree is measured")
            return None
        for k, v in names.items():
            src = src.replace(f"from .{k} import", f"from .{v} import")
        full = f"orthopost.outputs.{names[short]}"
        spec = importlib.util.spec_from_loader(full, loader=None)
        mod = importlib.util.module_from_spec(spec)
        mod.__package__ = "orthopost.outputs"
        sys.modules[full] = mod
        exec(compile(src, f"<{rev}:{short}.py>", "exec"), mod.__dict__)  # noqa: S102 (our own code, an older commit)
        mods[short] = mod
    return mods


def stages(program_mod, replay_mod, res):
    """CPU seconds of the four stages of one write (selection, text, read back, replay)."""
    m = res.machine
    t_sel, sel = cpu(lambda: program_mod.select_points(res))
    t_txt, prog = cpu(lambda: program_mod.build_joint_program(res, selection=sel))
    t_parse, (mv, _) = cpu(lambda: replay_mod.parse_joint_program(
        prog.text, m.post.axis_letters, m.joints.encoder_offset))
    t_rep, rep = cpu(lambda: replay_mod.replay(mv, res))
    return {"select": t_sel, "text": t_txt, "read back": t_parse, "replay": t_rep}, rep


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--lines", type=int, default=50000)
    ap.add_argument("--max-step", type=float, default=0.1)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", default=BASELINE)
    ap.add_argument("--chunk-segments", type=int, default=5000)
    args = ap.parse_args()

    from gen_hsm import generate

    from orthopost.outputs import program as new_program
    from orthopost.outputs import replay as new_replay
    from orthopost.pipeline import Options, run

    base = load_baseline(args.baseline) if args.baseline else None
    with tempfile.TemporaryDirectory() as d:
        src = os.path.join(d, "hsm.ngc")
        with open(src, "w") as f:
            f.write(generate(args.lines, seed=1))
        t_pipe, res = cpu(lambda: run(src, options=Options(max_step=args.max_step)))
        n = len(res.samples)
        print(f"program: {args.lines} lines, {len(res.toolpath)} segments, {n} samples at "
              f"{args.max_step} mm (pipeline {t_pipe:.2f} s CPU); load average "
              + " ".join(f"{x:.1f}" for x in os.getloadavg()))
        if not np.isfinite(res.joints.rho).all():
            print("some samples unreachable; pick another seed")
            return

        out_new, out_old = os.path.join(d, "new.ngc"), os.path.join(d, "old.ngc")
        new_program.write_joint_program(out_new, res)  # compile / load the kernels
        t_new, t_old, w_new, w_old = [], [], [], []
        for _ in range(args.repeat):
            t, w, summ = cpu_wall(lambda: new_program.write_joint_program(out_new, res))
            t_new.append(t)
            w_new.append(w)
            if base is not None:
                t, w, _ = cpu_wall(lambda: base["program"].write_joint_program(out_old, res))
                t_old.append(t)
                w_old.append(w)
        new_us = statistics.median(t_new) / n * 1e6
        new_wall = statistics.median(w_new) / n * 1e6
        print(f"writer (this tree): {new_us:.2f} us/sample CPU, {new_wall:.2f} wall "
              f"({statistics.median(t_new):.2f} s CPU); {summ.n_blocks} blocks, max deviation "
              f"{summ.max_deviation * 1e3:.3f} um, written {summ.written}")
        if base is not None:
            old_us = statistics.median(t_old) / n * 1e6
            old_wall = statistics.median(w_old) / n * 1e6
            with open(out_new, "rb") as f, open(out_old, "rb") as g:
                same = f.read() == g.read()
            print(f"writer ({args.baseline}): {old_us:.2f} us/sample CPU, {old_wall:.2f} wall "
                  f" -> {old_us / new_us:.1f}x less CPU, {old_wall / new_wall:.1f}x less wall; "
                  f"same bytes: {same}")

        runs_new, runs_old = [], []
        for _ in range(args.repeat):  # alternating, medians per stage
            s_new, rep = stages(new_program, new_replay, res)
            runs_new.append(s_new)
            if base is not None:
                runs_old.append(stages(base["program"], base["replay"], res)[0])

        def med(runs):
            return {k: statistics.median(r[k] for r in runs) for k in runs[0]}

        s_new = med(runs_new)
        rows = [("this tree", s_new)]
        if base is not None:
            s_old = med(runs_old)
            rows.append((args.baseline, s_old))
        print("stages, us/sample: " + ", ".join(rows[0][1]))
        for name, s in rows:
            print(f"  {name:>10}: " + "  ".join(f"{k} {v / n * 1e6:6.2f}" for k, v in s.items()))
        if base is not None:
            print("  ratio     : " + "  ".join(
                f"{k} {s_old[k] / max(s_new[k], 1e-9):5.1f}x" for k in s_new))
        print(f"  replay: {rep.n_checked} points checked, {rep.n_checked / s_new['replay']:,.0f} "
              "points/s")

        try:
            from orthopost.stream import slice_result, summary_of
        except ImportError:
            print("streamed: orthopost.stream not available")
            return
        m = len(res.toolpath)
        bounds = list(range(0, m, max(args.chunk_segments, 1))) + [m]
        chunks = [slice_result(res, a, b) for a, b in itertools.pairwise(bounds)]
        out_s = os.path.join(d, "streamed.ngc")

        def streamed():
            w = new_program.JointProgramWriter(out_s)
            for c in chunks:
                w.add(c)
            return w.close(summary_of(res))

        runs = [cpu_wall(streamed)[:2] for _ in range(args.repeat)]
        t_s = statistics.median(r[0] for r in runs)
        w_s = statistics.median(r[1] for r in runs)
        with open(out_new, "rb") as f, open(out_s, "rb") as g:
            same = f.read() == g.read()
        print(f"streamed ({len(chunks)} chunks of {args.chunk_segments} segments): "
              f"{t_s / n * 1e6:.2f} us/sample CPU, {w_s / n * 1e6:.2f} wall; same bytes as the "
              f"one-shot writer: {same}")


if __name__ == "__main__":
    main()
