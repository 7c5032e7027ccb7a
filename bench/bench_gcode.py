"""Benchmark: G-code parse + interpret into Toolpath arrays, against peers in the same run.

Measured on one generated HSM-style program (bench/gen_hsm.py, default 1 M lines):

* **orthopost, fresh process (the CLI's case)** - one ``read_program(path)`` per
  new Python process: read the bytes, hash them (in a thread), tokenize them in
  place and interpret into the :class:`Toolpath` (the fast path,
  :mod:`orthopost.gcode.fast`, compiled kernels), timed after a two-line read
  that pays numba's one-time start (loading the cached kernels: reported in the
  note, not counted, like Python's own start-up).  Every page the read uses is
  first-touched, as in ``orthopost check``; the note gives the minor page
  faults.  The same row under numpy's own arrays (its huge-page advice on every
  array of 4 MB or more, ``_pages.POLICY = "numpy"``) and with the large arrays
  mapped with ``MADV_HUGEPAGE`` (``"huge"``) shows what the page policy is worth
  on the machine; with ``--baseline DIR`` (a copy of an older ``orthopost``
  package, e.g. ``git archive REV orthopost | tar -x -C DIR``) the old code's
  fresh-process row is measured too, each run alternating with the current one;
* **orthopost in the bench's process** - ``read_program`` and ``try_fast`` (the
  text already in memory) with every result kept alive (fresh pages for every
  run), then with each result dropped before the next run ("memory reused": the
  small arrays are recycled by the allocator, the large mapped ones are fresh
  pages again), once with the tokenizer on two threads and once on one;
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
``read_program`` in a fresh process (the first row) each takes per line.  Peak memory is the resident high-water
mark (VmHWM) of a fresh subprocess that reads the program once through the
fast path (and the same figure after its imports, and after numba's start:
LLVM and the loaded kernels, ~125 MB), plus tracemalloc's peak during the read
(numpy's own arrays included, not the large ones ``orthopost.gcode._pages``
maps).

Usage::

    python bench/bench_gcode.py [--lines 1000000] [--repeat 5] [--program FILE] [--baseline DIR]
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


#: The small program each fresh process reads first, so that numba's start (loading every
#: cached kernel the big read uses: moves, an arc, more than one segment) is measured apart.
_WARM = "G0 X1\\nG1 X2 F100\\nG2 X3 I0.5\\nM2\\n"

_MEM_SNIPPET = f"""
WARM = "{_WARM}"
import sys, tracemalloc
def hwm():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
from orthopost.gcode import read_program
from orthopost.gcode.fast import try_fast
base = hwm()
assert try_fast(WARM) is not None  # numba started, its kernels loaded
jit = hwm()
tracemalloc.start()
tp = read_program(sys.argv[1])
traced = tracemalloc.get_traced_memory()[1] / 2**20
tracemalloc.stop()
assert len(tp) > 0
print(base, jit, hwm(), traced)
"""


_FRESH_SNIPPET = f"""
WARM = "{_WARM}"
import sys, time, resource
from orthopost.gcode import read_program
from orthopost.gcode.fast import try_fast
if sys.argv[2] != "-":
    from orthopost.gcode import _pages
    _pages.POLICY = sys.argv[2]
def usage():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime, r.ru_minflt
c, _f = usage()
assert try_fast(WARM) is not None  # numba's one-time start (cached kernels)
init = usage()[0] - c
(c, f), t = usage(), time.perf_counter()
tp = read_program(sys.argv[1])
wall = time.perf_counter() - t
c1, f1 = usage()
import orthopost
print(wall, c1 - c, init, f1 - f, len(tp), orthopost.__file__)
"""


def fresh_process(path: str, policy: str = "-", pythonpath: str | None = None):
    """(wall s, CPU s, CPU s of numba's start, minor faults) of one read in a new process.

    The process first reads a small program (:data:`_WARM`), so that numba's one-time start
    (loading the cached kernels) is measured apart; the read of ``path`` then
    first-touches all its memory, as the CLI's does.  ``policy`` : the
    ``_pages.POLICY`` to use ("-": the default); ``pythonpath`` : a directory
    holding another ``orthopost`` package to import instead (a baseline).
    """
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    res = subprocess.run([sys.executable, "-c", _FRESH_SNIPPET, path, policy],
                         capture_output=True, text=True, check=True, env=env,
                         cwd=pythonpath or None)
    w, c, i, f, _n, where = res.stdout.split()
    if pythonpath:
        assert where.startswith(os.path.abspath(pythonpath)), where
    return float(w), float(c), float(i), int(f)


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
    ap.add_argument("--baseline", help="a directory holding an older orthopost package: its "
                    "fresh-process read is measured too, alternating with this one")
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
        med = statistics.median

        # fresh processes (the CLI's case): the page policies and the baseline alternate,
        # so that a change of the shared machine's load hits them all
        variants = [("orthopost read_program, fresh process", "-", None),
                    ("  the same, numpy's huge-page advice", "numpy", None),
                    ("  the same, MADV_HUGEPAGE mappings", "huge", None)]
        if a.baseline:
            fresh_process(path, "-", a.baseline)  # (its first run may compile its kernels)
            variants.append(("  baseline: " + a.baseline, "-", a.baseline))
        runs = {v: [] for v in variants}
        for _ in range(a.repeat):
            for v in variants:
                runs[v].append(fresh_process(path, v[1], v[2]))
        for v in variants:
            r = runs[v]
            note = (f"numba's start before it: {med(x[2] for x in r):.2f} s CPU (not counted); "
                    f"{med(x[3] for x in r) / 1e3:.0f} k minor faults")
            rows.append((v[0], med(x[0] for x in r), med(x[1] for x in r), n_lines, note))

        # in this process: the two figures alternate, so that both see the same load
        reads, fasts = [], []
        for _ in range(a.repeat):
            reads.append(_median_time(lambda: read_program(path), 1))
            fasts.append(_median_time(lambda: try_fast(text, path), 1))
        tp = reads[-1][2]
        rows.append(("read_program in-process, results kept", med(r[0] for r in reads),
                     med(r[1] for r in reads), n_lines,
                     f"{len(tp)} segments, {len(tp.events)} events; fresh pages each run"))
        rows.append(("try_fast(text in memory), results kept", med(r[0] for r in fasts),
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
        rows.append(("read_program in-process, memory reused", med(r[0] for r in warm),
                     med(r[1] for r in warm), n_lines, "each result dropped before the next"))
        rows.append(("  the same, tokenizer on one thread", med(r[0] for r in single),
                     med(r[1] for r in single), n_lines, "(the hash thread still runs)"))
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
            rows.append(("read_program in-process, T1 M6 header", t_h, c_h, n_h,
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
              f"tracemalloc peak of the read: {traced:.0f} MB (numpy's own arrays and Python "
              f"objects: the large arrays in mappings of their own are not traced)")
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
