"""Benchmark: the time law (``plan(..., mode="safe")``, verification included).

1. Throughput of the ``safe`` law on CAM-style HSM output (bench/gen_hsm.py)
   densified to about ``--samples`` samples: the whole ``plan()`` call, which
   builds the constraints, solves the passes, times the steps, re-derives the
   actuator rates by finite differences (verification) and assembles the per-
   block results.  Target (issue 4): 10 M samples in <= 3 s.
2. The peer, toppra (TOPP-RA), measured in the same run on the same kind of
   work: a smooth path (3 turns of a 30 mm circle) given to both as joint
   positions on a grid; time per grid point of each and their ratio.  toppra
   solves a small LP per grid point (and handles constraints we do not:
   general linear ones); we solve closed-form passes.  It is what a user
   would otherwise reach for.

Kinematics (``evaluate``) and densify run before the clock starts.  Medians of
``--repeat`` runs of wall-clock time and of CPU time (user + system of this
process, ``resource.getrusage``: on a shared machine the wall clock also counts
other jobs' turns, CPU time does not); per-sample figures, toppra's time per
grid point measured in the same run, the ratio of the two, the load average
at each measurement and the peak resident set size.  Every stage of the law
works in cache-sized chunks (32 k samples), so only the results and the
iterates are full length; glibc's mmap threshold still decides whether those
are fresh pages on every call::

    python bench/bench_timing.py [--samples 1000000 10000000] [--repeat 3]
    MALLOC_MMAP_THRESHOLD_=4294967296 MALLOC_TRIM_THRESHOLD_=4294967296 \
        python bench/bench_timing.py
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import time
from dataclasses import replace

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def _cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def median_time(fn, repeat):
    """Median wall and CPU seconds of ``repeat`` calls, the last result and the load average."""
    wall, cpu = [], []
    for _ in range(repeat):
        c0, t0 = _cpu(), time.perf_counter()
        out = fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(_cpu() - c0)
    return statistics.median(wall), statistics.median(cpu), out, os.getloadavg()[0]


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


def bench_plan(sizes, repeat):
    from orthopost.machine import default_machine
    from orthopost.timing import plan

    m = default_machine()
    print("plan(mode='safe'): constraints, passes, times, FD verification, per-block results")
    print(f"{'samples':>12} {'segments':>9} {'wall s':>8} {'cpu s':>8} {'ns/sample':>10}"
          f" {'cpu ns/s.':>10} {'cycle s':>9} {'load':>5} {'peak RSS':>9} {'<= 3 s':>7}")
    rows = []
    for n in sizes:
        tp, samples, joints = hsm_inputs(n, m)
        wall, cpu, p, load = median_time(lambda: plan(tp, samples, joints, m, mode="safe"), repeat)
        k = len(samples)
        target = ("-" if k < 9.5e6 else
                  "yes" if wall <= 3.0 else "cpu" if cpu <= 3.0 else "no")
        print(f"{k:>12,} {len(tp):>9,} {wall:>8.3f} {cpu:>8.3f} {wall / k * 1e9:>10.0f}"
              f" {cpu / k * 1e9:>10.0f} {p.cycle_time:>9.1f} {load:>5.1f}"
              f" {peak_rss_mb():>7.0f} MB {target:>7}")
        bad = [d for d in p.diagnostics if d.code == "PT002"]
        if bad:
            print(f"  verification failures: {len(bad)} (first: {bad[0].format()})")
        rows.append((k, wall, cpu))
        del tp, samples, joints, p
    return rows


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

    t_toppra, c_toppra, traj, load_t = median_time(run_toppra, repeat)
    t_ours, c_ours, p, load_o = median_time(lambda: plan(tp, samples, joints, m, mode="safe"),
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
    args = ap.parse_args()
    rows = bench_plan(args.samples, args.repeat)
    wall_pt, cpu_pt = bench_toppra(args.repeat)
    print()
    print("toppra's time per grid point (smooth path) against orthopost's per sample (HSM):")
    for k, wall, cpu in rows:
        print(f"  {k:>12,} samples: {wall_pt / (wall / k):.1f}x wall, {cpu_pt / (cpu / k):.1f}x cpu")
    print(f"peak RSS {peak_rss_mb():.0f} MB")


if __name__ == "__main__":
    main()
