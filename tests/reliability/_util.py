"""Helpers of the reliability tests: subprocess runs with their peak memory, generated programs."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass

from tests.conftest import gen_hsm

__all__ = ["Run", "run_orthopost", "hsm_program", "ORTHOPOST"]

#: the command line of orthopost in this interpreter (works for an installed or editable package)
ORTHOPOST = (sys.executable, "-m", "orthopost")


@dataclass
class Run:
    returncode: int
    stdout: bytes
    stderr: str
    seconds: float  # wall-clock time of the whole process
    max_rss_mb: float  # peak resident set size of the process, MB (VmHWM, read by the child itself)
    timed_out: bool = False


def run_orthopost(*args, stdin=None, cwd=None, timeout: float = 120.0, env=None) -> Run:
    """Run ``python -m orthopost ARGS``; measure its wall time and peak RSS.

    ``stdin`` is bytes or an open binary file.  The peak RSS is the child's
    own ``VmHWM`` from /proc/self/status, written by a small wrapper as it
    exits: the rusage of a child (``os.wait4``) also counts the pages it
    shared with this large pytest process between fork and exec.  stdout and
    stderr go through temporary files so that nothing reaps the child before
    ``wait4``.
    """
    with tempfile.TemporaryFile() as fin, tempfile.TemporaryFile() as fout, \
            tempfile.TemporaryFile() as ferr:
        if isinstance(stdin, bytes):
            fin.write(stdin)
            fin.seek(0)
            stdin = fin
        hwm = tempfile.NamedTemporaryFile(delete=False, suffix=".hwm")
        hwm.close()
        t0 = time.perf_counter()
        p = subprocess.Popen([sys.executable, "-c", _HWM_WRAPPER, hwm.name, *map(str, args)],
                             cwd=cwd, env=env,
                             stdin=stdin if stdin is not None else subprocess.DEVNULL,
                             stdout=fout, stderr=ferr)
        killed = []
        timer = threading.Timer(timeout, lambda: (killed.append(1), p.kill()))
        timer.start()
        try:
            _, status, usage = os.wait4(p.pid, 0)
        finally:
            timer.cancel()
        seconds = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        fout.seek(0)
        ferr.seek(0)
        try:
            with open(hwm.name) as f:
                peak_kb = float(f.read().strip() or "nan")  # kB
        except (OSError, ValueError):  # killed before it could write: fall back to rusage
            peak_kb = usage.ru_maxrss
        finally:
            os.unlink(hwm.name)
        return Run(p.returncode, fout.read(), ferr.read().decode("utf-8", "replace"), seconds,
                   peak_kb / 1024.0, bool(killed))


#: runs ``orthopost.cli.main(argv[2:])`` and, however it ends, writes its VmHWM (kB) to argv[1]
_HWM_WRAPPER = """
import sys
out, sys.argv = sys.argv[1], ["orthopost", *sys.argv[2:]]
try:
    from orthopost.cli import main
    main()
finally:
    with open("/proc/self/status") as f:
        kb = next(line.split()[1] for line in f if line.startswith("VmHWM:"))
    with open(out, "w") as f:
        f.write(kb)
"""


def hsm_program(n_lines: int, seed: int = 0) -> str:
    """A CAM-like finishing program of ``n_lines`` lines (bench/gen_hsm.py)."""
    return gen_hsm().generate(n_lines, seed=seed)
