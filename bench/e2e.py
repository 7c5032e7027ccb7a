"""End-to-end benchmark (issue 6): `orthopost post` with every check and output.

Figures printed (medians of --repeat runs, each in a fresh process):
  * a generated 1M-line HSM program (~10 M samples at --max-step 0.1 mm):
    `orthopost post` with all checks, the joint-space program, the MCAP trace
    and the JSON report: wall time and peak RSS (targets: <= 10 s, <= 1.5 GB);
  * with --big, the same for a 10M-line program and the ratios to the 1M run
    (targets: time <= 11x, peak RSS within 20 %);
  * a batch of 16 files on 1 and on 2 workers, and the speed-up (target >= 1.7x);
  * bounded memory (issue 6): peak RSS and CPU time of `orthopost check` (streamed) and of a
    streamed `post` (orthopost.post(stream=True), every output) on programs of --mem-lines
    and 4x as many lines, beside the whole-file check measured in the same run, and the
    ratios 4x / 1x (streamed: near 1; whole-file: grows with the program).

The HSM programs come from bench/gen_hsm.py; they wander slightly outside the
prescribed workspace (stroke / conditioning errors on a few lines), so the
program is posted with --force: every stage still runs in full.

Usage:  python bench/e2e.py [--lines 1000000] [--big] [--repeat 3] [--batch-lines 50000]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from gen_hsm import generate  # noqa: E402


def timed(cmd: list[str], with_cpu: bool = False):
    """Run ``cmd``; return (wall s, peak RSS MB of that process, exit code), and its CPU
    time s (user + system) with ``with_cpu``."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if with_cpu:
        return wall, usage.ru_maxrss / 1024.0, proc.returncode, usage.ru_utime + usage.ru_stime
    return wall, usage.ru_maxrss / 1024.0, proc.returncode


def program(folder: Path, lines: int, seed: int = 0) -> Path:
    path = folder / f"hsm-{lines}-{seed}.ngc"
    if not path.exists():
        path.write_text(generate(lines, seed=seed))
    return path


def post_cmd(src: Path, out: Path, max_step: float) -> list[str]:
    return [sys.executable, "-m", "orthopost", "post", str(src), "-o", str(out / "joints.ngc"),
            "--trace", str(out / "trace.mcap"), "--json", str(out / "report.json"),
            "--max-step", str(max_step), "--force", "-q"]


def measure(cmd, repeat):
    runs = [timed(cmd) for _ in range(repeat)]
    codes = {r[2] for r in runs}
    return (statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs), codes)


_API = """
import sys, orthopost
src, out, how = sys.argv[1], sys.argv[2], sys.argv[3]
step = float(sys.argv[4])
if how == "post":
    orthopost.post(src, out + "/j.ngc", trace=out + "/t.mcap", report=out + "/r.json",
                   force=True, stream=True, max_step=step)
else:
    orthopost.check(src, stream=how == "stream", max_step=step)
"""


def memory(a, out: Path) -> None:
    """Peak RSS of streamed check / post against the whole-file check, at two lengths."""
    rows = {}
    for lines in (a.mem_lines, 4 * a.mem_lines):
        src = program(a.cache, lines)
        cli = [sys.executable, "-m", "orthopost", "check", str(src), "--max-step",
               str(a.max_step), "--no-margin", "-q"]  # the api rows measure no margin either
        api = [sys.executable, "-c", _API, str(src), str(out)]
        for name, cmd in (("check, streamed (CLI, --no-margin)", cli),
                          ("check, whole-file (api, stream=False)", api + ["whole", str(a.max_step)]),
                          ("post, streamed (api, every output)", api + ["post", str(a.max_step)])):
            wall, rss, code, cpu = timed(cmd, with_cpu=True)
            rows.setdefault(name, []).append((lines, wall, cpu, rss, code))
    for name, ((l1, w1, c1, r1, e1), (l4, w4, c4, r4, e4)) in rows.items():
        print(f"{name}: {l1:,} lines {c1:.2f} s CPU {r1:,.0f} MB; {l4:,} lines {c4:.2f} s CPU "
              f"{r4:,.0f} MB; 4x lines -> RSS x{r4 / r1:.2f}, CPU x{c4 / c1:.2f} "
              f"(exit {e1}, {e4})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lines", type=int, default=1_000_000)
    ap.add_argument("--big", action="store_true", help="also run a program 10x longer")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--max-step", type=float, default=0.1)
    ap.add_argument("--batch-lines", type=int, default=50_000)
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "orthopost-bench")
    ap.add_argument("--mem-lines", type=int, default=100_000,
                    help="shorter program of the bounded-memory figures (the other is 4x)")
    ap.add_argument("--memory-only", action="store_true", help="only the bounded-memory figures")
    a = ap.parse_args()
    a.cache.mkdir(parents=True, exist_ok=True)

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        memory(a, out)
        if a.memory_only:
            return
        src = program(a.cache, a.lines)
        wall, rss, codes = measure(post_cmd(src, out, a.max_step), a.repeat)
        samples = _samples(out / "report.json")
        print(f"post {a.lines:,} lines ({samples:,} samples at {a.max_step} mm): "
              f"{wall:.2f} s wall (target <= 10 s), peak RSS {rss:,.0f} MB (target <= 1536 MB), "
              f"exit {sorted(codes)}")
        if a.big:
            big = program(a.cache, 10 * a.lines)
            bwall, brss, bcodes = measure(post_cmd(big, out, a.max_step), 1)
            print(f"post {10 * a.lines:,} lines: {bwall:.2f} s wall, peak RSS {brss:,.0f} MB, "
                  f"exit {sorted(bcodes)}")
            print(f"ratios 10x lines: time {bwall / wall:.2f}x (target <= 11x), "
                  f"RSS {brss / rss:.2f}x (target <= 1.20x)")

        files = [program(a.cache, a.batch_lines, seed) for seed in range(16)]
        batch = [sys.executable, "-m", "orthopost", "batch", *map(str, files), "-q"]
        w1, _, _ = measure(batch + ["-j", "1"], max(1, a.repeat // 2))
        w2, _, _ = measure(batch + ["-j", "2"], max(1, a.repeat // 2))
        print(f"batch 16 x {a.batch_lines:,} lines: 1 worker {w1:.2f} s, 2 workers {w2:.2f} s, "
              f"speed-up {w1 / w2:.2f}x (target >= 1.7x) on {os.cpu_count()} cores")


def _samples(report: Path) -> int:
    import json

    try:
        return json.loads(report.read_text())["files"][0]["samples"]
    except (OSError, ValueError, KeyError, IndexError):
        return -1


if __name__ == "__main__":
    main()
