"""Batch validation: many programs on all cores, or on a Dask cluster.

Each file runs in a worker and comes back as its report object
(:func:`orthopost.outputs.report.file_report`), never as arrays.  A worker
streams its file through the pipeline in chunks, as ``orthopost check`` does
(``orthopost.check(..., stream=True)``; with ``post_dir`` the streamed
``orthopost.post``): its memory is bounded by ``Options.chunk_samples``, not by
the file's length, and its report is the one ``orthopost check`` gives for the
same file and options.  One file's error, time-out or crash never stops the
batch — it gets a report saying what happened (``RN`` codes) and the rest go on.

Local pool
    ``jobs`` worker processes forked by a ``forkserver`` context's server
    (:func:`start_workers`): a fresh interpreter, started by the parent with the
    environment variables of :data:`THREAD_VARS` set to 1 (BLAS, OpenMP and numba
    pools of one thread, read as it imports numpy and numba), that imports the
    pipeline and numba and loads the compiled kernels once
    (``set_forkserver_preload``, :mod:`orthopost._batch_server`), then forks each
    worker from that state.  Nothing is inherited from the parent (as with
    ``spawn``), the start-up is paid once per batch instead of once per worker,
    and a worker that replaces a crashed or timed-out one starts in milliseconds.
    Where the fork server cannot be ours (one is running already, started by
    other code of the same process, or it fails to start), the workers are
    started with ``spawn`` and start up by themselves, as before.  A worker's
    numba runs one thread (its pool is one thread, ``NUMBA_NUM_THREADS=1``; where
    it is not, :func:`orthopost._jit.set_threads` ``(1)``), and each
    file runs on the worker's one thread (``Options.prefetch = 0``: no stage
    threads; the batch's parallelism is its workers).  Each worker runs
    :data:`WARM_UP_PROGRAM` before its first file (with the kernels loaded by
    the server, a few milliseconds), and ends with ``os._exit`` once the parent
    has no more files (no teardown to wait for); the server, stopped and waited
    for at the end of the batch, too.  The parent hands
    out one file at a time, largest first (:func:`longest_first`), and watches the
    clock: a worker that overruns ``timeout`` (counted from when it starts the
    file, so a fresh worker's start-up is not the file's) is terminated and replaced, and
    a worker that dies (segfault, out-of-memory kill) is replaced; in both
    cases its file is reported and the batch goes on.  A worker whose resident
    memory after a file exceeds ``worker_memory`` is replaced too, so that
    memory a run leaves behind cannot add up over thousands of files.

Dask
    With ``scheduler="tcp://host:port"`` the files are mapped over a running
    ``distributed`` cluster (extra ``orthopost[dask]``), largest first.  Every
    worker process of the cluster runs :data:`WARM_UP_PROGRAM` before the files
    are submitted, so the time limit does not count numba's compile or cache load
    (a worker that joins later warms up on its first file).  A time-out there
    reports the file and cancels its task; a task's worker thread cannot be
    interrupted mid-file, so prefer the local pool when time-outs matter.
    Every task runs its file on the task's own thread (``Options.prefetch = 0``)
    and pins numba's threads to one (``set_threads(1)``); the BLAS pools of a
    running cluster are its own: start its workers with the variables of
    :data:`THREAD_VARS` set to 1.
"""

from __future__ import annotations

import dataclasses
import glob
import multiprocessing as mp
import os
import sys
import threading
import time
from dataclasses import dataclass
from multiprocessing.connection import wait
from pathlib import Path

from .diagnostics import make

__all__ = ["BatchOptions", "collect", "run_batch", "check_one", "start_workers", "stop_workers",
           "NC_SUFFIXES", "THREAD_VARS"]

#: file endings taken when a folder is given
NC_SUFFIXES = (".ngc", ".nc", ".tap", ".gcode", ".cnc")

#: environment variables that size the thread pools of BLAS, OpenMP and numba: set to 1 in
#: every local worker (a spawned process reads them when it imports numpy or numba)
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
               "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMBA_NUM_THREADS")


@dataclass(frozen=True)
class BatchOptions:
    """How to run a batch.

    ``machine_file`` is a path (or None for the embedded default) rather than a
    Machine, so that workers load it themselves; ``post_dir`` writes each
    passing file's joint-space program there as ``<stem>.joints.ngc``.
    """

    machine_file: str | None = None
    options: object = None  # pipeline.Options; None = defaults
    post_dir: str | None = None
    timeout: float | None = None  # s per file, from when its worker starts it
    jobs: int = 0  # 0 = os.cpu_count()
    scheduler: str | None = None  # tcp://host:port for Dask
    #: MB: a local worker whose resident memory after a file exceeds this is replaced by a
    #: fresh one before its next file (0 = never); a guard against memory a run leaves behind
    worker_memory: float = 4096.0
    #: the function a worker runs per file, ``runner(path, options) -> report``; must be
    #: importable by module and name (spawned workers unpickle it); tests inject faults here
    runner: object = None


def collect(paths) -> tuple[list[str], list]:
    """Expand folders (recursively, :data:`NC_SUFFIXES`) and globs into a sorted file list.

    Returns the files and an ``IO001`` diagnostic for every argument that names nothing.
    """
    out, diags = [], []
    for p in paths:
        p = str(p)
        if os.path.isdir(p):
            found = sorted(str(f) for f in Path(p).rglob("*")
                           if f.is_file() and f.suffix.lower() in NC_SUFFIXES)
        elif os.path.exists(p) or p == "-":
            found = [p]
        else:
            found = sorted(glob.glob(p, recursive=True))
            found = [f for f in found if os.path.isfile(f)]
        if not found:
            diags.append(make("IO001", f"no such file, folder or matching file: {p}", file=p))
        out.extend(found)
    seen, unique = set(), []
    for f in out:
        key = os.path.abspath(f)
        if key not in seen:
            seen.add(key)
            unique.append(f)
    return unique, diags


# -- one file (runs in a worker) --------------------------------------------------

_MACHINES: dict = {}


def _machine(path):
    if path not in _MACHINES:
        from .machine import load_machine

        _MACHINES[path] = load_machine(path)  # (machine or None, diagnostics)
    return _MACHINES[path]


def check_one(path: str, bo: BatchOptions) -> dict:
    """Run one file, streamed, and return its report object (what a worker sends back).

    The file goes through :func:`orthopost.check` with ``stream=True`` (with
    ``bo.post_dir``, :func:`orthopost.post` with ``stream=True``, writing only
    the joint-space program, ``<post_dir>/<stem>.joints.ngc``, and only when
    every check passes): the report is the ``orthopost check`` report of the
    file; a passing file's also has ``post`` (the program written, or None)
    and the diagnostics of writing it (IO004 / IO005 make its verdict
    ``error``).  The program is written chunk by chunk as the checks go: a file
    whose checks fail costs the writer's work up to the chunk of its first
    error, where the program is dropped.
    """
    from .api import check, post
    from .pipeline import Options

    machine, mdiags = _machine(bo.machine_file)
    if machine is None:  # invalid, or changed since the parent read it: never the default instead
        from .outputs.report import invalid_file_report

        return invalid_file_report(path, mdiags)
    options = bo.options or Options()
    if not bo.post_dir:
        return check(path, machine=machine, options=options, stream=True).to_dict()
    out = str(Path(bo.post_dir) / (Path(path).stem + ".joints.ngc"))
    rep = post(path, out, machine=machine, options=options, stream=True)
    report = rep.to_dict()  # the checks' report: the Summary's diagnostics only
    if report["verdict"] == "pass":
        from .outputs.report import verdict

        checked = {id(d) for d in rep.summary.diagnostics}
        found = [d for d in rep.diagnostics if id(d) not in checked]  # writing the program
        report["post"] = out if out in rep.written else None
        report["diagnostics"].extend(d.to_dict() for d in found)
        report["verdict"] = verdict([*rep.summary.diagnostics, *found])
    return report


def _run_one(path: str, bo: BatchOptions) -> dict:
    """The worker's body: the runner on one file; an exception is orthopost's bug,
    reported on this file only (RN003).  numba's thread count is per thread: set here,
    in the thread that runs the file (a Dask task's, or the local worker's)."""
    try:
        _one_numba_thread()
        return (bo.runner or check_one)(path, bo)
    except Exception as exc:
        return _failed(path, "RN003", f"internal error: {type(exc).__name__}: {exc}")


def _one_numba_thread() -> None:
    """Pin numba's threads to one in this thread (:func:`orthopost._jit.set_threads`),
    unless numba's pool has one thread anyway (``NUMBA_NUM_THREADS=1``, as in a local
    worker): then nothing is done, and numba's thread pool is not started for nothing."""
    import numba

    if numba.config.NUMBA_NUM_THREADS > 1:
        from ._jit import set_threads

        set_threads(1)


def _failed(path: str, code: str, message: str) -> dict:
    from .outputs.report import invalid_file_report

    return invalid_file_report(path, [make(code, message, file=path)])


def longest_first(files) -> list[int]:
    """Indices of ``files`` by size, largest first (ties, and files that cannot be read,
    in the order given): the order workers get them, so that a long file does not start
    last and keep one worker busy while the others wait (a file's time grows with its
    size; equal files come in their order)."""
    def size(i):
        try:
            return os.path.getsize(files[i])
        except (OSError, ValueError):
            return 0

    return sorted(range(len(files)), key=lambda i: -size(i))


# -- local pool --------------------------------------------------------------------

def _worker(conn, bo):
    """A local worker: pin the thread pools, import what a file needs, then run files as
    they come.  Messages back: ``(index, None, 0)`` as a file starts (its time limit
    counts from there, not from the worker's start-up) and ``(index, report, MB resident)``
    when it is done."""
    for var in THREAD_VARS:
        os.environ[var] = "1"
    try:
        from . import api  # noqa: F401  (start-up, outside the first file's time limit)

        _one_numba_thread()
        _warm_up(bo)
    except Exception:  # reported per file by _run_one
        pass
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            break
        if msg is None:
            break
        index, path = msg
        conn.send((index, None, 0.0))
        report = _run_one(path, bo)
        conn.send((index, report, _resident_mb()))
    _leave()


def _leave() -> None:
    """End a worker whose files are all sent back without the interpreter's teardown:
    with numpy and numba loaded it takes 0.15-0.45 s of garbage collection, which the
    parent, joining its workers, would wait for at the end of every batch.  Nothing is
    lost: the reports went through the pipe, the warm-up's folder is gone, numba writes
    its cache as it compiles."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, OSError, ValueError):
            pass
    os._exit(0)


#: a short program with the motions CAM output has (rapids, lines, arcs in two planes, a
#: helix, a dwell), which every worker runs once before its first file: numba compiles
#: (first run after an install: tens of seconds) or loads (~0.5 s) the kernels then, in the
#: worker's start-up and not inside the first file's ``--timeout``
WARM_UP_PROGRAM = """G21 G90 G17 G94 G64 P0.01
G0 X0 Y0 Z20
G1 Z0 F600
G1 X10 Y5 F1200
X20
G2 X30 Y5 I5 J0
G3 X30 Y15 R5
G18 G2 X20 Z0 I-5 K0
G17 G2 X30 Y15 Z2 I5 J5
G4 P0.1
G0 Z20
M2
"""


def _warm_up(bo) -> None:
    """Run :data:`WARM_UP_PROGRAM` as a file of the batch would run (same machine, options
    and outputs), into a temporary folder; its outcome is discarded."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="orthopost-warm-up-") as folder:
        prog = Path(folder) / "warm-up.ngc"
        prog.write_text(WARM_UP_PROGRAM)
        warm = dataclasses.replace(bo, post_dir=folder if bo.post_dir else None, runner=None)
        check_one(str(prog), warm)


def _resident_mb() -> float:
    """This process's resident memory now, MB (0 where /proc is not there)."""
    try:
        with open("/proc/self/status") as f:
            return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:")) / 1024.0
    except (OSError, StopIteration, ValueError):
        return 0.0


#: seconds a worker may take to start (imports, numba's compile on the first run after an
#: install: tens of seconds, the warm-up) before its first file's --timeout begins
STARTUP_LIMIT = 600.0


class _Slot:
    """One worker process, the file it is on, and when it started it."""

    def __init__(self, ctx, bo):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker, args=(child, bo), daemon=True)
        self.proc.start()
        child.close()
        self.task = None  # (index, path)
        self.started = 0.0

    def give(self, index, path):
        self.task = (index, path)
        # the file's clock starts when the worker says it starts the file (after its
        # start-up and warm-up); until then only a hung start-up is bounded
        self.started = time.monotonic() + STARTUP_LIMIT
        self.conn.send(self.task)

    def kill(self):
        self.proc.terminate()
        self.proc.join(5)
        if self.proc.is_alive():  # pragma: no cover - terminate is not always enough
            self.proc.kill()
            self.proc.join()
        self.conn.close()


def _slot_outcome(s: _Slot, ready, now: float, bo: BatchOptions):
    """What happened to a busy slot: (report or None, whether to replace the worker)."""
    path = s.task[1]
    if s.conn in ready:
        try:
            _, report, resident = s.conn.recv()
        except (EOFError, OSError):
            pass
        else:
            if report is None:  # the worker starts the file: its time limit starts now
                s.started = now
                return None, False
            return report, bool(bo.worker_memory) and resident > bo.worker_memory
    if s.conn in ready or s.proc.sentinel in ready:
        s.proc.join(5)
        return _failed(path, "RN002", f"worker process died (exit code {s.proc.exitcode})"), True
    if bo.timeout and now - s.started >= bo.timeout:
        return _failed(path, "RN001", f"time limit of {bo.timeout:g} s exceeded"), True
    return None, False


def _one_thread_per_file(bo: BatchOptions) -> BatchOptions:
    """``bo`` with the streamed run's stage threads off (``Options.prefetch = 0``): a
    batch gets its parallelism from its workers, one thread each.  The threads overlap a
    file's stages on spare cores; in a batch on every core there are none, and the
    hand-overs cost 10-15 % more CPU per file (measured, 16 files of 50 k lines on 2
    workers).  The reports are the same either way."""
    from .pipeline import Options

    options = bo.options or Options()
    if options.prefetch <= 0:
        return bo
    return dataclasses.replace(bo, options=dataclasses.replace(options, prefetch=0))


# -- the fork server ------------------------------------------------------------------

#: whether this process started the fork server that is running (and so owns it: it was
#: started with :data:`THREAD_VARS` at 1 and :mod:`orthopost._batch_server` preloaded)
_OWN_SERVER = False


def _forkserver():
    """multiprocessing's fork server object of this process, or None where its layout is
    not the one known here (then the pool uses spawn)."""
    try:
        from multiprocessing import forkserver

        fs = forkserver._forkserver
        fs._forkserver_pid, fs._preload_modules, fs.ensure_running, fs._stop  # noqa: B018
        return fs
    except (ImportError, AttributeError):
        return None


def _with_env(values: dict, fn):
    """``fn()`` with the environment variables ``values`` set, then put back as they were."""
    saved = {v: os.environ.get(v) for v in values}
    os.environ.update(values)
    try:
        return fn()
    finally:
        for v, old in saved.items():
            if old is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = old


def start_workers(post: bool = False) -> bool:
    """Start the local pool's fork server now, so that its start-up runs while the caller
    does its own (the CLI calls this before it reads the machine file and scans the paths;
    :func:`run_batch` calls it anyway).  Returns whether the pool will fork from it.

    The server is a fresh interpreter (``python -c``, as multiprocessing starts it) with
    :data:`THREAD_VARS` set to 1 and the parent's ``sys.path`` (``PYTHONPATH``); it imports
    :mod:`orthopost._batch_server`, which loads the pipeline, numba and the kernels that
    :data:`WARM_UP_PROGRAM` needs (``post``: those of the joint-space program's writer too)
    on the default machine, then waits for the parent's requests to fork a worker.  This
    call does not wait for that: the first worker's start does.  A server running already
    that this module did not start is left alone (False: the pool spawns its workers).
    """
    global _OWN_SERVER
    import json

    fs = _forkserver()
    if fs is None:
        return False
    if fs._forkserver_pid is not None:  # started already: by this module, or by other code
        return _OWN_SERVER
    from . import _batch_server

    spec = json.dumps({"package": os.path.dirname(os.path.abspath(__file__)), "post": bool(post)})
    env = {v: "1" for v in THREAD_VARS}
    env[_batch_server.KEY] = spec
    env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if isinstance(p, str) and p)
    preload = fs._preload_modules
    try:
        fs.set_forkserver_preload([_batch_server.__name__])
        _with_env(env, fs.ensure_running)
    except Exception:
        _OWN_SERVER = False
        return False
    finally:  # read at the server's start only: other code's fork servers get their own
        fs._preload_modules = preload
    _OWN_SERVER = True
    return True


def stop_workers() -> None:
    """Stop the fork server :func:`start_workers` started and wait for it (its exit is an
    ``os._exit``: milliseconds).  Nothing happens when there is none."""
    global _OWN_SERVER
    if not _OWN_SERVER:
        return
    _OWN_SERVER = False
    fs = _forkserver()
    try:
        fs._stop()
    except (OSError, ChildProcessError):
        pass


def _kill_server() -> None:
    """Kill our fork server (one that does not answer); :func:`stop_workers` reaps it."""
    import signal

    fs = _forkserver()
    if _OWN_SERVER and fs is not None and fs._forkserver_pid is not None:
        try:
            os.kill(fs._forkserver_pid, signal.SIGKILL)
        except OSError:
            pass


def _server_warm_up(post: bool) -> None:
    """In the fork server (:mod:`orthopost._batch_server`): import what a file needs and run
    :data:`WARM_UP_PROGRAM` once on the default machine (checked; ``post``: posted too),
    so that numba's kernels are loaded (or compiled, on a fresh install) before any worker
    is forked.  Numba's thread pool is not started here (:func:`_worker` pins it after the
    fork), no machine file is kept (a worker loads the batch's machine file itself; the
    embedded default machine, which cannot change, is), and no
    thread is left running (a fork copies only the forking thread)."""
    global _WARMED_BY
    from . import api  # noqa: F401

    _warm_up(_one_thread_per_file(BatchOptions(post_dir="-" if post else None)))
    for path in [p for p in _MACHINES if p is not None]:  # the embedded default cannot change
        del _MACHINES[path]
    _WARMED_BY = os.getpid()


#: the pid of the fork server whose warm-up this process inherited (None: not forked from
#: a warmed server); a worker reads it to know where its kernels came from
_WARMED_BY = None


def _slots(bo: BatchOptions, n: int) -> tuple[object, list]:
    """``(context, n started workers)``: forked by our fork server if it is ours, else (or
    if forking fails) spawned with :data:`THREAD_VARS` at 1 in their environment."""
    if start_workers(bool(bo.post_dir)):
        ctx = mp.get_context("forkserver")
        slots: list = []
        failed: list = []

        def fork():
            try:
                for _ in range(n):
                    slots.append(_Slot(ctx, bo))
            except Exception as exc:  # the server died (or was killed below)
                failed.append(exc)

        # the first start waits for the server's start-up: bounded like a spawned worker's
        # (STARTUP_LIMIT); a server that does not answer by then is killed
        thread = threading.Thread(target=fork, name="orthopost-batch-fork", daemon=True)
        thread.start()
        thread.join(STARTUP_LIMIT)
        if thread.is_alive():
            _kill_server()
            thread.join()
        if not failed and len(slots) == n:
            return ctx, slots
        for s in slots:
            s.kill()
        stop_workers()
    ctx = mp.get_context("spawn")
    env = {v: "1" for v in THREAD_VARS}  # inherited by the spawned workers
    return ctx, _with_env(env, lambda: [_Slot(ctx, bo) for _ in range(n)])


def _new_slot(ctx, bo: BatchOptions) -> "_Slot":
    """A worker to replace one (a fork from the server, or spawned like the first ones)."""
    return _with_env({v: "1" for v in THREAD_VARS}, lambda: _Slot(ctx, bo))


def _run_local(files, bo: BatchOptions, progress):
    n = max(1, min(bo.jobs or os.cpu_count() or 1, len(files)))
    ctx, slots = _slots(bo, n)
    results: list = [None] * len(files)
    queue = [(i, files[i]) for i in longest_first(files)][::-1]  # popped from the end
    try:
        for s in slots:
            if queue:
                s.give(*queue.pop())
        while any(s.task for s in slots):
            busy = [s for s in slots if s.task]
            timeout = None
            if bo.timeout:
                now = time.monotonic()
                timeout = max(0.0, min(s.started + bo.timeout - now for s in busy))
            ready = wait([s.conn for s in busy] + [s.proc.sentinel for s in busy], timeout)
            now = time.monotonic()
            for i, s in enumerate(slots):
                if not s.task:
                    continue
                done, restart = _slot_outcome(s, ready, now, bo)
                if done is None:
                    continue
                results[s.task[0]] = done
                progress(done)
                if restart:
                    s.kill()
                    slots[i] = s = _new_slot(ctx, bo)
                s.task = None
                if queue:
                    s.give(*queue.pop())
    finally:
        for s in slots:
            try:
                s.conn.send(None)
            except (OSError, ValueError):
                pass
        for s in slots:
            s.proc.join(5)
            if s.proc.is_alive():
                s.kill()
    return results


# -- Dask ---------------------------------------------------------------------------

def _run_dask(files, bo: BatchOptions, progress):
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise RuntimeError("--scheduler needs the Dask extra: pip install 'orthopost[dask]'") from None
    results: list = [None] * len(files)
    with Client(bo.scheduler, timeout="30s") as client:
        _dask_warm_up(client, bo)
        futures = {client.submit(_run_one, files[i], bo, pure=False, priority=-rank): i
                   for rank, i in enumerate(longest_first(files))}
        # A cluster runs tasks when it has room: the time limit applies to the batch as a whole,
        # scaled by how many rounds of files the cluster's threads need.
        deadline = None
        if bo.timeout:
            threads = max(1, sum(client.nthreads().values()))
            deadline = bo.timeout * -(-len(files) // threads) + 5.0
        remaining = set(futures)
        try:
            for fut in as_completed(list(futures), timeout=deadline):
                i = futures[fut]
                remaining.discard(fut)
                if fut.status == "finished":
                    results[i] = fut.result()
                else:
                    results[i] = _failed(files[i], "RN002", f"task failed on the cluster: {fut.exception()!r}")
                progress(results[i])
        except TimeoutError:
            for fut in remaining:
                i = futures[fut]
                results[i] = _failed(files[i], "RN001", f"time limit of {bo.timeout:g} s exceeded")
                progress(results[i])
                fut.cancel()
    return results


def _dask_warm_up(client, bo: BatchOptions) -> None:
    """Run :data:`WARM_UP_PROGRAM` once in every worker process of the cluster (a task
    pinned to each worker), and wait for them (at most :data:`STARTUP_LIMIT`) before the
    files are submitted, so that the time limit does not count numba's compile or cache
    load, as in the local pool.  A worker that joins later warms up on its first file.
    A warm-up that fails is ignored: the files report what goes wrong."""
    from distributed import wait as dask_wait

    workers = list(client.nthreads())  # every worker's address
    warm = [client.submit(_warm_up_task, bo, pure=False, workers=[w], allow_other_workers=False)
            for w in workers]
    if warm:
        try:
            dask_wait(warm, timeout=STARTUP_LIMIT)
        except TimeoutError:
            pass
        for fut in warm:
            fut.cancel()


def _warm_up_task(bo: BatchOptions) -> None:
    """A Dask worker's warm-up (:func:`_warm_up`, numba's threads pinned as for a file)."""
    try:
        _one_numba_thread()
        _warm_up(bo)
    except Exception:  # reported per file by _run_one
        pass


def run_batch(files: list[str], bo: BatchOptions, progress=lambda report: None) -> list[dict]:
    """Check every file; return their report objects in the order of ``files``.

    ``progress(report)`` is called as each file finishes (in completion order).
    """
    if not files:
        stop_workers()
        return []
    bo = _one_thread_per_file(bo)
    if bo.scheduler:
        return _run_dask(files, bo, progress)
    try:
        return _run_local(files, bo, progress)
    finally:
        stop_workers()
