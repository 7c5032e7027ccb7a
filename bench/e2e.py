"""End-to-end benchmark (issue 6): `orthopost post` with every check and output, and batches.

Figures printed, each run in a fresh process (wall s, CPU s = user + system of the process
and the workers it waited for, peak RSS, the 1-minute load average when it started), medians
of --repeat runs:

  compile   numba's first-run compile time: `orthopost post` of --compile-lines lines with an
            empty NUMBA_CACHE_DIR (cold: every kernel compiles) against the same run with a
            warmed cache (warm), in alternating pairs; compile time = cold - warm.  Every other
            figure runs with a cache directory of its own (--cache/numba) warmed by untimed
            runs of the same commands on a short program first, so compile time is excluded
            from them.  (numba recompiles a kernel whose source file changed: editing the
            code during a run shows up as compile time in the figures.)
  post      a generated --lines (1 M) line HSM program (~12.5 M samples at --max-step 0.1 mm):
            `orthopost post` with its checks (every check `post` runs: no fixtures, so no
            collision check), the joint-space program, the MCAP trace at the CLI's default
            trace rate and the JSON report.  Targets: <= 10 s wall, <= 1.5 GB peak RSS.
            With --big also the 10x program (--big-repeat runs) and the ratios to the 1 M
            run (targets: time <= 11x, peak RSS within 20 %).
  batch     `orthopost batch` of 16 files of --batch-lines lines on 1 and on 2 workers (runs
            alternating), and the speed-up (target >= 1.7x on this 2-core machine), beside
            the machine's parallel capacity measured before each pair (two busy Python loops
            at once against one: 2.0 on an idle 2-core machine, less when other work holds
            a core), the most 2 workers could gain at that moment.
  memory    bounded memory: peak RSS and CPU time of `orthopost check` (streamed), of a
            streamed `post` (orthopost.post(stream=True), every output) and of the whole-file
            check on programs of --mem-lines and 4x as many lines, and the ratios 4x / 1x
            (streamed: near 1; whole-file: grows with the program).

Peak RSS of a post or check run is its own VmHWM (read in the process as it exits; the
wait4 ru_maxrss of a child can include its parent's RSS at the fork); a batch's is the
largest ru_maxrss of its process tree (the workers included).

The HSM programs come from bench/gen_hsm.py (written in pieces by gen_hsm.write, in a
child process: a 10 M-line program never sits in memory); they wander slightly outside the
prescribed workspace (stroke / conditioning errors on a few lines), so the program is posted
with --force: every stage still runs in full.

Usage:  python bench/e2e.py [--sections compile,post,batch] [--lines 1000000] [--big]
                            [--repeat 3] [--batch-lines 50000] [--memory-only]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

#: runs ``python -m orthopost ARGS...`` and writes its VmHWM (kB) to the file named by the
#: first argument as it exits (SystemExit included)
_CLI = """
import runpy, sys
hwm_path = sys.argv.pop(1)
sys.argv[0] = "orthopost"
try:
    runpy.run_module("orthopost", run_name="__main__", alter_sys=True)
finally:
    with open("/proc/self/status") as f:
        hwm = next(int(l.split()[1]) for l in f if l.startswith("VmHWM:"))
    with open(hwm_path, "w") as f:
        f.write(str(hwm))
"""

_API = """
import sys, orthopost
hwm_path, src, out, how = sys.argv[1:5]
step = float(sys.argv[5])
if how == "post":
    orthopost.post(src, out + "/j.ngc", trace=out + "/t.mcap", report=out + "/r.json",
                   force=True, stream=True, max_step=step)
else:
    orthopost.check(src, stream=how == "stream", max_step=step)
with open("/proc/self/status") as f:
    hwm = next(int(l.split()[1]) for l in f if l.startswith("VmHWM:"))
with open(hwm_path, "w") as f:
    f.write(str(hwm))
"""


@dataclass(frozen=True)
class Run:
    wall: float  # s
    cpu: float  # s, user + system, the process and its waited-for children
    rss: float  # MB: VmHWM of the process, or the tree's largest ru_maxrss
    code: int  # exit code
    load: float  # 1-minute load average when the run started


def timed(cmd: list[str], env: dict | None = None, hwm: Path | None = None) -> Run:
    """Run ``cmd`` (stdout and stderr discarded) and measure it; ``hwm``: the file the
    command writes its VmHWM (kB) into, else the peak RSS is wait4's ru_maxrss."""
    load = os.getloadavg()[0]
    if hwm is not None:
        hwm.unlink(missing_ok=True)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    rss = usage.ru_maxrss / 1024.0
    if hwm is not None:
        try:
            rss = int(hwm.read_text()) / 1024.0
        except (OSError, ValueError):
            rss = float("nan")
    return Run(wall, usage.ru_utime + usage.ru_stime, rss, os.waitstatus_to_exitcode(status), load)


def median(runs: list[Run]) -> Run:
    """The median of each figure over ``runs`` (exit code: the largest)."""
    return Run(statistics.median(r.wall for r in runs), statistics.median(r.cpu for r in runs),
               statistics.median(r.rss for r in runs), max(r.code for r in runs),
               statistics.median(r.load for r in runs))


def show(r: Run) -> str:
    return (f"{r.wall:.2f} s wall, {r.cpu:.2f} s CPU, peak RSS {r.rss:,.0f} MB, "
            f"load {r.load:.1f}, exit {r.code}")


def program(folder: Path, lines: int, seed: int = 0) -> Path:
    """A gen_hsm program of ``lines`` lines (cached), written by a child process in pieces."""
    path = folder / f"hsm-{lines}-{seed}.ngc"
    if not path.exists():
        tmp = path.with_suffix(".tmp")
        subprocess.run([sys.executable, str(HERE / "gen_hsm.py"), str(lines), str(tmp),
                        "--seed", str(seed)], check=True)
        tmp.replace(path)
    return path


def small(a) -> Path:
    """The short program of the untimed warm-up runs."""
    return program(a.cache, min(a.compile_lines, 2_000))


def cli(out: Path, *args: str) -> list[str]:
    """``python -m orthopost ARGS`` writing its VmHWM to ``out/hwm``."""
    return [sys.executable, "-c", _CLI, str(out / "hwm"), *args]


def post_args(src: Path, out: Path, max_step: float) -> list[str]:
    return ["post", str(src), "-o", str(out / "joints.ngc"), "--trace", str(out / "trace.mcap"),
            "--json", str(out / "report.json"), "--max-step", str(max_step), "--force", "-q"]


def environment(numba_cache: Path) -> dict:
    env = dict(os.environ)
    env["NUMBA_CACHE_DIR"] = str(numba_cache)
    return env


def default_trace_rate() -> float:
    """The `orthopost post --trace-rate` default in force (asked of the CLI itself)."""
    code = ("from orthopost.cli.post import command\n"
            "print(next(p.default for p in command.params if p.name == 'trace_rate'))")
    return float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                check=True).stdout)


def samples_of(report: Path) -> int:
    try:
        return json.loads(report.read_text())["files"][0]["samples"]
    except (OSError, ValueError, KeyError, IndexError):
        return -1


# -- sections ---------------------------------------------------------------------------------

def compile_time(a, out: Path, env: dict) -> None:
    """numba's first-run compile: cold (empty cache) against warm, alternating pairs."""
    src = program(a.cache, a.compile_lines)
    cmd = cli(out, *post_args(src, out, a.max_step))
    cold, warm = [], []
    for _ in range(a.repeat):
        with tempfile.TemporaryDirectory(prefix="numba-cold-") as empty:
            cold.append(timed(cmd, env=environment(Path(empty)), hwm=out / "hwm"))
        warm.append(timed(cmd, env=env, hwm=out / "hwm"))
    c, w = median(cold), median(warm)
    print(f"numba compile ({a.compile_lines:,}-line post, {a.repeat} pairs): "
          f"cold cache {show(c)}")
    print(f"  warm cache {show(w)}")
    print(f"  first-run compile time: {c.wall - w.wall:.2f} s wall, {c.cpu - w.cpu:.2f} s CPU "
          f"(excluded from the figures below: they run with a warmed cache)")


def post(a, out: Path, env: dict) -> None:
    rate = default_trace_rate()
    src = program(a.cache, a.lines)
    cmd = cli(out, *post_args(src, out, a.max_step))
    one = median([timed(cmd, env=env, hwm=out / "hwm") for _ in range(a.repeat)])
    samples = samples_of(out / "report.json")
    print(f"post {a.lines:,} lines ({samples:,} samples at {a.max_step} mm; every output, "
          f"trace at the default {rate:g} Hz), median of {a.repeat}: {show(one)}")
    print(f"  targets <= 10 s wall: {'met' if one.wall <= 10 else 'NOT met'}; "
          f"<= 1536 MB: {'met' if one.rss <= 1536 else 'NOT met'}")
    if a.big:
        big = program(a.cache, 10 * a.lines)
        cmd = cli(out, *post_args(big, out, a.max_step))
        ten = median([timed(cmd, env=env, hwm=out / "hwm") for _ in range(a.big_repeat)])
        print(f"post {10 * a.lines:,} lines ({samples_of(out / 'report.json'):,} samples), "
              f"median of {a.big_repeat}: {show(ten)}")
        print(f"  ratios 10x lines: time {ten.wall / one.wall:.2f}x wall, "
              f"{ten.cpu / one.cpu:.2f}x CPU (target <= 11x); RSS {ten.rss / one.rss:.2f}x "
              f"(target <= 1.20x)")


def warm(cmds: list[list[str]], env: dict) -> None:
    """Run each command once, untimed, so that the kernels its code path compiles are in the
    benchmark's numba cache before the timed runs."""
    for cmd in cmds:
        subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


_SPIN = "x = 0\nfor i in range(20_000_000):\n    x += i\n"


def capacity() -> float:
    """How many CPUs this machine gives right now: the throughput of two busy loops run at
    once over one run alone (2.0 on an idle 2-core machine; less when others use a core)."""
    cmd = [sys.executable, "-c", _SPIN]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    one = time.perf_counter() - t0
    t0 = time.perf_counter()
    procs = [subprocess.Popen(cmd) for _ in range(2)]
    for p in procs:
        p.wait()
    two = time.perf_counter() - t0
    return 2.0 * one / two


def batch(a, out: Path, env: dict) -> None:
    files = [program(a.cache, a.batch_lines, seed) for seed in range(16)]
    cmd = [sys.executable, "-m", "orthopost", "batch", *map(str, files), "-q"]
    warm([[sys.executable, "-m", "orthopost", "batch", str(small(a)), "-q", "-j", "1"]], env)
    runs = {"1": [], "2": []}
    cpus = []
    for _ in range(a.repeat):  # alternating, so that a change of the machine's load hits both
        cpus.append(capacity())
        for jobs in ("1", "2"):
            runs[jobs].append(timed(cmd + ["-j", jobs], env=env))
    cpus.append(capacity())
    one, two = median(runs["1"]), median(runs["2"])
    print(f"batch 16 x {a.batch_lines:,} lines, median of {a.repeat}: 1 worker {show(one)}")
    print(f"  2 workers {show(two)}")
    print(f"  speed-up {one.wall / two.wall:.2f}x wall (target >= 1.7x) on {os.cpu_count()} "
          f"cores; CPU 2 / 1 workers {two.cpu / one.cpu:.2f}x")
    print(f"  the machine's parallel capacity in the same run (two busy loops against one, "
          f"before each pair and at the end): {', '.join(f'{c:.2f}' for c in cpus)}x, median "
          f"{statistics.median(cpus):.2f}x (2.00x idle; a rough bound on what 2 workers can gain "
          f"at that moment: the load changes by the second)")


def memory(a, out: Path, env: dict) -> None:
    """Peak RSS of streamed check / post against the whole-file check, at two lengths."""
    def commands(src: Path):
        check = cli(out, "check", str(src), "--max-step", str(a.max_step), "--no-margin", "-q")
        api = [sys.executable, "-c", _API, str(out / "hwm"), str(src), str(out)]
        return (("check, streamed (CLI, --no-margin)", check),
                ("check, whole-file (api, stream=False)", api + ["whole", str(a.max_step)]),
                ("post, streamed (api, every output)", api + ["post", str(a.max_step)]))

    warm([cmd for _, cmd in commands(small(a))], env)
    rows = {}
    for lines in (a.mem_lines, 4 * a.mem_lines):
        for name, cmd in commands(program(a.cache, lines)):
            rows.setdefault(name, []).append((lines, timed(cmd, env=env, hwm=out / "hwm")))
    for name, ((l1, r1), (l4, r4)) in rows.items():
        print(f"{name}: {l1:,} lines {r1.cpu:.2f} s CPU {r1.rss:,.0f} MB; {l4:,} lines "
              f"{r4.cpu:.2f} s CPU {r4.rss:,.0f} MB; 4x lines -> RSS x{r4.rss / r1.rss:.2f}, "
              f"CPU x{r4.cpu / r1.cpu:.2f} (exit {r1.code}, {r4.code}; load {r1.load:.1f})")


SECTIONS = {"compile": compile_time, "post": post, "batch": batch, "memory": memory}


def revision() -> str:
    try:
        rev = subprocess.run(["git", "-C", str(ROOT), "describe", "--always", "--dirty"],
                             capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        rev = "?"
    return rev


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sections", default="compile,post,batch",
                    help=f"comma-separated, of {','.join(SECTIONS)} (default: compile,post,batch)")
    ap.add_argument("--lines", type=int, default=1_000_000)
    ap.add_argument("--big", action="store_true", help="also post a program 10x longer")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--big-repeat", type=int, default=1)
    ap.add_argument("--max-step", type=float, default=0.1)
    ap.add_argument("--batch-lines", type=int, default=50_000)
    ap.add_argument("--compile-lines", type=int, default=20_000)
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "orthopost-bench",
                    help="folder of the generated programs and of the warmed numba cache")
    ap.add_argument("--mem-lines", type=int, default=100_000,
                    help="shorter program of the bounded-memory figures (the other is 4x)")
    ap.add_argument("--memory-only", action="store_true", help="only the memory section")
    a = ap.parse_args()
    sections = ["memory"] if a.memory_only else [s.strip() for s in a.sections.split(",") if s.strip()]
    unknown = set(sections) - set(SECTIONS)
    if unknown:
        ap.error(f"unknown section(s): {', '.join(sorted(unknown))}")
    a.cache.mkdir(parents=True, exist_ok=True)
    print(f"orthopost {revision()}, {os.cpu_count()} cores, load average "
          f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}, sections {','.join(sections)}")
    numba_cache = a.cache / "numba"
    env = environment(numba_cache)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        # warm the benchmark's own numba cache (untimed): the figures exclude compile time
        warm([cli(out, *post_args(small(a), out, a.max_step))], env)
        for name in sections:
            SECTIONS[name](a, out, env)
            for f in out.iterdir():  # the 1 M-line trace is GBs: do not keep it around
                if f.is_dir():
                    shutil.rmtree(f)
                else:
                    f.unlink()


if __name__ == "__main__":
    main()
