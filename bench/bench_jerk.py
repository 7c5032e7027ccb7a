"""Benchmark: the jerk-limited time law against the acceleration law, in the same run.

On CAM-style HSM output (bench/gen_hsm.py, with the real-CAM header: G64 P0.01,
tool changes) densified at ``--step``, ``plan(..., mode="safe")`` is timed with
and without ``jerk=True`` (verification included; densify and kinematics run
before the clock).  Printed: medians of ``--repeat`` runs of CPU time
(``time.process_time``; the machine is shared, so CPU time, not wall clock),
the ratio jerk / acceleration law, both cycle times and their ratio, the peak
jerk utilisation and the load average::

    python bench/bench_jerk.py [--lines 20000] [--step 0.5] [--repeat 3]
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
    result = {}
    for jerk in (False, True):
        cpu = []
        for _ in range(args.repeat):
            t0 = time.process_time()
            p = plan(tp, samples, joints, m, jerk=jerk)
            cpu.append(time.process_time() - t0)
        result[jerk] = (statistics.median(cpu), p)
        name = "jerk-limited" if jerk else "acceleration"
        errors = sorted({d.code for d in p.diagnostics if d.severity >= 2})
        print(f"  {name:<13} CPU median {result[jerk][0]:.3f} s ({result[jerk][0] / len(samples) * 1e6:.2f}"
              f" us/sample), cycle {p.cycle_time:.2f} s, peak jerk / limit "
              f"{float(p.utilisation.jerk.max()):.3f}, errors {errors or 'none'}, "
              f"load {os.getloadavg()[0]:.1f}")
    (c0, p0), (c1, p1) = result[False], result[True]
    print(f"  ratio jerk / acceleration law: CPU {c1 / c0:.2f}x, cycle time {p1.cycle_time / p0.cycle_time:.3f}x")


if __name__ == "__main__":
    main()
