"""Whole-command figures of ``orthopost`` against a baseline checkout, in the same run.

Runs ``python -m orthopost ARGS...`` in this checkout and in each ``--against`` folder
(a git worktree of another commit: ``git worktree add --detach /tmp/base <commit>``),
alternating, and prints per folder the median wall time, CPU seconds of all threads
(user + system, from ``wait4``), the peak resident size, and the ratios against the
first folder given.  The first run in a fresh worktree compiles its numba kernels:
``--warm`` runs each once first, untimed.

Examples::

    python bench/bench_cli.py --against /tmp/base --warm -n 5 -- check samples/programs/pocket.ngc
    python bench/bench_cli.py --against /tmp/base -n 3 -- post /tmp/h1m.ngc -o /tmp/j.ngc \\
        --trace /tmp/t.mcap --json /tmp/r.json --max-step 0.1 --force
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def one(tree: Path, args: list[str]) -> tuple[float, float, float, int]:
    """(wall s, CPU s, peak RSS MB, exit code) of one command run in ``tree``."""
    t0 = time.perf_counter()
    p = subprocess.Popen([sys.executable, "-m", "orthopost", *args], cwd=tree,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, ru = os.wait4(p.pid, 0)
    return (time.perf_counter() - t0, ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024.0,
            os.waitstatus_to_exitcode(status))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--against", action="append", default=[], type=Path,
                    help="baseline checkout (repeatable); ratios are against the first")
    ap.add_argument("-n", type=int, default=3, help="runs per folder (medians)")
    ap.add_argument("--warm", action="store_true", help="one untimed run per folder first")
    ap.add_argument("args", nargs=argparse.REMAINDER, help="-- then orthopost's arguments")
    opts = ap.parse_args()
    args = opts.args[1:] if opts.args[:1] == ["--"] else opts.args
    trees = [*opts.against, ROOT]
    if opts.warm:
        for t in trees:
            one(t, args)
    runs: dict = {t: [] for t in trees}
    for _ in range(opts.n):
        for t in trees:
            runs[t].append(one(t, args))
    with open("/proc/loadavg") as f:
        load = f.read().split()[0]
    print(f"orthopost {' '.join(args)}   ({opts.n} runs each, load {load})")
    base = None
    for t, r in runs.items():
        wall = statistics.median(x[0] for x in r)
        cpu = statistics.median(x[1] for x in r)
        rss = max(x[2] for x in r)
        base = base or (wall, cpu, rss)
        print(f"  {str(t):32s} wall {wall:7.2f} s  CPU {cpu:7.2f} s  RSS {rss:6.0f} MB  "
              f"exit {r[0][3]}   x{wall / base[0]:.2f} wall, x{cpu / base[1]:.2f} CPU, "
              f"x{rss / base[2]:.2f} RSS")


if __name__ == "__main__":
    main()
