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
``--repeat`` runs; timings are wall clock: on a shared machine run it twice and
trust the lower medians.  Each numpy pass over 10 M samples allocates 80-240 MB,
which glibc maps and unmaps every time (page faults); with its mmap threshold
raised the same law runs about twice as fast::

    python bench/bench_timing.py [--samples 1000000 10000000] [--repeat 3]
    MALLOC_MMAP_THRESHOLD_=4294967296 MALLOC_TRIM_THRESHOLD_=4294967296 \
        python bench/bench_timing.py
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from dataclasses import replace

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def median_time(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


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
    print(f"{'samples':>12} {'segments':>9} {'median s':>9} {'ns/sample':>10} {'M samples/s':>12}"
          f" {'cycle s':>9} {'target':>8}")
    for n in sizes:
        tp, samples, joints = hsm_inputs(n, m)
        secs, p = median_time(lambda: plan(tp, samples, joints, m, mode="safe"), repeat)
        k = len(samples)
        target = "ok" if k < 9.5e6 or secs <= 3.0 else "MISSED"
        print(f"{k:>12,} {len(tp):>9,} {secs:>9.3f} {secs / k * 1e9:>10.0f} {k / secs / 1e6:>12.2f}"
              f" {p.cycle_time:>9.1f} {target if k >= 9.5e6 else '-':>8}")
        bad = [d for d in p.diagnostics if d.code == "PT002"]
        if bad:
            print(f"  verification failures: {len(bad)} (first: {bad[0].format()})")
        del tp, samples, joints, p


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

    t_toppra, traj = median_time(run_toppra, repeat)
    t_ours, p = median_time(lambda: plan(tp, samples, joints, m, mode="safe"), max(repeat, 5))
    print()
    from importlib.metadata import version

    print(f"peer: toppra {version('toppra')} on a smooth path "
          f"(3 turns, r = 30 mm), {n} grid points")
    print(f"{'':>10} {'median s':>10} {'us/point':>10} {'cycle s':>9}")
    print(f"{'toppra':>10} {t_toppra:>10.4f} {t_toppra / n * 1e6:>10.2f} {traj.duration:>9.4f}")
    print(f"{'orthopost':>10} {t_ours:>10.4f} {t_ours / n * 1e6:>10.2f} {p.cycle_time:>9.4f}")
    print(f"ratio toppra / orthopost time per grid point: {t_toppra / t_ours:.1f}x; "
          f"cycle times differ by {(p.cycle_time / traj.duration - 1) * 100:+.2f} %")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    tuned = os.environ.get("MALLOC_MMAP_THRESHOLD_")
    print(f"glibc MALLOC_MMAP_THRESHOLD_={tuned or 'default'}; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    ap.add_argument("--samples", type=int, nargs="+", default=[1_000_000, 10_000_000])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    bench_plan(args.samples, args.repeat)
    bench_toppra(args.repeat)


if __name__ == "__main__":
    main()
