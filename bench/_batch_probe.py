"""The batch breakdown of bench/e2e.py: one file's run in a batch worker, timed from inside.

:func:`timed` is a ``BatchOptions.runner`` (importable by module and name, so spawned
workers can unpickle it: e2e puts bench/ on their PYTHONPATH).  It runs the batch's own
runner (``orthopost.batch.check_one``) and adds to the report, under ``"_probe"``, when
the file started and ended (s, time.time), the worker's CPU time before it (its start-up:
imports, numba's cache loads, the warm-up program; for a worker forked by the batch's fork
server only what it did after the fork) and the file's CPU time (getrusage of the process:
every thread), when the worker process was born (s since boot), and its parent process
(the fork server, or the batch's own process for a spawned worker): when that was born and
its own CPU time so far (/proc: the server's imports, numba's cache loads, the warm-up).
:func:`main` runs a batch with it and prints the figures as JSON.
"""

from __future__ import annotations

import json
import os
import resource
import sys
import time


def _stat(pid="self") -> list[str]:
    """The fields of /proc/PID/stat after the command name (field 3 first)."""
    with open(f"/proc/{pid}/stat") as f:
        return f.read().rsplit(")", 1)[1].split()


def _born(pid="self") -> float:
    """When process ``pid`` started, s since the machine booted (/proc; 0 elsewhere)."""
    try:
        return int(_stat(pid)[19]) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError):
        return 0.0


def _own_cpu(pid) -> float:
    """User + system CPU of process ``pid`` itself so far, s (/proc; 0 elsewhere)."""
    try:
        f = _stat(pid)
        return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError):
        return 0.0


def _boot() -> float:
    """When the machine booted, s since the epoch (time.time's clock; /proc/uptime is to
    10 ms, /proc/stat's btime only to the second)."""
    try:
        with open("/proc/uptime") as f:
            return time.time() - float(f.read().split()[0])
    except (OSError, ValueError):
        return 0.0


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def timed(path, bo):
    from orthopost.batch import check_one

    t0, c0 = time.time(), _cpu()
    report = dict(check_one(path, bo))
    t1, c1 = time.time(), _cpu()
    ppid = os.getppid()
    report["_probe"] = {"pid": os.getpid(), "born": _born(), "t0": t0, "t1": t1,
                        "cpu_before": c0, "cpu": c1 - c0,
                        "ppid": ppid, "parent_born": _born(ppid), "parent_cpu": _own_cpu(ppid)}
    return report


def main() -> None:
    """``python _batch_probe.py JOBS FILES...``: the batch (the CLI's defaults: check
    ``--no-margin``), then its breakdown as one JSON object on stdout (times relative to
    this process's start)."""
    jobs, files = int(sys.argv[1]), sys.argv[2:]
    boot = _boot()
    start = boot + _born()  # this process's start on time.time's clock
    from orthopost.batch import BatchOptions, run_batch

    called = time.time()
    reports = run_batch(files, BatchOptions(jobs=jobs, runner=timed))
    returned = time.time()
    me = resource.getrusage(resource.RUSAGE_SELF)
    workers: dict = {}
    for r in reports:
        if "_probe" not in r:
            raise SystemExit(f"no probe in the report of {r['file']}: {r['diagnostics'][:1]}")
        p = r["_probe"]
        workers.setdefault(p["pid"], []).append(p)
    rows, servers = [], {}
    for runs in workers.values():
        for p in runs:
            if p["ppid"] != os.getpid():  # forked by the fork server: its start and CPU
                server = servers.setdefault(p["ppid"], {"born": boot + p["parent_born"] - start,
                                                        "cpu": 0.0})
                server["cpu"] = max(server["cpu"], p["parent_cpu"])
        runs.sort(key=lambda p: p["t0"])
        rows.append({
            "files": len(runs),
            "born": boot + runs[0]["born"] - start,
            "first": runs[0]["t0"] - start,  # start-up done: the first file starts
            "startup_cpu": runs[0]["cpu_before"],
            "busy": sum(p["t1"] - p["t0"] for p in runs),
            "cpu": sum(p["cpu"] for p in runs),
            "gaps": sum(b["t0"] - a["t1"] for a, b in zip(runs, runs[1:])),
            "last": runs[-1]["t1"] - start,
        })
    print(json.dumps({"jobs": jobs, "called": called - start, "returned": returned - start,
                      "parent_cpu": me.ru_utime + me.ru_stime, "workers": rows,
                      "servers": list(servers.values()),
                      "verdicts": [r["verdict"] for r in reports]}))


if __name__ == "__main__":
    main()
