"""Benchmark: densify and the kinematics stage, today's code against the previous one.

1. ``densify()`` and ``evaluate()`` (every JointSamples field) on generated
   HSM programs (bench/gen_hsm.py) sampled at 0.1 mm: ~1 M samples (80 k
   lines) and ~10 M samples (800 k lines), in ns/sample, wall clock and CPU
   time, next to the implementation of commit ``--baseline`` (loaded from git
   by bench/_kin_baseline.py) measured in the same run, with the ratio.
   Today's results are checked against the baseline's (densify bit for bit,
   evaluate to rounding) so that a fast wrong answer cannot pass unnoticed.
2. ``run_checks`` (the per-sample checks: reach, conditioning, actuators, bar stress)
   on the first program's whole-file run, today's compiled screens against the checks
   of ``COMPILED`` (compiled screens, numpy run grouping) and ``NUMPY_FUSED`` (numpy),
   with the ratios and whether the diagnostics are the same.
3. Transmission factors: the closed form (``transmission_factors``) against
   the obvious peer, ``np.linalg.svd`` of J⁻¹ batched over the samples
   (singular values only), in ns/sample, and their ratio.
4. ``--stream FILE``: the streamed check (``stream.run_chunks``, max_step 0.1, with the
   WS001 margin, as ``orthopost check`` runs it) of a program, one fresh process per run,
   today's chain against the chain of each ``--stream-baseline`` commit
   (``_kin_baseline.load_chain``: that commit's densify, kinematics, checks and workspace
   margin in today's streamed run), alternating: per stage the CPU seconds of the thread
   running it (user + system, getrusage per thread), ns per sample, medians of
   ``--stream-repeat`` runs, the ratios, and whether every diagnostic of the Summary is
   the same.  Only this section runs when ``--stream`` is given.

Medians (and minima) of ``--repeat`` rounds (``--repeat-big`` for the 10 M
case), today's and the baseline's runs alternating; CPU time is user + system
of this process (``getrusage``), which stays meaningful when other jobs share
the cores, and "of it sys" is the kernel's part: page faults and zeroing of
the fresh output memory (35 float64 per sample for evaluate), the same for
both implementations and very variable on a busy machine (transparent huge
pages compaction).  The load average is printed before and after.
Every stage is single-threaded.  The programs are cached in the temporary
folder.

    python bench/bench_kinematics.py [--lines 80000 800000] [--repeat 3] [--repeat-big 1]
    python bench/bench_kinematics.py --stream /tmp/pf/h1m.ngc [--stream-repeat 3]
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import resource
import statistics
import sys
import tempfile
import time
from types import SimpleNamespace

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import _kin_baseline  # noqa: E402

#: The last commit with the fused numpy kernels, before the compiled ones (2026-12-12).
NUMPY_FUSED = "6e248399221b7eb66f233a4cb75cfb260b79d934"

#: The compiled stages before the checks' screens found their runs themselves and the
#: eigenvalue kernels were shared with sym3_eigvalsh (2026-12-12, evening).
COMPILED = "8bf556e85c88a1b4d4d4ae35f3ed0932f3c75ada"

#: evaluate() is compared with the baseline on this many samples (two 35-float
#: outputs of 10 M samples would need 5.6 GB)
CHECK = 2_000_000


def _usage():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return time.perf_counter(), r.ru_utime, r.ru_stime


def timed_pairs(fns: dict, repeat: int) -> dict:
    """Run the functions of ``fns`` in turn, ``repeat`` rounds (so that every
    implementation sees the same machine load); per name: median wall s, median
    and min CPU s (user + system), median system s.  Results are dropped at once."""
    runs = {name: [] for name in fns}
    for _ in range(repeat):
        for name, fn in fns.items():
            w0, u0, s0 = _usage()
            fn()
            w1, u1, s1 = _usage()
            runs[name].append((w1 - w0, (u1 - u0) + (s1 - s0), s1 - s0))
    med = statistics.median
    return {name: (med(r[0] for r in rs), med(r[1] for r in rs), min(r[1] for r in rs),
                   med(r[2] for r in rs)) for name, rs in runs.items()}


def timed(fn, repeat: int) -> tuple[float, float]:
    """Median wall-clock and CPU seconds of ``repeat`` calls."""
    r = timed_pairs({"x": fn}, repeat)["x"]
    return r[0], r[1]


def program(lines: int):
    from gen_hsm import generate

    from orthopost.gcode import read_program

    path = os.path.join(tempfile.gettempdir(), f"orthopost-bench-hsm-{lines}.ngc")
    if not os.path.exists(path):
        with open(path + ".part", "w") as f:
            f.write(generate(lines, seed=0))
        os.replace(path + ".part", path)
    return read_program(path)


def _same_samples(a, b) -> bool:
    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__)


def _joint_difference(a, b) -> float:
    """Largest |a - b| / (1 + |b|) over the float fields (NaN positions must agree)."""
    worst = 0.0
    for f in a.__dataclass_fields__:
        x, y = getattr(a, f), getattr(b, f)
        if x.dtype == bool:
            if not np.array_equal(x, y):
                return np.inf
            continue
        if not np.array_equal(np.isnan(x), np.isnan(y)):
            return np.inf
        ok = np.isfinite(x) & np.isfinite(y)
        if ok.any():
            worst = max(worst, float(np.max(np.abs(x[ok] - y[ok]) / (1 + np.abs(y[ok])))))
    return worst


def _warm_up(machine, peers=()) -> float:
    """Load (or compile) today's numba kernels once, outside the timings, and the peers'
    (a compiled peer from git compiles in its temporary folder); returns today's seconds."""
    from orthopost.densify import densify
    from orthopost.gcode import interpret
    from orthopost.kinematics import evaluate

    tp = interpret("G0 X1\nG1 X2 F100\nG2 X3 I0.5\nM2\n")
    w0 = time.perf_counter()
    evaluate(densify(tp, 0.1), machine)
    took = time.perf_counter() - w0
    for old_d, old_k in peers:
        old_k.evaluate(old_d.densify(tp, 0.1), machine)
    return took


def bench_stages(lines_list, repeat, repeat_big, baselines):
    from orthopost.densify import densify
    from orthopost.kinematics import evaluate
    from orthopost.machine import default_machine

    peers = {f"{c[:7]}": _kin_baseline.load(c) for c in baselines}
    machine = default_machine()
    print(f"densify (0.1 mm) and evaluate() on gen_hsm programs; peers = {', '.join(peers)} "
          f"(today's kernels loaded once beforehand: {_warm_up(machine, peers.values()):.2f} s)")
    print(f"{'stage':<9} {'samples':>11} {'impl':<9} {'wall ns':>8} {'cpu ns':>7} "
          f"{'min cpu':>7} {'of it sys':>9}   (per sample; ratios: peer CPU / today's, "
          "median and min)")
    for lines in lines_list:
        tp = program(lines)
        samples = densify(tp, 0.1)
        n = len(samples)
        rep = repeat if n < 3_000_000 else repeat_big
        for stage in ("densify", "evaluate"):
            fns = {"today": (lambda: densify(tp, 0.1)) if stage == "densify"
                   else (lambda: evaluate(samples, machine))}
            for name, (old_d, old_k) in peers.items():
                fns[name] = ((lambda d=old_d: d.densify(tp, 0.1)) if stage == "densify"
                             else (lambda k=old_k: k.evaluate(samples, machine)))
            res = timed_pairs(fns, rep)
            for impl, (wall, cpu, cpu_min, sys_) in res.items():
                ratio = ("" if impl == "today" else
                         f"  {cpu / res['today'][1]:>5.2f}x {cpu_min / res['today'][2]:>5.2f}x")
                print(f"{stage:<9} {n:>11,} {impl:<9} {wall / n * 1e9:>8.1f} {cpu / n * 1e9:>7.1f} "
                      f"{cpu_min / n * 1e9:>7.1f} {sys_ / n * 1e9:>9.1f}{ratio}")
        head = SimpleNamespace(p=samples.p[:CHECK], tangent=samples.tangent[:CHECK],
                               curvature=samples.curvature[:CHECK])
        today = evaluate(head, machine)
        for name, (old_d, old_k) in peers.items():
            same = _same_samples(samples, old_d.densify(tp, 0.1))
            diff = _joint_difference(today, old_k.evaluate(head, machine))
            print(f"  {lines:,} lines, against {name}: densify bit-identical: {same}; evaluate "
                  f"max |today - peer| / (1 + |peer|) = {diff:.1e} "
                  f"(first {min(n, CHECK):,} samples)")
        del samples


def _old_checks(commit: str):
    """orthopost/checks as it was at ``commit`` (git show into a temporary package)."""
    import importlib
    import re
    import subprocess

    name = "checks_" + commit[:10]
    if name not in sys.modules:
        folder = tempfile.mkdtemp(prefix="checks-baseline-")
        os.makedirs(os.path.join(folder, name))
        root = os.path.dirname(HERE)
        files = subprocess.run(["git", "ls-tree", "--name-only", f"{commit}:orthopost/checks"],
                               cwd=root, check=True, capture_output=True, text=True).stdout.split()
        for fn in (f for f in files if f.endswith(".py")):
            src = subprocess.run(["git", "show", f"{commit}:orthopost/checks/{fn}"], cwd=root,
                                 check=True, capture_output=True, text=True).stdout
            src = re.sub(r"^(\s*)from \.\.(\w)", r"\1from orthopost.\2", src, flags=re.M)
            src = re.sub(r"^(\s*)from \.\. import", r"\1from orthopost import", src, flags=re.M)
            with open(os.path.join(folder, name, fn), "w") as f:
                f.write(src)
        sys.path.insert(0, folder)
    return importlib.import_module(name)


def bench_checks(lines, repeat, commits):
    """run_checks (no margin, no fixtures) on a whole-file run, today's against ``commits``'."""
    from orthopost.checks import run_checks
    from orthopost.machine import default_machine
    from orthopost.pipeline import Options, run_toolpath

    olds = {c[:7]: _old_checks(c) for c in commits}
    tp = program(lines)
    machine = default_machine()
    r = run_toolpath(tp, machine, Options(max_step=0.1))
    n = len(r.samples)
    args = (r.toolpath, r.samples, r.joints, r.plan, machine)
    fns = {"today": lambda: run_checks(*args)}
    for name, old in olds.items():
        fns[name] = lambda old=old: old.run_checks(*args)
    for fn in fns.values():
        fn()  # load (or compile) the compiled screens
    res = timed_pairs(fns, repeat)
    mine = [(c.name, c.diagnostics) for c in run_checks(*args)]
    print(f"\nrun_checks on {n:,} samples ({lines:,} lines; median of {repeat}; ns/sample; "
          f"{sum(len(d) for _, d in mine)} diagnostics)")
    for impl, (wall, cpu, cpu_min, sys_) in res.items():
        ratio = "" if impl == "today" else f"   {cpu / res['today'][1]:.2f}x today's CPU"
        print(f"  {impl:<9} wall {wall / n * 1e9:>7.1f}   cpu {cpu / n * 1e9:>7.1f} "
              f"(min {cpu_min / n * 1e9:>6.1f}){ratio}")
    for name, old in olds.items():
        same = mine == [(c.name, c.diagnostics) for c in old.run_checks(*args)]
        print(f"  same diagnostics as {name}: {same}")


def bench_psi(n, repeat):
    from orthopost.kinematics import (inverse, inverse_jacobian, leg_directions,
                                      transmission_factors)
    from orthopost.machine import default_machine

    machine = default_machine()
    lo, hi = machine.prescribed_box
    p = np.random.default_rng(1).uniform(lo, hi, size=(n, 3))
    rho, _ = inverse(p, machine.L)
    N = leg_directions(p, rho, machine.L)
    jinv = inverse_jacobian(N)
    runs = {
        "closed form, transmission_factors(N)": lambda: transmission_factors(N),
        "np.linalg.svd(J⁻¹, compute_uv=False)": lambda: np.linalg.svd(jinv, compute_uv=False),
    }
    print(f"\ntransmission factors of {n:,} samples (median of {repeat}; ns/sample, "
          "ratio = svd / this)")
    res = {name: timed(fn, repeat) for name, fn in runs.items()}
    svd_wall, svd_cpu = res["np.linalg.svd(J⁻¹, compute_uv=False)"]
    for name, (wall, cpu) in res.items():
        print(f"  {name:<44} wall {wall / n * 1e9:>7.1f} (x{svd_wall / wall:>4.1f})"
              f"   cpu {cpu / n * 1e9:>7.1f} (x{svd_cpu / cpu:>4.1f})")
    psi, _ = transmission_factors(N)
    ref = 1.0 / np.linalg.svd(jinv, compute_uv=False)
    print(f"  max |psi / psi_svd - 1| = {np.abs(psi / ref - 1).max():.2e}")


#: the commit before this round's changes to the chain (2026-12-13, 00:10)
CHAIN_BASE = "27d1f2c"

#: the stages timed in the streamed run: (module, attribute, label)
_STAGES = (("orthopost.densify", "densify", "densify"),
           ("orthopost.kinematics", "evaluate", "evaluate"),
           ("orthopost.checks", "run_checks", "run_checks"))


def _stream_child(path: str, impl: str) -> dict:
    """One streamed check of ``path`` in this (fresh) process with the chain ``impl``
    ("today" or a commit); per stage thread CPU seconds, the samples, the Summary's
    diagnostics as one hash."""
    import hashlib
    import importlib
    import inspect

    from orthopost import pipeline, stream
    from orthopost.machine import default_machine

    acc, calls = {}, {}
    rt = resource.RUSAGE_THREAD
    chain = None if impl == "today" else _kin_baseline.load_chain(impl)
    for i, (mod_name, attr, label) in enumerate(_STAGES):
        mod = importlib.import_module(mod_name)
        fn = getattr(mod, attr) if chain is None else getattr(chain[i], attr)
        names = set(inspect.signature(fn).parameters)

        def timed(*a, _fn=fn, _label=label, _names=names, **kw):
            kw = {k: v for k, v in kw.items() if k in _names}  # e.g. room= (newer callers)
            r0 = resource.getrusage(rt)
            try:
                return _fn(*a, **kw)
            finally:
                r1 = resource.getrusage(rt)
                acc[_label] = acc.get(_label, 0.0) + (r1.ru_utime - r0.ru_utime) + (
                    r1.ru_stime - r0.ru_stime)
                calls[_label] = calls.get(_label, 0) + 1
        setattr(mod, attr, functools.wraps(fn)(timed))
    opts = pipeline.Options(max_step=0.1, workspace_margin=True)
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    summary = None
    for item in stream.run_chunks(path, default_machine(), opts):
        if isinstance(item, stream.Summary):
            summary = item
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    key = repr([(d.code, d.line, d.column, d.first_sample, d.worst_sample, d.last_sample,
                 d.value, d.limit, d.message) for d in summary.diagnostics])
    return {"stages": acc, "calls": calls, "samples": summary.n_samples,
            "total": (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime),
            "diagnostics": hashlib.sha256(key.encode()).hexdigest(),
            "count": len(summary.diagnostics)}


def bench_stream(path: str, repeat: int, baselines) -> None:
    import subprocess

    impls = ["today", *baselines]
    runs = {impl: [] for impl in impls}
    for _ in range(repeat):
        for impl in impls:
            out = subprocess.run([sys.executable, __file__, "--stream-child", path, impl],
                                 check=True, capture_output=True, text=True).stdout
            runs[impl].append(json.loads(out.strip().splitlines()[-1]))
    med = statistics.median
    n = runs["today"][0]["samples"]
    labels = [label for _, _, label in _STAGES]
    print(f"streamed check of {path} ({n:,} samples, max_step 0.1, WS001 margin; one fresh "
          f"process per run, alternating; median of {repeat}; CPU of the thread running each "
          "stage, user + system)")
    print(f"{'impl':<9} " + " ".join(f"{lb:>17}" for lb in labels)
          + f" {'chain':>17} {'process':>9}  same diagnostics")
    today = {lb: med(r["stages"][lb] for r in runs["today"]) for lb in labels}
    today_sum = med(sum(r["stages"].values()) for r in runs["today"])
    ref = runs["today"][0]["diagnostics"]
    for impl in impls:
        rs = runs[impl]
        cells = []
        for lb in labels:
            v = med(r["stages"][lb] for r in rs)
            cells.append(f"{v:6.2f} s {v / n * 1e9:5.0f} ns")
        tot = med(sum(r["stages"].values()) for r in rs)
        cells.append(f"{tot:6.2f} s {tot / n * 1e9:5.0f} ns")
        same = all(r["diagnostics"] == ref for r in rs)
        print(f"{impl:<9} " + " ".join(cells) + f" {med(r['total'] for r in rs):7.2f} s  {same}"
              f" ({rs[0]['count']} diagnostics)")
        if impl != "today":
            ratios = [med(r["stages"][lb] for r in rs) / today[lb] for lb in labels]
            print(f"{'  ratio':<9} " + " ".join(f"{x:>16.2f}x" for x in ratios)
                  + f" {tot / today_sum:>16.2f}x   (peer CPU / today's)")
    print("runs (chain CPU s):", {impl: [round(sum(r["stages"].values()), 2) for r in runs[impl]]
                                  for impl in impls})


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, nargs="+", default=[80_000, 800_000],
                    help="program sizes (80 k lines ~ 1 M samples at 0.1 mm)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--repeat-big", type=int, default=1, help="repeats at >= 3 M samples")
    ap.add_argument("--psi-samples", type=int, default=1_000_000)
    ap.add_argument("--baseline", nargs="+", default=[COMPILED, NUMPY_FUSED],
                    help="commits to compare with (default: the compiled stages before this "
                         f"round, {COMPILED[:7]}, and the fused numpy kernels before the "
                         f"compiled ones; {_kin_baseline.BASELINE[:7]} is the first numpy "
                         "stage)")
    ap.add_argument("--stream", metavar="FILE", help="only the streamed check of FILE (section 4)")
    ap.add_argument("--stream-repeat", type=int, default=3)
    ap.add_argument("--stream-baseline", nargs="+", default=[CHAIN_BASE],
                    help=f"commits whose chain to compare with (default {CHAIN_BASE})")
    ap.add_argument("--stream-child", nargs=2, metavar=("FILE", "IMPL"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.stream_child:
        print(json.dumps(_stream_child(*args.stream_child)))
        return
    print("load average at start: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
    if args.stream:
        bench_stream(args.stream, args.stream_repeat, args.stream_baseline)
        print("load average at end: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))
        return
    bench_stages(args.lines, args.repeat, args.repeat_big, args.baseline)
    bench_checks(args.lines[0], args.repeat, [COMPILED, NUMPY_FUSED])
    bench_psi(args.psi_samples, args.repeat)
    print("load average at end: {:.2f} {:.2f} {:.2f}".format(*os.getloadavg()))


if __name__ == "__main__":
    main()
