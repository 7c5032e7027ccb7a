"""Benchmark: G-code parse + interpret into Toolpath arrays, against peers in the same run.

Measured on one generated HSM-style program (bench/gen_hsm.py, default 1 M lines):

* **orthopost fast path** - ``read_program(path)``: read the bytes, hash them
  (in a thread), tokenize them in place and interpret into the :class:`Toolpath`
  (the fast path, :mod:`orthopost.gcode.fast`, compiled kernels); also
  ``try_fast`` alone on the text.  These runs keep every result, so each one
  first-touches fresh memory (the kernel maps ~110 MB of output pages per run);
  the rows "memory reused" drop each result first (glibc recycles the pages),
  once with the tokenizer on two threads and once on one; "fresh process" is
  one read per new process (the CLI's case), after a two-line read that pays
  numba's one-time start (loading the cached kernels, reported in its note);
* **orthopost, tool-change header** - ``read_program`` of the same program
  generated with ``gen_hsm.generate(..., header=True)`` (``T1 M6``, ``G43 H1``,
  ``S12000 M3``, ``G64 P0.01``, a ``G4`` dwell, a second tool half way) and its
  tool table: real CAM files start so, and the row shows they take the fast
  path too (the note says whether it did);
* **orthopost general interpreter** - ``interpret(text, fast=False)`` on the
  first ``--general-lines`` lines (it is a per-block Python loop);
* **rs274** (LinuxCNC) - ``rs274 -g -t TBL -v VAR PROGRAM TRACE`` with the trace
  written to a file (ORACLES.md section 1): a full interpreter in C++;
* **regex loop** - a plain Python loop, one ``re`` pass per line to strip
  comments and one ``findall`` for the words (tokenizing only);
* **gcodeparser** (PyPI) - ``parse_gcode_lines`` (tokenizing only; it fails on
  numbers with a trailing point, so its copy of the program writes ``X0.`` as
  ``X0.0``).

Every figure is the median of ``--repeat`` runs, as wall clock (``perf_counter``)
and as CPU time (user + system of this process and of rs274, from
``getrusage``: less sensitive to other loads on a shared machine; the fast
path's tokenizer runs two threads, so its CPU time may exceed its wall time);
each ratio column says how many times longer than the fast path's
``read_program`` each takes per line.  Peak memory is the resident high-water
mark (VmHWM) of a fresh subprocess that reads the program once through the
fast path (and the same figure after its imports, and after numba's start:
LLVM and the loaded kernels, ~125 MB), plus tracemalloc's peak during the read
(numpy arrays included).

Usage::

    python bench/bench_gcode.py [--lines 1000000] [--repeat 5] [--program FILE]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _gen_module():
    spec = importlib.util.spec_from_file_location("gen_hsm", HERE / "gen_hsm.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _cpu():
    """CPU seconds used so far by this process and its finished children (user + system)."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + ch.ru_utime + ch.ru_stime


def _median_time(fn, repeat):
    """(median wall s, median CPU s, last result) of ``repeat`` calls of ``fn``."""
    walls, cpus = [], []
    out = None
    for _ in range(repeat):
        c = _cpu()
        t = time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - t)
        cpus.append(_cpu() - c)
    return statistics.median(walls), statistics.median(cpus), out


_COMMENT = re.compile(r"\([^)]*\)|;.*")
_WORD = re.compile(r"([A-Za-z])\s*([-+]?(?:\d+\.?\d*|\.\d+))")


def regex_loop(text: str):
    """Plain Python tokenizer: per line, drop comments, then (letter, float) words."""
    out = []
    sub = _COMMENT.sub
    findall = _WORD.findall
    for line in text.split("\n"):
        out.append([(a.upper(), float(b)) for a, b in findall(sub("", line))])
    return out


_TRAILING_POINT = re.compile(r"(\d)\.(?!\d)")


def for_gcodeparser(text: str) -> str:
    """gcodeparser 0.3 reads ``X0.`` as an int and fails: write ``X0.0`` (same lines)."""
    return _TRAILING_POINT.sub(r"\1.0", text)


def gcodeparser_run(text: str):
    from gcodeparser import parse_gcode_lines
    return sum(1 for _ in parse_gcode_lines(text, include_comments=False))


_MEM_SNIPPET = """
import sys, tracemalloc
def hwm():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
from orthopost.gcode import read_program
from orthopost.gcode.fast import try_fast
base = hwm()
assert try_fast("G0 X1\\nM2\\n") is not None  # numba started, its kernels loaded
jit = hwm()
tracemalloc.start()
tp = read_program(sys.argv[1])
traced = tracemalloc.get_traced_memory()[1] / 2**20
tracemalloc.stop()
assert len(tp) > 0
print(base, jit, hwm(), traced)
"""


_FRESH_SNIPPET = """
import sys, time, resource
from orthopost.gcode import read_program
from orthopost.gcode.fast import try_fast
def cpu():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime
c = cpu()
assert try_fast("G0 X1\\nM2\\n") is not None  # numba's one-time start (cached kernels)
init = cpu() - c
c, t = cpu(), time.perf_counter()
tp = read_program(sys.argv[1])
print(time.perf_counter() - t, cpu() - c, init, len(tp))
"""


def fresh_process(path: str, repeat: int):
    """(median wall s, median CPU s, median CPU s of numba's start) of one read per process.

    Every process first reads a two-line program, so that numba's one-time start
    (loading the cached kernels) is measured apart; the read of ``path`` then
    first-touches all its memory, as the CLI's does.
    """
    walls, cpus, inits = [], [], []
    for _ in range(repeat):
        res = subprocess.run([sys.executable, "-c", _FRESH_SNIPPET, path], capture_output=True,
                             text=True, check=True)
        w, c, i, _n = res.stdout.split()
        walls.append(float(w))
        cpus.append(float(c))
        inits.append(float(i))
    med = statistics.median
    return med(walls), med(cpus), med(inits)


def peak_memory_mb(path: str):
    """Memory of a fresh process reading ``path`` through the fast path, MB.

    Returns (VmHWM after the imports, after numba's start (a two-line read),
    after the read, tracemalloc's peak of the read).  VmHWM (the resident high-water mark of /proc/self/status)
    is reset by exec, unlike ``ru_maxrss``, which a child inherits from the
    benchmark process.
    """
    res = subprocess.run([sys.executable, "-c", _MEM_SNIPPET, path], capture_output=True,
                         text=True, check=True)
    return tuple(float(v) for v in res.stdout.split())


def rs274_run(program: str, scratch: str):
    """Run rs274 once with the trace written to a file; returns the trace's line count."""
    tbl = os.path.join(scratch, "tool.tbl")
    var = os.path.join(scratch, "rs274.var")
    with open(tbl, "w") as f:
        f.write("T1 P1 D0.25 Z0 ;\n")
    open(var, "w").close()  # a fresh, empty parameter file for every run
    trace = os.path.join(scratch, "trace.txt")
    subprocess.run(["rs274", "-g", "-t", tbl, "-v", var, program, trace], stdin=subprocess.DEVNULL,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True,
                   cwd=os.path.dirname(os.path.abspath(program)))
    with open(trace, "rb") as f:
        return sum(1 for _ in f)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--peer-repeat", type=int, default=3, help="runs of the slow peers")
    ap.add_argument("--general-lines", type=int, default=100_000)
    ap.add_argument("--program", help="use this program instead of generating one")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)

    from orthopost.gcode import interpret, read_program
    from orthopost.gcode.fast import explain, try_fast

    scratch = tempfile.mkdtemp(prefix="bench_gcode_")
    try:
        if a.program:
            path = a.program
        else:
            path = os.path.join(scratch, "hsm.ngc")
            t = time.perf_counter()
            text = _gen_module().generate(a.lines, seed=a.seed)
            with open(path, "w", encoding="ascii") as f:
                f.write(text)
            print(f"generated {path} in {time.perf_counter() - t:.1f} s")
        with open(path, encoding="utf-8") as f:
            text = f.read()
        n_lines = text.count("\n")
        print(f"program: {n_lines} lines, {len(text) / 1e6:.1f} MB; fast path: "
              f"{explain(text) or 'accepted'}")
        print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}; "
              f"median of {a.repeat} runs (peers: {a.peer_repeat})")
        base, jit, peak, traced = peak_memory_mb(path)  # first, from a still small process
        rows = []

        # the two fast-path figures alternate, so that both see the same load
        reads, fasts = [], []
        for _ in range(a.repeat):
            reads.append(_median_time(lambda: read_program(path), 1))
            fasts.append(_median_time(lambda: try_fast(text, path), 1))
        tp = reads[-1][2]
        med = statistics.median
        rows.append(("orthopost read_program (fast path)", med(r[0] for r in reads),
                     med(r[1] for r in reads), n_lines,
                     f"{len(tp)} segments, {len(tp.events)} events"))
        rows.append(("orthopost try_fast (text in memory)", med(r[0] for r in fasts),
                     med(r[1] for r in fasts), n_lines, ""))
        del reads, fasts, tp
        # memory reused: each result dropped before the next run (glibc recycles the pages)
        from orthopost.gcode import _fast_lex
        warm, single = [], []
        for _ in range(a.repeat):
            warm.append(_median_time(lambda: len(read_program(path)), 1))
            _fast_lex.THREADS = 1
            try:
                single.append(_median_time(lambda: len(read_program(path)), 1))
            finally:
                _fast_lex.THREADS = min(2, os.cpu_count() or 1)
        rows.append(("orthopost read_program, memory reused", med(r[0] for r in warm),
                     med(r[1] for r in warm), n_lines, "each result dropped before the next"))
        rows.append(("  the same, tokenizer on one thread", med(r[0] for r in single),
                     med(r[1] for r in single), n_lines, "(the hash thread still runs)"))
        f_wall, f_cpu, f_init = fresh_process(path, a.repeat)
        rows.append(("orthopost read_program, fresh process", f_wall, f_cpu, n_lines,
                     f"numba's first dispatch before it: {f_init:.2f} s CPU (not counted)"))
        if not a.program:  # the same program with a tool-change header (CAM style)
            from orthopost.gcode import GcodeOptions
            gen = _gen_module()
            path_h = os.path.join(scratch, "hsm_header.ngc")
            tbl_h = os.path.join(scratch, "hsm_header.tbl")
            text_h = gen.generate(a.lines, seed=a.seed, header=True)
            with open(path_h, "w", encoding="ascii") as f:
                f.write(text_h)
            with open(tbl_h, "w", encoding="ascii") as f:
                f.write(gen.tool_table())
            opts_h = GcodeOptions(tool_table=tbl_h)
            n_h = text_h.count("\n")
            why_h = explain(text_h, opts_h)
            del text_h
            t_h, c_h, tp_h = _median_time(lambda: read_program(path_h, opts_h), a.repeat)
            rows.append(("orthopost read_program, T1 M6 header", t_h, c_h, n_h,
                         f"fast path: {why_h or 'taken'}; {len(tp_h)} segments, "
                         f"tools {sorted(set(tp_h.tool.tolist()))}"))
            del tp_h

        sub = "\n".join(text.split("\n", a.general_lines)[:a.general_lines]) + "\n"
        t_gen, c_gen, _ = _median_time(lambda: interpret(sub, path, fast=False), 1)
        rows.append(("orthopost general interpreter", t_gen, c_gen, a.general_lines,
                     f"first {a.general_lines} lines, 1 run"))

        if shutil.which("rs274"):
            t_rs, c_rs, n_trace = _median_time(lambda: rs274_run(path, scratch), a.peer_repeat)
            rows.append(("rs274 (LinuxCNC, trace to file)", t_rs, c_rs, n_lines,
                         f"{n_trace} trace lines"))
        else:
            print("rs274 not installed: skipped (apt-get install linuxcnc-uspace)")
        t_re, c_re, _ = _median_time(lambda: regex_loop(text), a.peer_repeat)
        rows.append(("Python regex loop (tokenize only)", t_re, c_re, n_lines, ""))
        try:
            import gcodeparser  # noqa: F401
            text_gp = for_gcodeparser(text)
            t_gp, c_gp, n_gp = _median_time(lambda: gcodeparser_run(text_gp), a.peer_repeat)
            rows.append(("gcodeparser (tokenize only)", t_gp, c_gp, n_lines,
                         f"{n_gp} command lines; 'X0.' written 'X0.0'"))
        except ImportError:
            print("gcodeparser not installed: skipped (pip install '.[bench]')")

        print()
        print(f"{'':38s} {'wall s':>7s} {'M lines/s':>9s} {'ratio':>6s}   {'CPU s':>7s} "
              f"{'M lines/CPU s':>13s} {'ratio':>6s}")
        fast_rate = n_lines / rows[0][1]
        fast_cpu_rate = n_lines / rows[0][2]
        for name, t, c, n, note in rows:
            rate, cpu_rate = n / t, n / c
            print(f"{name:38s} {t:7.3f} {rate / 1e6:9.3f} {fast_rate / rate:5.1f}x   {c:7.3f} "
                  f"{cpu_rate / 1e6:13.3f} {fast_cpu_rate / cpu_rate:5.1f}x  {note}")
        print()
        print(f"peak memory of a fresh process (VmHWM): {peak:.0f} MB after reading the program, "
              f"{base:.0f} MB after the imports alone, {jit:.0f} MB once numba has started; "
              f"tracemalloc peak of the read: {traced:.0f} MB")
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
