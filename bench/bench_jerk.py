"""Benchmark: the jerk-limited time law against the acceleration law, in the same run.

On CAM-style HSM output (bench/gen_hsm.py, with the real-CAM header: G64 P0.01,
tool changes) densified at ``--step``, ``plan(..., mode="safe")`` is timed with
and without ``jerk=True`` (verification included; densify and kinematics run
before the clock).  Printed: medians of ``--repeat`` runs of CPU time
(``time.process_time``; the machine is shared, so CPU time, not wall clock),
the ratio jerk / acceleration law, both cycle times and their ratio, the peak
jerk utilisation and the load average; and both laws of the numpy time law the
compiled kernels replaced (read from git by bench/_timing_baseline.py) on the same
inputs, with the speed-up and whether the plans are the same to the last bit::

    python bench/bench_jerk.py [--lines 20000] [--step 0.5] [--repeat 3] [--no-baseline]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import tempfile
import time
from pathlib import Path


def _gen_hsm():
    spec = importlib.util.spec_from_file_location("gen_hsm", Path(__file__).with_name("gen_hsm.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=20000)
    ap.add_argument("--step", type=float, default=0.5, help="densify step, mm")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-baseline", action="store_true",
                    help="do not measure the numpy law (from git) beside the compiled one")
    args = ap.parse_args()

    from orthopost.densify import densify
    from orthopost.gcode import GcodeOptions, read_program
    from orthopost.kinematics import evaluate
    from orthopost.machine import default_machine
    from orthopost.timing import plan

    g = _gen_hsm()
    with tempfile.TemporaryDirectory() as d:
        table = os.path.join(d, "tools.tbl")
        Path(table).write_text(g.tool_table())
        tp = read_program("hsm.ngc", GcodeOptions(tool_table=table),
                          text=g.generate(args.lines, seed=3, header=True))
    m = default_machine()
    samples = densify(tp, args.step)
    joints = evaluate(samples, m)
    print(f"{args.lines} lines, {len(tp)} segments, {len(samples)} samples at {args.step} mm")
    laws = [("", plan)]
    if not args.no_baseline:
        import sys

        sys.path.insert(0, str(Path(__file__).parent))
        from _timing_baseline import NUMPY_LAW, load

        laws.append(("numpy ", load(NUMPY_LAW).plan))
    result = {}
    for label, fn in laws:
        fn(tp, samples, joints, m, jerk=True)  # compiled (or loaded) before the clock
        for jerk in (False, True):
            cpu = []
            for _ in range(args.repeat):
                t0 = time.process_time()
                p = fn(tp, samples, joints, m, jerk=jerk)
                cpu.append(time.process_time() - t0)
            result[label, jerk] = (statistics.median(cpu), p)
            name = label + ("jerk-limited" if jerk else "acceleration")
            errors = sorted({d.code for d in p.diagnostics if d.severity >= 2})
            c = result[label, jerk][0]
            print(f"  {name:<19} CPU median {c:.3f} s ({c / len(samples) * 1e6:.2f}"
                  f" us/sample), cycle {p.cycle_time:.2f} s, peak jerk / limit "
                  f"{float(p.utilisation.jerk.max()):.3f}, errors {errors or 'none'}, "
                  f"load {os.getloadavg()[0]:.1f}")
    (c0, p0), (c1, p1) = result["", False], result["", True]
    print(f"  ratio jerk / acceleration law: CPU {c1 / c0:.2f}x, cycle time {p1.cycle_time / p0.cycle_time:.3f}x")
    if len(laws) > 1:
        import numpy as np

        for jerk in (False, True):
            (cn, pn), (co, po) = result["", jerk], result["numpy ", jerk]
            same = all(np.array_equal(getattr(pn, f), getattr(po, f), equal_nan=True)
                       for f in ("t", "speed", "rho_dot", "rho_ddot", "seg_time", "limiting"))
            print(f"  {'jerk-limited' if jerk else 'acceleration'} law: the numpy law takes "
                  f"{co / cn:.2f}x the CPU; plans {'bit-identical' if same else 'DIFFERENT'}")


if __name__ == "__main__":
    main()
