"""Peak memory and CPU of a streamed ``check`` of programs the general interpreter reads.

Each run is a fresh process (``orthopost.check(path, stream=True)``) reporting its VmHWM
and its CPU seconds (all threads: ``resource.getrusage``).  Compared in the same run:

* ``pieces``: today's streamed run (the general interpreter's lines lexed lazily, its
  segments handed on in pieces: orthopost.gcode._lazy);
* ``whole``: the program interpreted whole first (``_stream_run.PIECE_BYTES = 0``: the
  general interpreter's whole Toolpath and parsed program in memory, as every general
  program was read before the lazy reading);

for programs of N and 4N lines: ``hsm+param`` (bench/gen_hsm.py output with a ``#1=1500``
line after its header: the CAM program the fast path would read but for one parameter)
and ``ngc-subs`` (tests/gcode/general_programs.py: #-parameters, expressions, O-word
subroutines and loops, a canned cycle).  With ``--refusal`` also the late fast-path
refusal: hsm with its parameter at 90 % of the lines against at the top.

    python bench/bench_general_memory.py [--lines 25000] [--repeat 3] [--refusal]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

_CHILD = textwrap.dedent("""
    import resource, sys
    sys.path.insert(0, {root!r})
    import orthopost
    import orthopost._stream_run as sr
    if sys.argv[2] == "whole":
        sr.PIECE_BYTES = 0
    rep = orthopost.check(sys.argv[1], stream=True)
    ru = resource.getrusage(resource.RUSAGE_SELF)
    with open("/proc/self/status") as f:
        hwm = next(int(l.split()[1]) for l in f if l.startswith("VmHWM:"))
    print(rep.summary.n_samples, hwm / 1024.0, ru.ru_utime + ru.ru_stime)
""")


def one(path: str, mode: str):
    out = subprocess.run([sys.executable, "-c", _CHILD.format(root=ROOT), path, mode],
                         capture_output=True, text=True, check=True).stdout.split()
    return int(out[0]), float(out[1]), float(out[2])


def measure(path: str, mode: str, repeat: int):
    runs = [one(path, mode) for _ in range(repeat)]
    return runs[0][0], statistics.median(r[1] for r in runs), statistics.median(r[2] for r in runs)


def hsm_param(lines: int, path: str, at: float | None = None):
    sys.path.insert(0, os.path.join(ROOT, "bench"))
    from gen_hsm import generate
    text = generate(lines, seed=0).splitlines(keepends=True)
    k = 3 if at is None else int(at * len(text))
    text.insert(k, "#1=1500\n")
    with open(path, "w") as f:
        f.write("".join(text))


def ngc_subs(lines: int, path: str):
    sys.path.insert(0, ROOT)
    from tests.gcode.general_programs import general_program
    with open(path, "w") as f:
        f.write(general_program(max(1, lines // 25)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--lines", type=int, default=25_000, help="N (the programs: N and 4N)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--refusal", action="store_true", help="also a late fast-path refusal")
    a = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="bench-general-")
    print(f"{'program':10} {'lines':>8} {'samples':>9} {'mode':7} {'VmHWM MB':>9} {'CPU s':>7}")
    for name, make in (("hsm+param", hsm_param), ("ngc-subs", ngc_subs)):
        res = {}
        for n in (a.lines, 4 * a.lines):
            path = os.path.join(tmp, f"{name}-{n}.ngc")
            make(n, path)
            for mode in ("whole", "pieces"):
                res[n, mode] = measure(path, mode, a.repeat)
                s, m, c = res[n, mode]
                print(f"{name:10} {n:8d} {s:9d} {mode:7} {m:9.1f} {c:7.2f}")
        for mode in ("whole", "pieces"):
            m1, m4 = res[a.lines, mode][1], res[4 * a.lines, mode][1]
            print(f"{name:10} {mode}: peak 4N/N {m4 / m1:.3f}")
        print(f"{name:10} 4N pieces/whole: peak {res[4 * a.lines, 'pieces'][1] / res[4 * a.lines, 'whole'][1]:.3f}"
              f", CPU {res[4 * a.lines, 'pieces'][2] / res[4 * a.lines, 'whole'][2]:.3f}")
    if a.refusal:
        n = 4 * a.lines
        top, late = os.path.join(tmp, "top.ngc"), os.path.join(tmp, "late.ngc")
        hsm_param(n, top)
        hsm_param(n, late, at=0.9)
        plain = os.path.join(tmp, "plain.ngc")
        sys.path.insert(0, os.path.join(ROOT, "bench"))
        from gen_hsm import generate
        with open(plain, "w") as f:
            f.write(generate(n, seed=0))
        r = {k: measure(p, "pieces", a.repeat) for k, p in
             (("plain (fast path)", plain), ("param at top", top), ("param at 90 %", late))}
        for k, (s, m, c) in r.items():
            print(f"refusal {n} lines, {k:18}: VmHWM {m:7.1f} MB, CPU {c:6.2f} s")
        print(f"late refusal costs {r['param at 90 %'][2] - r['param at top'][2]:.2f} CPU-s over "
              f"the general read from the top ({r['param at 90 %'][2] / r['param at top'][2]:.3f}x)")


if __name__ == "__main__":
    main()
