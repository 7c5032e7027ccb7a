"""Fault-injecting runners for batch tests (importable, so spawned workers can unpickle them)."""

import os
import time

from orthopost.batch import check_one


def crash_or_hang(path, bo):
    name = os.path.basename(path)
    if name.startswith("crash"):
        os._exit(9)  # the worker dies as a segfault or an OOM kill would
    if name.startswith("hang"):
        time.sleep(3600)
    if name.startswith("raise"):
        raise RuntimeError("boom")
    return check_one(path, bo)


# -- probes: runners that report on the worker itself ------------------------------------

def _vmhwm_mb() -> float:
    """Peak resident memory of this process so far, MB (VmHWM: this process only)."""
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmHWM:")) / 1024.0


def threads_probe(path, bo):
    """What a worker's thread pools are sized to: numba's in the thread that runs the file
    and in a thread it starts (numba's count is per thread: a new thread starts at
    NUMBA_NUM_THREADS), and the BLAS / OpenMP variables."""
    import threading

    import numba

    from orthopost.batch import THREAD_VARS

    seen = {}
    t = threading.Thread(target=lambda: seen.setdefault("new", numba.get_num_threads()))
    t.start()
    t.join()
    return {"file": path, "verdict": "pass", "numba": numba.get_num_threads(),
            "numba_new_thread": seen["new"], "numba_max": numba.config.NUMBA_NUM_THREADS,
            "env": {v: os.environ.get(v) for v in THREAD_VARS}}


def peak_probe(path, bo):
    """The batch's own runner on the file, then the worker's peak RSS (MB) in the report."""
    report = check_one(path, bo)
    report["peak_mb"] = _vmhwm_mb()
    return report


def whole_file_peak_probe(path, bo):
    """The control: the file run whole (every stage's arrays at once), then the peak RSS."""
    from orthopost.outputs.report import file_report
    from orthopost.pipeline import run

    report = file_report(run(path, None, bo.options))
    report["peak_mb"] = _vmhwm_mb()
    return report


def pid_probe(path, bo):
    """Which worker process ran the file."""
    return {"file": path, "verdict": "pass", "pid": os.getpid()}


def whole_read_peak_probe(path, bo):
    """The control of the interpreter's share: the file streamed as before it was read in
    pieces (interpreted whole, ``_stream_run.PIECE_BYTES = 0``), then the peak RSS."""
    import orthopost._stream_run as sr

    sr.PIECE_BYTES = 0
    return peak_probe(path, bo)


def warm_probe(path, bo):
    """Which of the chain's compiled-kernel modules this worker has loaded before its
    first file starts (the warm-up at start-up loads them; a cold worker has none)."""
    import sys

    mods = ("orthopost.gcode._lex_kernels", "orthopost.timing._kernels",
            "orthopost.kinematics._stage_kernels", "orthopost.checks._kernels",
            "orthopost._densify_kernels")
    return {"file": path, "verdict": "pass", "loaded": [m for m in mods if m in sys.modules]}


def order_probe(path, bo):
    """When the worker started the file (ns, monotonic) and the streamed run's prefetch."""
    from orthopost.pipeline import Options

    return {"file": path, "verdict": "pass", "t": time.monotonic_ns(),
            "prefetch": (bo.options or Options()).prefetch}


def leave_probe(path, bo):
    """Writes to stdout without a newline (left in the buffer) and registers an atexit
    handler that would write a marker file next to the program."""
    import atexit
    import sys

    sys.stdout.write(f"[probe {os.path.basename(path)}]")
    atexit.register(lambda: open(path + ".atexit", "w").close())
    return {"file": path, "verdict": "pass"}


def fork_probe(path, bo):
    """Where the worker comes from: its parent (the fork server, or the batch's process),
    whether it inherited a warmed server's state, the parent's thread count and thread
    pool variables (/proc), the worker's own environment."""
    from orthopost import batch

    ppid = os.getppid()
    with open(f"/proc/{ppid}/status") as f:
        threads = next(int(line.split()[1]) for line in f if line.startswith("Threads:"))
    with open(f"/proc/{ppid}/environ", "rb") as f:
        env = dict(e.split("=", 1) for e in f.read().decode().split("\0") if "=" in e)
    return {"file": path, "verdict": "pass", "pid": os.getpid(), "ppid": ppid,
            "warmed_by": batch._WARMED_BY, "parent_threads": threads,
            "parent_env": {v: env.get(v) for v in batch.THREAD_VARS}}
