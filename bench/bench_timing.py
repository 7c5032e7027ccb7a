"""Benchmark: the time law (``plan(..., mode="safe")``, verification included).

1. Throughput of the ``safe`` law on CAM-style HSM output (bench/gen_hsm.py)
   densified to about ``--samples`` samples: the whole ``plan()`` call, which
   builds the constraints, solves the passes, times the steps, re-derives the
   actuator rates by finite differences (verification) and assembles the per-
   block results.  Target (issue 4): 10 M samples in <= 3 s.  Measured on numba's
   threads (both cores by default), on one thread, with the working arrays from
   ``np.empty`` instead of ``timing/_memory.py``'s mappings, and against the numpy law it
   replaced (``bench/_timing_baseline.py`` reads it from git) on the same inputs in the
   same run: the ratio, and whether the two plans are the same to the last bit.
2. numba's one-time cost: a fresh process planning a small program with an empty
   kernel cache (compile) and with the cache filled (load), against the same call
   warm.
3. The peer, toppra (TOPP-RA), measured in the same run on the same kind of
   work: a smooth path (3 turns of a 30 mm circle) given to both as joint
   positions on a grid; time per grid point of each and their ratio.  toppra
   solves a small LP per grid point (and handles constraints we do not:
   general linear ones); we solve closed-form passes.  It is what a user
   would otherwise reach for.

Kinematics (``evaluate``) and densify run before the clock starts.  Medians of
``--repeat`` runs of wall-clock time and of CPU time (user + system of this
process, ``resource.getrusage``: on a shared machine the wall clock also counts
other jobs' turns, CPU time does not; system time is mostly the kernel mapping fresh
pages); per-sample figures, the load average at each measurement and the peak resident
set size (inputs included) after the compiled law's runs and after the numpy law's::

    python bench/bench_timing.py [--samples 1000000 10000000] [--repeat 3] [--no-baseline]
                                 [--before COMMIT]

``--before COMMIT`` adds the law of an earlier commit (two threads and one, same inputs, same
run) with the ratios and whether its plans are the same bits.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _ru():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime, r.ru_stime


def _cpu():
    u, s = _ru()
    return u + s


def median_time(fn, repeat):
    """Median wall, CPU, user and system seconds of ``repeat`` calls, the last result and the
    load average."""
    wall, cpu, user, sys_ = [], [], [], []
    out = None
    for _ in range(repeat):
        out = None
        u0, s0 = _ru()
        t0 = time.perf_counter()
        out = fn()
        wall.append(time.perf_counter() - t0)
        u1, s1 = _ru()
        user.append(u1 - u0)
        sys_.append(s1 - s0)
        cpu.append(user[-1] + sys_[-1])
    med = statistics.median
    return med(wall), med(cpu), out, os.getloadavg()[0], med(user), med(sys_)


def peak_rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def hsm_inputs(n_samples, machine, lines=200_000):
    from gen_hsm import generate

    from orthopost.densify import densify
    from orthopost.gcode import interpret
    from orthopost.kinematics import evaluate

    tp = interpret(generate(lines, seed=0), file="hsm.ngc")
    step = float(tp.length.sum()) / n_samples
    samples = densify(tp, max_step=step)
    return tp, samples, evaluate(samples, machine)


def digest(p):
    """SHA-1 of a plan's arrays (t, speed, rho_dot, rho_ddot, seg_time, limiting) and its
    cycle time: equal digests are plans equal to the last bit."""
    import hashlib

    h = hashlib.sha1()
    for f in ("t", "speed", "rho_dot", "rho_ddot", "seg_time", "limiting"):
        a = np.asarray(getattr(p, f))
        h.update(np.ascontiguousarray(a.T if a.ndim == 2 else a).tobytes())
    h.update(repr(p.cycle_time).encode())
    return h.hexdigest()


def bench_plan(sizes, repeat, baseline, before=None):
    from orthopost import _jit
    from orthopost.machine import default_machine
    from orthopost.timing import _kernels, _memory, plan

    old_plan = prev_plan = None
    if baseline or before:
        from _timing_baseline import NUMPY_LAW, load

        old_plan = load(NUMPY_LAW).plan if baseline else None
        prev_plan = load(before).plan if before else None
    m = default_machine()
    threads = _kernels.threads()
    print("plan(mode='safe'): constraints, passes, times, FD verification, per-block results")
    print(f"{'samples':>12} {'law':>14} {'wall s':>7} {'cpu s':>7} {'user s':>7} {'sys s':>7}"
          f" {'ns/sample':>9} {'cpu ns/s.':>9} {'load':>5} {'peak RSS':>9} {'<= 3 s':>7}")
    rows = []
    for n in sizes:
        tp, samples, joints = hsm_inputs(n, m)
        k = len(samples)
        plan(tp, samples, joints, m, mode="safe")  # compiled (or loaded) before the clock
        if prev_plan is not None:
            prev_plan(tp, samples, joints, m, mode="safe")

        def row(label, fn):
            wall, cpu, p, load, user, sys_ = median_time(fn, repeat)
            target = ("-" if k < 9.5e6 or label.startswith("numpy") else
                      "yes" if wall <= 3.0 else "cpu" if cpu <= 3.0 else "no")
            print(f"{k:>12,} {label:>14} {wall:>7.3f} {cpu:>7.3f} {user:>7.3f} {sys_:>7.3f}"
                  f" {wall / k * 1e9:>9.0f} {cpu / k * 1e9:>9.0f} {load:>5.1f}"
                  f" {peak_rss_mb():>6.0f} MB {target:>7}", flush=True)
            bad = [d for d in p.diagnostics if d.code == "PT002"]
            if bad:
                print(f"  verification failures: {len(bad)} (first: {bad[0].format()})")
            return wall, cpu, digest(p)  # the plan itself is dropped before the next row

        w2, c2, d2 = row(f"kernels {threads} thr",
                         lambda: plan(tp, samples, joints, m, mode="safe"))
        _jit.set_threads(1)
        try:
            w1, c1, d1 = row("kernels 1 thr", lambda: plan(tp, samples, joints, m, mode="safe"))
        finally:
            _jit.set_threads(threads)
        if prev_plan is not None:  # the law at an earlier commit, on both threads, then one
            wb2, cb2, db2 = row(f"{before[:7]} {threads} thr",
                                lambda: prev_plan(tp, samples, joints, m, mode="safe"))
            _jit.set_threads(1)
            try:
                wb1, cb1, db1 = row(f"{before[:7]} 1 thr",
                                    lambda: prev_plan(tp, samples, joints, m, mode="safe"))
            finally:
                _jit.set_threads(threads)
            same = "bit-identical" if db2 == db1 == d2 == d1 else "DIFFERENT"
            print(f"  {k:,} samples: {wb2 / w2:.2f}x less wall, {cb2 / c2:.2f}x less CPU than"
                  f" {before} ({wb1 / w1:.2f}x / {cb1 / c1:.2f}x on one thread); plans {same}")
        _memory.ENABLED = False  # the working arrays from np.empty (huge-page advice)
        try:
            row(f"np.empty {threads} thr", lambda: plan(tp, samples, joints, m, mode="safe"))
        finally:
            _memory.ENABLED = True
        if old_plan is not None:
            wo, co, do = row("numpy law", lambda: old_plan(tp, samples, joints, m, mode="safe"))
            same = "bit-identical" if do == d2 == d1 else "DIFFERENT"
            print(f"  {k:,} samples: {wo / w2:.1f}x less wall, {co / c2:.1f}x less CPU than the"
                  f" numpy law ({wo / w1:.1f}x / {co / c1:.1f}x on one thread); plans {same}")
        rows.append((k, w2, c2))
        tp = samples = joints = None  # free the inputs before the next size
    return rows


_COMPILE = """
import sys, time
sys.path.insert(0, {bench!r})
t0 = time.perf_counter()
from gen_hsm import generate
from orthopost.densify import densify
from orthopost.gcode import interpret
from orthopost.kinematics import evaluate
from orthopost.machine import default_machine
from orthopost.timing import plan
m = default_machine()
tp = interpret(generate(300, seed=2), file="c.ngc")
s = densify(tp, max_step=0.5)
j = evaluate(s, m)
for jerk in (False, True):
    for mode in ("safe", "programmed"):
        t0 = time.perf_counter(); plan(tp, s, j, m, mode=mode, jerk=jerk); t1 = time.perf_counter()
        plan(tp, s, j, m, mode=mode, jerk=jerk); t2 = time.perf_counter()
        print((t1 - t0) - (t2 - t1))
"""


def bench_compile():
    """numba's one-time cost in a fresh process: (first call - second call) of the four
    laws (safe, programmed, with and without jerk), summed, with an empty cache and with
    this install's cache."""
    code = _COMPILE.format(bench=os.path.dirname(os.path.abspath(__file__)))
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        for label, env in (("empty cache (compile)", dict(os.environ, NUMBA_CACHE_DIR=cache)),
                           ("cache filled (load)", dict(os.environ, NUMBA_CACHE_DIR=cache))):
            r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                               env=env, cwd=ROOT, check=True)
            out[label] = sum(float(x) for x in r.stdout.split())
    print()
    print("numba's one-time cost in a fresh process (first call - second call, 4 laws):")
    for label, t in out.items():
        print(f"  {label}: {t:.2f} s")
    return out


def bench_toppra(repeat, grid=2000):
    import toppra
    import toppra.algorithm as talgo
    import toppra.constraint as tcons

    from orthopost.densify import densify
    from orthopost.gcode.toolpath import SegmentKind, Source, toolpath_from_records
    from orthopost.kinematics import evaluate
    from orthopost.machine import default_machine
    from orthopost.timing import plan

    toppra.setup_logging("WARNING")
    m = default_machine()
    m = replace(m, joints=replace(m.joints, velocity_max=(500.0,) * 3))
    k0 = -np.array(m.frame.origin)  # machine coordinates of the isotropic point
    rec = dict(kind=SegmentKind.ARC, start=tuple(k0 + (30, 0, 0)), end=tuple(k0 + (30, 0, 0)),
               center=tuple(k0), normal=(0.0, 0.0, 1.0), sweep=6 * np.pi, feed=60000.0, line=1)
    tp = toolpath_from_records([rec], Source("circle.ngc", "", 1))
    length = float(tp.length[0])
    samples = densify(tp, max_step=length / grid, chord_tolerance=1.0)
    joints = evaluate(samples, m)
    n = len(samples)
    rho = np.ascontiguousarray(joints.rho)

    def run_toppra():
        path = toppra.SplineInterpolator(samples.s, rho)
        cons = [tcons.JointVelocityConstraint(np.array([[-v, v] for v in m.velocity_max])),
                tcons.JointAccelerationConstraint(
                    np.array([[-a, a] for a in m.acceleration_max]),
                    discretization_scheme=tcons.DiscretizationType.Interpolation)]
        return talgo.TOPPRA(cons, path, gridpoints=samples.s).compute_trajectory(0.0, 0.0)

    t_toppra, c_toppra, traj, load_t, *_ = median_time(run_toppra, repeat)
    t_ours, c_ours, p, load_o, *_ = median_time(lambda: plan(tp, samples, joints, m, mode="safe"),
                                            max(repeat, 5))
    print()
    from importlib.metadata import version

    print(f"peer: toppra {version('toppra')} on a smooth path "
          f"(3 turns, r = 30 mm), {n} grid points")
    print(f"{'':>10} {'wall s':>9} {'cpu s':>9} {'us/point':>9} {'cpu us/pt':>9} {'cycle s':>9}"
          f" {'load':>5}")
    print(f"{'toppra':>10} {t_toppra:>9.4f} {c_toppra:>9.4f} {t_toppra / n * 1e6:>9.2f}"
          f" {c_toppra / n * 1e6:>9.2f} {traj.duration:>9.4f} {load_t:>5.1f}")
    print(f"{'orthopost':>10} {t_ours:>9.4f} {c_ours:>9.4f} {t_ours / n * 1e6:>9.2f}"
          f" {c_ours / n * 1e6:>9.2f} {p.cycle_time:>9.4f} {load_o:>5.1f}")
    print(f"ratio toppra / orthopost time per grid point: {t_toppra / t_ours:.1f}x wall, "
          f"{c_toppra / c_ours:.1f}x cpu; cycle times differ by "
          f"{(p.cycle_time / traj.duration - 1) * 100:+.2f} %")
    return t_toppra / n, c_toppra / n


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    tuned = os.environ.get("MALLOC_MMAP_THRESHOLD_")
    print(f"glibc MALLOC_MMAP_THRESHOLD_={tuned or 'default'}; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    ap.add_argument("--samples", type=int, nargs="+", default=[1_000_000, 10_000_000])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-baseline", action="store_true",
                    help="do not measure the numpy law (from git) beside the compiled one")
    ap.add_argument("--before", metavar="COMMIT",
                    help="also measure the time law of this commit (read from git), e.g. the"
                         " one before a change, on the same inputs in the same run")
    args = ap.parse_args()
    rows = bench_plan(args.samples, args.repeat, not args.no_baseline, args.before)
    bench_compile()
    wall_pt, cpu_pt = bench_toppra(args.repeat)
    print()
    print("toppra's time per grid point (smooth path) against orthopost's per sample (HSM):")
    for k, wall, cpu in rows:
        print(f"  {k:>12,} samples: {wall_pt / (wall / k):.1f}x wall, {cpu_pt / (cpu / k):.1f}x cpu")
    print(f"peak RSS {peak_rss_mb():.0f} MB")


if __name__ == "__main__":
    main()
