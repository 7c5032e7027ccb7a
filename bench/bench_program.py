"""Benchmark: joint-space program writing -- point selection and G-code text.

Figures (medians of ``--repeat`` runs, on one HSM-style program from
``bench/gen_hsm.py`` run through the pipeline):

* selection: samples examined per second and points kept per second of
  :func:`orthopost.outputs.program.select_points` (vectorized greedy search);
  the peer is the obvious code, a Python loop over the blocks of each segment
  doing the same galloping search one block at a time with the same checker,
  measured on the first ``--peer-samples`` samples;
* text: blocks per second of :func:`joint_program_text`, against the peer
  "one G1 per sample" writer (issue 2's first program, formatted with a plain
  f-string per block);
* replay: blocks per second of the replay check with its own reader.

    python bench/bench_program.py [--lines 20000] [--repeat 3] [--peer-samples 4000]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))


def median_time(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def loop_greedy(res, n_max):
    """The peer: one block at a time, per segment, with the writer's own checker."""
    from orthopost.outputs import program as P

    m = res.machine
    tol, rb = m.post.chord_tolerance, P.rounding_bound(m.post.precision)
    geom = P.path_geometry(res.toolpath, m)
    cand = P._base_candidates(res)
    seg = cand.seg[:n_max]
    ends = np.flatnonzero(seg[1:] != seg[:-1]).tolist() + [len(seg) - 1]
    kept, cur = [0], 0

    def ok(a, b):
        w, bud, *_ = P._check_blocks(cand, geom, m.L, np.array([a]), np.array([b]),
                                     lambda psi: tol - rb * psi)
        return w[0] <= bud[0]

    for end in ends:
        while cur < end:
            lo, hi = 1, None
            while True:
                t = min(end - cur, 2 * lo if hi is None else (lo + hi) // 2)
                if t <= lo:
                    break
                if ok(cur, cur + t):
                    lo = t
                else:
                    hi = t
                if hi is not None and hi == lo + 1:
                    break
            cur += lo
            kept.append(cur)
    return kept


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--lines", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--peer-samples", type=int, default=4000)
    args = ap.parse_args()

    from gen_hsm import generate

    from orthopost.outputs.program import joint_program_text, select_points
    from orthopost.outputs.replay import parse_joint_program, replay
    from orthopost.pipeline import run

    text = generate(args.lines, seed=1)
    with tempfile.TemporaryDirectory() as d:
        src = os.path.join(d, "hsm.ngc")
        with open(src, "w") as f:
            f.write(text)
        t0 = time.perf_counter()
        res = run(src)
        t_pipe = time.perf_counter() - t0
    n = len(res.samples)
    print(f"program: {args.lines} lines, {len(res.toolpath)} segments, {n} samples "
          f"(pipeline {t_pipe:.2f} s)")
    if not np.isfinite(res.joints.rho).all():
        print("some samples unreachable; pick another seed")
        return

    t_sel, sel = median_time(lambda: select_points(res), args.repeat)
    print(f"selection: {t_sel:.3f} s, {n / t_sel:,.0f} samples/s, {len(sel) / t_sel:,.0f} points/s "
          f"kept ({len(sel)} points, {len(sel) / n:.2f} per sample, "
          f"{sel.n_candidates - n} refinement points)")
    k = min(args.peer_samples, n)
    t_peer, kept = median_time(lambda: loop_greedy(res, k), 1)
    print(f"  peer (Python loop per block, no refinement) on {k} samples: {k / t_peer:,.0f} "
          f"samples/s -> vectorized is {(n / t_sel) / (k / t_peer):.1f}x faster")

    t_txt, prog = median_time(lambda: joint_program_text(res, selection=sel), args.repeat)
    nb = len(sel)
    print(f"text: {t_txt:.3f} s, {nb / t_txt:,.0f} blocks/s ({len(prog) / 1e6:.1f} MB)")

    rho = res.joints.rho
    dt = np.diff(res.plan.t)

    def naive():
        return "\n".join(f"G1 X{r[0]:.4f} Y{r[1]:.4f} Z{r[2]:.4f} F{60 / d:.10g}"
                         for r, d in zip(rho[1:], np.maximum(dt, 1e-9)))

    t_nv, _ = median_time(naive, args.repeat)
    print(f"  peer (one G1 per sample, f-string per block): {(n - 1) / t_nv:,.0f} blocks/s "
          f"-> ratio {(nb / t_txt) / ((n - 1) / t_nv):.2f}")

    m = res.machine
    mv, _ = parse_joint_program(prog, m.post.axis_letters, m.joints.encoder_offset)
    t_rep, rep = median_time(lambda: replay(mv, res), args.repeat)
    print(f"replay: {t_rep:.3f} s, {len(mv) / t_rep:,.0f} blocks/s, {rep.n_checked / t_rep:,.0f} "
          f"points/s, max deviation {rep.max_deviation * 1e3:.3f} um, passed {rep.passed}")


if __name__ == "__main__":
    main()
