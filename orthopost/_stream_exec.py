"""How a streamed run executes: its worker thread and its heap (docs/architecture.md "Chunks").

:func:`prefetched` advances a generator on a worker thread a bounded number of items
ahead of its caller (the streamed run's chunks ahead of the writers);
:func:`release_memory` hands the freed heap back to the system when the resident size
has grown past a :class:`TrimBudget`; :func:`keep_heap` sets glibc's allocator up so
that the chunks' arrays reuse the heap instead of fresh pages.  No numerics here.
"""

from __future__ import annotations

import functools
import os

__all__ = ["prefetched", "release_memory", "keep_heap", "name_os_thread", "TrimBudget", "TRIM_SLACK",
           "TRIM_WARMUP", "HEAP_OPTIONS"]

class _Raised:
    """An exception of the worker thread, to be raised again in the caller's."""

    def __init__(self, exc: BaseException):
        self.exc = exc


_END = object()


def prefetched(items, depth: int = 1, *, name: str = "orthopost-chunks",
               lockstep: bool = False):
    """Iterate the generator ``items``, advanced on a worker thread ``depth`` items ahead.

    The worker (a thread called ``name``) runs ``next(items)`` and hands each item over
    through a queue of ``depth`` places, so at most ``depth`` finished items wait while
    it computes the next: memory stays bounded, and the caller gets the items in their
    order.  With ``lockstep`` (a stage of the streamed run's pipeline) the worker starts
    the next item only once the caller has taken the last one: at most one item is
    made ahead of the caller's, finished or in the making.  An
    exception in ``items`` is raised in the caller at that point of the sequence
    (the worker never prints).  When the caller stops early -- ``close()``, an
    exception of its own, a Ctrl-C (which Python delivers to the main thread) -- the
    worker finishes the item it is computing, closes ``items`` (its ``finally``
    clauses run) and ends; it is a daemon thread, so an interrupted program exits
    without waiting for it.  The worker starts at the first ``next()``.
    """
    import queue
    import threading

    handoff: queue.Queue = queue.Queue(maxsize=max(1, int(depth)))
    stop = threading.Event()

    def put(item) -> bool:
        while not stop.is_set():
            try:
                handoff.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def taken() -> bool:
        """Wait until the caller has taken what was handed over (``lockstep``)."""
        with handoff.all_tasks_done:
            while handoff.unfinished_tasks:
                if stop.is_set():
                    return False
                handoff.all_tasks_done.wait(0.1)
        return True

    def work():
        name_os_thread(name)
        try:
            for item in items:
                if not put(item) or (lockstep and not taken()):
                    break
                del item
            else:
                put(_END)
        except BaseException as exc:  # noqa: BLE001 - handed to the caller, raised there
            put(_Raised(exc))
        finally:
            try:
                items.close()
            except BaseException:  # noqa: BLE001 - the caller has gone; nothing to tell
                pass

    worker = threading.Thread(target=work, name=name, daemon=True)
    worker.start()
    try:
        while True:
            item = handoff.get()
            handoff.task_done()
            if item is _END:
                break
            if isinstance(item, _Raised):
                raise item.exc
            yield item
            del item
        worker.join()
    finally:
        stop.set()
        while True:  # unblock a worker waiting to hand over, and drop what it made
            try:
                handoff.get_nowait()
                handoff.task_done()
            except queue.Empty:
                break


def name_os_thread(name: str) -> None:
    """Give the calling thread ``name`` in the system too (Linux ``prctl(PR_SET_NAME)``,
    the last 15 bytes of it: "orthopost-sample" is "sample"), so that ``top -H``,
    ``perf`` and ``/proc/<pid>/task/*/comm`` tell the streamed run's threads apart
    (Python 3.11 names its threads for itself only).  Elsewhere a no-op."""
    prctl = libc("prctl")
    if prctl is not None:
        short = name.removeprefix("orthopost-").encode("utf-8", "replace")[-15:]
        prctl(15, short, 0, 0, 0)  # PR_SET_NAME


@functools.cache
def libc(name: str):
    """glibc's function ``name`` through ctypes, or None where there is none (another C
    library, another system)."""
    try:
        import ctypes

        return getattr(ctypes.CDLL("libc.so.6"), name)
    except (OSError, AttributeError):
        return None


def release_memory(budget: "TrimBudget | None" = None) -> None:
    """Hand the freed heap back to the system (glibc ``malloc_trim``).

    Without a ``budget`` it trims at once (the streamed run does, once, for what the
    interpreter freed before the first chunk).  With one it trims only when the
    resident size has grown past the budget (:class:`TrimBudget`): a trim makes the
    chunks after it fault in and zero every page again (in the kernel: page faults,
    zeroing, TLB shoot-downs), so the heap the chunks free is kept for the next
    ones, and handed back only if it creeps up.  Elsewhere than on glibc a no-op.
    """
    global _TRIM
    if _TRIM is None:
        _TRIM = libc("malloc_trim") or False
    if not _TRIM:
        return
    if budget is None or budget.exceeded():
        _TRIM(0)
        if budget is not None:
            budget.trimmed()


class TrimBudget:
    """When a streamed run trims its heap: when the resident size is more than
    :data:`TRIM_SLACK` bytes per chunk sample above its peak over the first
    :data:`TRIM_WARMUP` chunks, or above its size right after the last trim.

    The first chunks fill the pipeline (every stage, the writers and their buffers take
    their working sets), so their peak is the run's steady state; the heap freed by a
    chunk is reused by the next ones without new page faults.  Only a resident size that
    creeps past the limit (the heap fragmenting) is trimmed back, so it stays flat with
    the program's length; a trim that cannot bring it below the limit (what the run
    holds has grown) moves the limit to what is left plus the slack, so the run does not
    trim, and fault its pages in again, after every chunk.  (Until 2026-12-13 the limit
    was the resident size right after the first trim plus the slack, which the chunks'
    working set exceeded: the 1 M-line post trimmed after every one of its 63 chunks and
    faulted in ~1 M pages again.)
    """

    def __init__(self, chunk_samples: int):
        self.slack = TRIM_SLACK * max(int(chunk_samples), 1)
        self.limit = None
        self.peak = 0
        self.seen = 0

    @staticmethod
    def resident() -> int:
        """Resident set size of this process, bytes (0 where /proc is missing)."""
        try:
            with open("/proc/self/statm") as f:
                return int(f.read().split()[1]) * _PAGE
        except (OSError, ValueError, IndexError):
            return 0

    def exceeded(self) -> bool:
        """Called after each chunk: whether to trim now."""
        rss = self.resident()
        self.seen += 1
        if self.seen <= TRIM_WARMUP:
            self.peak = max(self.peak, rss)
            return False
        if self.limit is None:
            self.limit = self.peak + self.slack
        return rss > self.limit

    def trimmed(self) -> None:
        """Called after each trim: the limit is at least what is left plus the slack."""
        if self.limit is not None:
            self.limit = max(self.limit, self.resident() + self.slack)


#: bytes per chunk sample the resident size of a streamed run may grow past its peak of
#: the first chunks before it trims the heap (a chunk's working set peaks at ~2 kB per
#: sample: the time law's arrays)
TRIM_SLACK = 500
#: chunks that fill the pipeline before the trim budget's limit is set (the window,
#: the plan, the checked chunk, the writers')
TRIM_WARMUP = 4

#: glibc ``mallopt`` parameters :func:`keep_heap` sets: (name, number, value)
HEAP_OPTIONS = (
    ("M_ARENA_MAX", -8, 1),  # one heap for every thread: a chunk's arrays are made and freed
    # on different threads (the stages, the writers), and each arena kept its own free memory
    ("M_MMAP_MAX", -4, 0),  # no mmap per large array: the heap serves and reuses them
    ("M_TRIM_THRESHOLD", -1, 1 << 30),  # free() does not hand the heap's top back...
    ("M_TOP_PAD", -2, 64 << 20),  # ...and the heap grows 64 MB at a time; TrimBudget trims
)


def keep_heap() -> bool:
    """Set glibc's allocator up for a streamed run's churn of chunk-sized arrays
    (:data:`HEAP_OPTIONS`, through ``mallopt``); True if it was set.

    By default glibc serves every array above its mmap threshold (128 kB rising to at
    most 32 MB) with a fresh ``mmap`` and gives it back with ``munmap`` when it is freed:
    each chunk's arrays then cost page faults, the kernel's zeroing of fresh (huge)
    pages and, in a process with threads, TLB shoot-downs at every ``munmap``; and every
    thread's arena keeps its own freed memory.  With one arena, no mmap and no automatic
    trim the chunks reuse the pages of the chunks before them; :class:`TrimBudget`
    bounds the resident size.  The command line calls it at start-up
    (``orthopost._entry``), before any thread starts; the library does not (the
    allocator is the process's).  The environment variable ``ORTHOPOST_HEAP=system``
    leaves glibc's defaults (for comparisons).  Elsewhere than on glibc a no-op.
    """
    if os.environ.get("ORTHOPOST_HEAP", "") == "system":
        return False
    mallopt = libc("mallopt")
    if mallopt is None:
        return False
    ok = True
    for _name, number, value in HEAP_OPTIONS:
        ok = mallopt(number, value) == 1 and ok
    return ok


try:
    _PAGE = os.sysconf("SC_PAGE_SIZE")
except (ValueError, OSError, AttributeError):
    _PAGE = 4096


_TRIM = None
