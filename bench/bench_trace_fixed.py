"""The trace's fixed cost: CPU-s of ``orthopost post`` with and without ``--trace``.

Runs each command as a child process and takes its CPU time (user + system, all
threads) from ``getrusage(RUSAGE_CHILDREN)``; prints medians and the extra CPU a
trace costs, for this checkout and for another one (a git worktree of the old
code) measured in the same run, interleaved::

    git worktree add --detach /tmp/old HEAD~1
    python bench/bench_trace_fixed.py --base /tmp/old -n 5 samples/programs/pocket.ngc big.ngc

A checkout runs with its own directory first on ``sys.path`` (``python -m orthopost``
from there), so its numba cache must be warm: one untimed run of each command first.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def cpu(cmd, cwd) -> float:
    env = dict(os.environ, PYTHONPATH=cwd)
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.run(cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                       check=False)
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode not in (0, 1):  # 1: the program has errors (still a full post)
        raise SystemExit(f"{cmd}: exit {p.returncode}\n{p.stderr.decode()[-2000:]}")
    return (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("programs", nargs="+")
    ap.add_argument("--base", help="another checkout to measure in the same run")
    ap.add_argument("-n", type=int, default=5, help="runs per command (median)")
    ap.add_argument("--encoding", default="protobuf")
    a = ap.parse_args(argv)
    trees = [("this", ROOT)] + ([("base", os.path.abspath(a.base))] if a.base else [])
    out = tempfile.mkdtemp(prefix="bench_trace_fixed_")
    print(f"load average at start: {os.getloadavg()}")
    for prog in a.programs:
        prog = os.path.abspath(prog)
        cmds = {}
        for tree, root in trees:
            base = [sys.executable, "-m", "orthopost", "post", prog, "-o", f"{out}/{tree}.ngc",
                    "--json", f"{out}/{tree}.json"]
            cmds[(tree, "no trace")] = (base, root)
            cmds[(tree, "trace")] = (base + ["--trace", f"{out}/{tree}.mcap", "--trace-encoding", a.encoding], root)
        for cmd, root in cmds.values():  # warm-up (numba cache, page cache)
            cpu(cmd, root)
        times = {k: [] for k in cmds}
        for _ in range(a.n):
            for k, (cmd, root) in cmds.items():
                times[k].append(cpu(cmd, root))
        print(f"\n{os.path.basename(prog)} (median of {a.n}, CPU-s; load now {os.getloadavg()[0]:.2f})")
        med = {k: statistics.median(v) for k, v in times.items()}
        for tree, _ in trees:
            extra = med[(tree, "trace")] - med[(tree, "no trace")]
            print(f"  {tree:5s} no trace {med[(tree, 'no trace')]:6.2f}  trace {med[(tree, 'trace')]:6.2f}"
                  f"  extra {extra:+6.2f}   (runs: no trace {' '.join(f'{x:.2f}' for x in times[(tree, 'no trace')])};"
                  f" trace {' '.join(f'{x:.2f}' for x in times[(tree, 'trace')])})")
        if a.base:
            e_this = med[("this", "trace")] - med[("this", "no trace")]
            e_base = med[("base", "trace")] - med[("base", "no trace")]
            print(f"  trace's extra CPU, this / base: {e_this / e_base:.2f}"
                  f"; post with trace, this / base: {med[('this', 'trace')] / med[('base', 'trace')]:.2f}")
        if a.base and os.path.exists(f"{out}/this.mcap"):
            with open(f"{out}/this.mcap", "rb") as f, open(f"{out}/base.mcap", "rb") as g:
                same = f.read() == g.read()
            print(f"  traces byte-identical: {same}")


if __name__ == "__main__":
    main()
