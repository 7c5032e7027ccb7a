"""Where one ``read_program`` of a fresh process spends its CPU time and first-touches memory.

Each phase of the fast path (the file read, the tokenizer's count and write passes on its
threads, the word checks, the modal forward fills, the segment kernels, the arcs, the
Toolpath) is wrapped, and measured on the thread that runs it (``getrusage(RUSAGE_THREAD)``):
CPU time (user + system), system time, minor page faults; times are exclusive (a phase
called inside another is not counted twice).  With ``--small-pages`` numpy's huge-page
advice is switched off for the whole process, so that every minor fault is one 4 kB page
and "MB first touched" is exact (with the advice a fault may map 2 MB).  The kernels are
loaded first by a small read (numba's start, reported apart), as in bench_gcode's
fresh-process row.  A phase missing from an older tree (``--tree``) is skipped.

Usage::

    python bench/profile_gcode.py PROGRAM [--tool-table TBL] [--small-pages]
    PYTHONPATH=OLD_TREE python bench/profile_gcode.py PROGRAM   # an older orthopost
"""

from __future__ import annotations

import argparse
import collections
import functools
import resource
import sys
import threading
import time

WARM = "G0 X1\nG1 X2 F100\nG2 X3 I0.5\nM2\n"


def _thread_usage():
    r = resource.getrusage(resource.RUSAGE_THREAD)
    return r.ru_utime + r.ru_stime, r.ru_stime, r.ru_minflt


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("program")
    ap.add_argument("--tool-table")
    ap.add_argument("--small-pages", action="store_true",
                    help="no huge-page advice from numpy: one fault = one 4 kB page")
    a = ap.parse_args(argv)
    if a.small_pages:
        from numpy._core import multiarray
        multiarray._set_madvise_hugepage(False)

    import orthopost
    from orthopost.gcode import GcodeOptions, _lex_kernels, _seg_kernels, fast, source
    opts = GcodeOptions(tool_table=a.tool_table) if a.tool_table else GcodeOptions()
    c0 = time.process_time()
    assert fast.try_fast(WARM) is not None
    if a.tool_table:
        fast.try_fast(WARM.replace("G2", "G43 H1 Z1\nG2"), options=opts)
    start = time.process_time() - c0

    main_stats = collections.defaultdict(lambda: [0.0, 0.0, 0, 0])  # cpu, sys, faults, calls
    stack = []

    def wrap(mod, name, label):
        fn = getattr(mod, name, None)
        if fn is None:
            return

        @functools.wraps(fn)
        def timed(*args, **kw):
            if threading.current_thread() is not threading.main_thread():
                return fn(*args, **kw)
            u0 = _thread_usage()
            stack.append([0.0, 0.0, 0])
            try:
                return fn(*args, **kw)
            finally:
                u1 = _thread_usage()
                child = stack.pop()
                d = [u1[k] - u0[k] for k in range(3)]
                st = main_stats[label]
                for k in range(3):
                    st[k] += d[k] - child[k]
                st[3] += 1
                if stack:
                    for k in range(3):
                        stack[-1][k] += d[k]
        setattr(mod, name, timed)

    lex_stats = collections.defaultdict(lambda: [0.0, 0.0, 0, 0])
    lock = threading.Lock()
    lex = _lex_kernels.lex

    def lex_timed(*args):
        u0 = _thread_usage()
        out = lex(*args)
        u1 = _thread_usage()
        with lock:
            st = lex_stats["tokenizer, write pass" if args[7] else "tokenizer, count pass"]
            for k in range(3):
                st[k] += u1[k] - u0[k]
            st[3] += 1
        return out

    _lex_kernels.lex = lex_timed
    wrap(source, "_read_at_most", "read the file")
    wrap(fast, "tokenize", "tokenizer: cutting, threads, arrays")
    wrap(fast, "_words", "word checks, G/M codes")
    for name in ("_ffill_at", "_tools", "_tool_offsets", "_arcs", "_events", "Toolpath"):
        wrap(fast, name, name.strip("_"))
    wrap(fast, "_targets", "end points, columns (_targets)")
    for name in ("ffill_at", "fill_axis", "fill_xyz", "fill_axis_offset", "index_segments",
                 "columns", "finish", "arcs"):
        wrap(_seg_kernels, name, "kernel " + name)
    wrap(fast, "_build", "_build, the rest (masks, segments, events)")
    wrap(source, "read_program", "read_program, the rest (hash thread start/join)")

    faults0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    c0, t0 = time.process_time(), time.perf_counter()
    tp = source.read_program(a.program, opts)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults0
    print(f"{orthopost.__file__}: {len(tp)} segments; numba's start {start:.2f} s CPU (apart)")
    print(f"read_program: {wall:.3f} s wall, {cpu:.3f} s CPU (all threads), {faults} minor "
          f"faults ({faults * 4 / 1024:.0f} MB at 4 kB)")
    print(f"{'phase':48s} {'CPU s':>7s} {'sys s':>7s} {'faults':>7s} {'MB':>6s} calls")
    rows = list(main_stats.items()) + list(lex_stats.items())
    for name, (c, s, f, n) in rows:
        print(f"{name:48s} {c:7.3f} {s:7.3f} {f:7d} {f * 4 / 1024:6.1f} {n}")
    other = cpu - sum(r[1][0] for r in rows)
    print(f"{'other threads (SHA-256), and not wrapped':48s} {other:7.3f}")


if __name__ == "__main__":
    main()
