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
  post      a generated --lines (1 M) line HSM program (~12.3 M samples at --max-step 0.1 mm):
            `orthopost post` with its checks (every check `post` runs: no fixtures, so no
            collision check), the joint-space program, the MCAP trace at the CLI's default
            trace rate and the JSON report.  Targets: <= 10 s wall, <= 1.5 GB peak RSS.
            Beside each post run (unless --no-split): the same post without --trace, the
            `check --no-margin` of the program and a check of a 20-line program, for the
            CPU split: start-up, the chain every output shares (check less start-up), the
            joint-space program and report (post without trace less check), the trace
            (post less post without trace), in CPU-s, shares and us per sample.
            With --big also the 10x program (--big-repeat runs) and the ratios to the 1 M
            run (targets: time <= 11x, peak RSS within 20 %).
  batch     `orthopost batch` of 16 files of --batch-lines lines on 1 and on 2 workers (runs
            alternating), the speed-up of each pair (target >= 1.7x on this 2-core machine)
            beside the machine's parallel capacity in that pair (two busy Python loops at
            once against one, measured before and after each pair: 2.0 on an idle 2-core
            machine, less when other work holds a core; the most 2 workers could gain then),
            and their ratio (how much of the available parallelism the batch used).  With
            --batch-baseline REV the batch of orthopost/batch.py and orthopost/cli/batch.py
            at REV too (the rest of the code today's), alternating.
            Then (unless --no-breakdown) one probe run on 1 and on 2 workers
            (bench/_batch_probe.py): the fork server's start and CPU (when the workers are
            forked from one), per worker its start-up (wall, CPU), its files' wall and
            CPU time, the gaps between files, its idle time at the end, and the parent's
            CPU and its wait between the last file and the end.
  memory    bounded memory: peak RSS and CPU time of `orthopost check` (streamed), of a
            streamed `post` (orthopost.post(stream=True), every output) and of the whole-file
            check on programs of --mem-lines and 4x as many lines, and the ratios 4x / 1x
            (streamed: near 1; whole-file: grows with the program).

Peak RSS of a post or check run is its own VmHWM (read in the process as it exits; the
wait4 ru_maxrss of a child can include its parent's RSS at the fork); a batch's is the
largest ru_maxrss of its process tree (the workers included).

The HSM programs come from bench/gen_hsm.py (written in pieces by gen_hsm.write, in a
child process: a 10 M-line program never sits in memory; cached in --cache under a hash of
the generator, so a changed generator writes them anew).  They stay inside the default
machine's error-free workspace (every check passes: exit 0); the post still runs with
--force, so that a change that makes a check fail cannot cut a figure short.

Every timed run has numba's cache and Python's bytecode cache in --cache, warmed first
(the sandbox's PYTHONDONTWRITEBYTECODE=1 is dropped for them: an installed orthopost has
its .pyc files).

Usage:  python bench/e2e.py [--sections compile,post,batch] [--lines 1000000] [--big]
                            [--repeat 3] [--batch-lines 50000] [--batch-baseline REV]
                            [--no-split] [--no-breakdown] [--memory-only]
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
#: first argument as it exits: an atexit hook, since the console entry ends with os._exit
#: after running them (orthopost/_entry.py)
_CLI = """
import atexit, runpy, sys
hwm_path = sys.argv.pop(1)
sys.argv[0] = "orthopost"

def hwm():
    with open("/proc/self/status") as f:
        kb = next(int(l.split()[1]) for l in f if l.startswith("VmHWM:"))
    with open(hwm_path, "w") as f:
        f.write(str(kb))

atexit.register(hwm)
runpy.run_module("orthopost", run_name="__main__", alter_sys=True)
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


def generator_key() -> str:
    """A short hash of bench/gen_hsm.py: cached programs of another version are not reused."""
    import hashlib

    return hashlib.sha256((HERE / "gen_hsm.py").read_bytes()).hexdigest()[:8]


def program(folder: Path, lines: int, seed: int = 0) -> Path:
    """A gen_hsm program of ``lines`` lines (cached per version of the generator), written
    by a child process in pieces."""
    path = folder / f"hsm-{lines}-{seed}-{generator_key()}.ngc"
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


def post_args(src: Path, out: Path, max_step: float, trace: bool = True) -> list[str]:
    return ["post", str(src), "-o", str(out / "joints.ngc"),
            *(["--trace", str(out / "trace.mcap")] if trace else []),
            "--json", str(out / "report.json"), "--max-step", str(max_step), "--force", "-q"]


def environment(numba_cache: Path) -> dict:
    """The timed runs' environment: numba's cache and Python's bytecode cache in the
    benchmark's folder (warmed by untimed runs), as an installed orthopost has them
    (``PYTHONDONTWRITEBYTECODE`` is dropped: with it and no .pyc every process compiles
    orthopost's ~60 modules again, ~0.1 CPU-s)."""
    env = dict(os.environ)
    env["NUMBA_CACHE_DIR"] = str(numba_cache)
    env["PYTHONPYCACHEPREFIX"] = str(numba_cache.parent / "pycache")
    env.pop("PYTHONDONTWRITEBYTECODE", None)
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
    # the CPU split: the same program without the trace, its check alone (the chain every
    # output shares) and the start-up (a check of a 20-line program), run beside each post
    parts = {"post": cmd,
             "no trace": cli(out, *post_args(src, out, a.max_step, trace=False)),
             "check": cli(out, "check", str(src), "--max-step", str(a.max_step), "--no-margin", "-q"),
             "start-up": cli(out, "check", str(ROOT / "samples" / "programs" / "pocket.ngc"),
                             "--no-margin", "-q")}
    if not a.split:
        parts = {"post": cmd}
    warm([c for name, c in parts.items() if name == "start-up"], env)
    runs: dict = {name: [] for name in parts}
    samples = -1
    for _ in range(a.repeat):
        for name, c in parts.items():
            runs[name].append(timed(c, env=env, hwm=out / "hwm"))
            if name == "post":
                samples = samples_of(out / "report.json")
    one = median(runs["post"])
    print(f"post {a.lines:,} lines ({samples:,} samples at {a.max_step} mm; every output, "
          f"trace at the default {rate:g} Hz), median of {a.repeat}: {show(one)}")
    print(f"  targets <= 10 s wall: {'met' if one.wall <= 10 else 'NOT met'}; "
          f"<= 1536 MB: {'met' if one.rss <= 1536 else 'unknown' if one.rss != one.rss else 'NOT met'}")
    if a.split:
        m = {name: median(r) for name, r in runs.items()}
        for name in ("no trace", "check", "start-up"):
            print(f"  {name:>8}: {show(m[name])}")
        shares = (("start-up (imports, numba's cache loads of the check's kernels: a 20-line "
                   "check)", m["start-up"].cpu),
                  ("chain (read, densify, kinematics, checks, time law: check --no-margin "
                   "less start-up)", m["check"].cpu - m["start-up"].cpu),
                  ("joint-space program and JSON report (post without --trace less check)",
                   m["no trace"].cpu - m["check"].cpu),
                  ("MCAP trace (post less post without --trace; its kernels' cache loads too)",
                   m["post"].cpu - m["no trace"].cpu))
        print(f"  CPU split of the post's {m['post'].cpu:.2f} CPU-s (differences of the medians; "
              f"per sample over {samples:,} samples):")
        for k, (what, cpu) in enumerate(shares):
            per = f", {cpu / samples * 1e6:.2f} us/sample" if samples > 0 and k else ""
            print(f"    {cpu:6.2f} s ({cpu / m['post'].cpu:4.0%}){per}  {what}")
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


def batch_baseline(rev: str, env: dict) -> tuple[dict, str]:
    """``(env, module)``: orthopost/batch.py and orthopost/cli/batch.py as they were at
    ``rev``, as modules of their own (relative imports pointed at today's package) on the
    PYTHONPATH of ``env``; the CLI run by :data:`_CLI_BATCH` with ``E2E_BATCH_MODULE=module``
    uses them for ``orthopost.batch`` and ``orthopost.cli.batch`` (the command and the pool
    it drives come from the same revision).  ``rev`` may also be a copy of batch.py (a
    checkout without git): then today's command drives it."""
    import re

    def absolute(src: str, package: str) -> str:
        parent = package.rsplit(".", 1)[0]
        src = re.sub(r"^(\s*)from \.\. import ", rf"\1from {parent} import ", src, flags=re.M)
        src = re.sub(r"^(\s*)from \.\.(\w)", rf"\1from {parent}.\2", src, flags=re.M)
        src = re.sub(r"^(\s*)from \. import ", rf"\1from {package} import ", src, flags=re.M)
        return re.sub(r"^(\s*)from \.(\w)", rf"\1from {package}.\2", src, flags=re.M)

    def at_rev(path: str) -> str | None:
        got = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{path}"],
                             capture_output=True, text=True)
        return got.stdout if got.returncode == 0 else None

    name = "batch_baseline_" + re.sub(r"\W", "_", Path(rev).stem if os.path.isfile(rev) else rev)
    folder = Path(tempfile.gettempdir()) / f"orthopost-e2e-{os.getuid()}"
    folder.mkdir(exist_ok=True)
    if os.path.isfile(rev):
        sources = {name: Path(rev).read_text()}
    else:
        sources = {name: at_rev("orthopost/batch.py")}
        cli_src = at_rev("orthopost/cli/batch.py")
        if cli_src is not None:
            sources[name + "_cli"] = absolute(cli_src, "orthopost.cli")
    sources[name] = absolute(sources[name], "orthopost")
    for module, src in sources.items():
        target = folder / f"{module}.py"
        if not target.exists() or target.read_text() != src:
            target.write_text(src)
    env = dict(env)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(folder), env.get("PYTHONPATH")) if p)
    env["E2E_BATCH_MODULE"] = name
    return env, name


#: ``python -m orthopost ARGS`` with ``orthopost.batch`` replaced by the module named in
#: E2E_BATCH_MODULE (the baseline of --batch-baseline) and ``orthopost.cli.batch`` by its
#: ``_cli`` twin where there is one; the CLI imports both lazily
_CLI_BATCH = """
import importlib, os, runpy, sys
name = os.environ["E2E_BATCH_MODULE"]
sys.modules["orthopost.batch"] = importlib.import_module(name)
try:
    sys.modules["orthopost.cli.batch"] = importlib.import_module(name + "_cli")
except ImportError:
    pass
sys.argv[0] = "orthopost"
runpy.run_module("orthopost", run_name="__main__", alter_sys=True)
"""


def breakdown(files: list[Path], jobs: int, env: dict) -> dict:
    """One batch through bench/_batch_probe.py: per worker its start-up, the files' wall
    and CPU time, the gaps between files; the parent's CPU and its wait for the end."""
    env = dict(env)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(HERE), env.get("PYTHONPATH")) if p)
    got = subprocess.run([sys.executable, str(HERE / "_batch_probe.py"), str(jobs), *map(str, files)],
                         env=env, capture_output=True, text=True)
    try:
        return json.loads(got.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return {"error": (got.stderr or got.stdout)[-500:]}


def show_breakdown(b: dict) -> None:
    if "error" in b:
        print(f"    breakdown failed: {b['error']}")
        return
    ws = b["workers"]
    end = max(w["last"] for w in ws)
    print(f"    {b['jobs']} worker(s) (probe run, times from the parent's start): parent "
          f"{b['parent_cpu']:.2f} s CPU, hands out from {b['called']:.2f} s, last file ends "
          f"{end:.2f} s, returns {b['returned']:.2f} s ({b['returned'] - end:.2f} s after)")
    for srv in b.get("servers", []):
        print(f"      fork server: born {srv['born']:.2f} s, {srv['cpu']:.2f} s CPU of its own "
              f"(imports, numba's cache loads, the warm-up; its workers fork from it)")
    for i, w in enumerate(ws):
        print(f"      worker {i}: born {w['born']:.2f} s, first file {w['first']:.2f} s "
              f"(start-up {w['first'] - w['born']:.2f} s wall, {w['startup_cpu']:.2f} s CPU); "
              f"{w['files']} files {w['busy']:.2f} s wall, {w['cpu']:.2f} s CPU "
              f"({w['cpu'] / max(w['busy'], 1e-9):.2f} cores), gaps {w['gaps']:.3f} s, "
              f"idle after its last file {end - w['last']:.2f} s")


def batch(a, out: Path, env: dict) -> None:
    files = [program(a.cache, a.batch_lines, seed) for seed in range(16)]
    args = ["batch", *map(str, files), "-q"]
    cmd = [sys.executable, "-m", "orthopost", *args]
    variants = {"": (cmd, env)}
    if a.batch_baseline:
        benv, _ = batch_baseline(a.batch_baseline, env)
        variants[a.batch_baseline] = ([sys.executable, "-c", _CLI_BATCH, *args], benv)
    for c, e in variants.values():
        warm([c[:-len(args)] + ["batch", str(small(a)), "-q", "-j", "1"]], e)
    runs: dict = {(v, j): [] for v in variants for j in ("1", "2")}
    caps = [capacity()]
    for _ in range(a.repeat):  # alternating, so that a change of the machine's load hits both
        for v, (c, e) in variants.items():
            for jobs in ("1", "2"):
                runs[v, jobs].append(timed(c + ["-j", jobs], env=e))
        caps.append(capacity())
    # each pair's capacity: the mean of the measurements just before and just after it
    pair_caps = [(x + y) / 2 for x, y in zip(caps, caps[1:])]
    for v in variants:
        name = f" at {v}" if v else ""
        one, two = median(runs[v, "1"]), median(runs[v, "2"])
        speed = [r1.wall / r2.wall for r1, r2 in zip(runs[v, "1"], runs[v, "2"])]
        used = [sp / c for sp, c in zip(speed, pair_caps)]
        print(f"batch{name} 16 x {a.batch_lines:,} lines, median of {a.repeat}: 1 worker {show(one)}")
        print(f"  2 workers {show(two)}")
        print(f"  speed-up per pair {', '.join(f'{x:.2f}' for x in speed)}x, median "
              f"{statistics.median(speed):.2f}x wall (target >= 1.7x: "
              f"{'met' if statistics.median(speed) >= 1.7 else 'NOT met'}) on {os.cpu_count()} "
              f"cores; ratio of medians {one.wall / two.wall:.2f}x; CPU 2 / 1 workers "
              f"{two.cpu / one.cpu:.2f}x")
        print(f"  capacity of the machine in the same pair (two busy loops at once against one, "
              f"the mean of the measurements before and after the pair; 2.00x idle): "
              f"{', '.join(f'{c:.2f}' for c in pair_caps)}x, median {statistics.median(pair_caps):.2f}x")
        print(f"  parallelism used (speed-up / capacity, per pair): "
              f"{', '.join(f'{u:.2f}' for u in used)}, median {statistics.median(used):.2f}")
    if a.breakdown:
        print("  where the time goes (one probe run each, bench/_batch_probe.py: the same files "
              "and defaults, through orthopost.batch.run_batch):")
        for jobs in (1, 2):
            b = breakdown(files, jobs, env)
            show_breakdown(b)
            if jobs == 1 and "error" not in b:
                (w,) = b["workers"]
                serial = w["first"] + (b["returned"] - w["last"])  # before the files, after them
                work = w["busy"] + w["gaps"]
                print(f"    on two free cores 2 workers would gain at most (S + W) / (S + W / 2) = "
                      f"{(serial + work) / (serial + work / 2):.2f}x, S = {serial:.2f} s before "
                      f"and after the files (the parent's start, a worker's start-up, the end), "
                      f"W = {work:.2f} s of files on one worker")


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
    ap.add_argument("--no-split", dest="split", action="store_false",
                    help="leave out the post's CPU split (three more runs per repeat: post "
                         "without --trace, check --no-margin, a 20-line check)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--big-repeat", type=int, default=1)
    ap.add_argument("--max-step", type=float, default=0.1)
    ap.add_argument("--batch-lines", type=int, default=50_000)
    ap.add_argument("--batch-baseline", metavar="REV", default=None,
                    help="also time the batch with orthopost/batch.py and orthopost/cli/batch.py "
                         "of this git revision, or with this copy of batch.py (runs alternating "
                         "with today's)")
    ap.add_argument("--no-breakdown", dest="breakdown", action="store_false",
                    help="leave out the batch's per-worker breakdown (two probe runs)")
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
