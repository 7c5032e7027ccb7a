"""How a streamed run executes: its worker thread and its heap (docs/architecture.md "Chunks").

:func:`prefetched` advances a generator on a worker thread a bounded number of items
ahead of its caller (the streamed run's chunks ahead of the writers);
:func:`release_memory` hands the freed heap back to the system when the resident size
has grown past a :class:`TrimBudget`.  No numerics here.
"""

from __future__ import annotations

import os

__all__ = ["prefetched", "release_memory", "TrimBudget", "TRIM_SLACK"]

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


def release_memory(budget: "TrimBudget | None" = None) -> None:
    """Hand the freed heap of the last chunk back to the system (glibc ``malloc_trim``).

    A chunk's arrays are a few MB each: glibc serves them from its heap once its
    dynamic mmap threshold has risen, and the freed heap then stays resident, so
    without trimming the resident size creeps up chunk after chunk.  But a trim
    also makes the next chunk fault in and zero every page again (in the kernel:
    up to half of a streamed check's CPU time), so with a ``budget`` it trims only
    when the resident size has grown past it (:class:`TrimBudget`).  Elsewhere
    than on glibc a no-op.
    """
    global _TRIM
    if _TRIM is None:
        try:
            import ctypes

            _TRIM = ctypes.CDLL("libc.so.6").malloc_trim
        except (OSError, AttributeError):
            _TRIM = False
    if not _TRIM:
        return
    if budget is None or budget.exceeded():
        _TRIM(0)
        if budget is not None:
            budget.trimmed()


class TrimBudget:
    """When to trim: the resident size may grow by :data:`TRIM_SLACK` bytes per chunk
    sample above what it was after the first trim (the Toolpath, the chunks in hand)
    before the next trim brings it down again; the heap kept in between is reused by
    the chunks after, without new page faults."""

    def __init__(self, chunk_samples: int):
        self.slack = TRIM_SLACK * max(int(chunk_samples), 1)
        self.limit = None

    @staticmethod
    def resident() -> int:
        """Resident set size of this process, bytes (0 where /proc is missing)."""
        try:
            with open("/proc/self/statm") as f:
                return int(f.read().split()[1]) * _PAGE
        except (OSError, ValueError, IndexError):
            return 0

    def exceeded(self) -> bool:
        return self.limit is None or self.resident() > self.limit

    def trimmed(self) -> None:
        if self.limit is None:
            self.limit = self.resident() + self.slack


#: bytes per chunk sample the resident size of a streamed run may grow before it trims
#: the heap (a chunk's working set peaks at ~2 kB per sample: the time law's arrays)
TRIM_SLACK = 1000

try:
    _PAGE = os.sysconf("SC_PAGE_SIZE")
except (ValueError, OSError, AttributeError):
    _PAGE = 4096


_TRIM = None
