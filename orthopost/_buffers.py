"""Output storage of the per-sample stages, handed out again once nothing refers to it.

A streamed run computes a window of ~200 k samples at a time; densify's and the
kinematics stage's outputs are ~100 and ~280 bytes per sample, fresh memory every
window.  On this kind of VM the page faults and the kernel's zeroing of fresh pages
cost as much as the stages' arithmetic (docs/performance.md, "Densify, kinematics,
checks").  A :class:`Recycler` keeps a few large buffers; a stage carves its output
arrays out of one (views: their ``base`` is the buffer) and hands it out again only
when no array refers to it any more (its reference count, which every view holds,
is back to the pool's own).  So a window's outputs reuse the pages of a window that is
gone, and nothing still in use is ever overwritten.  Small requests (tests, short
programs) get plain ``np.empty``.
"""

from __future__ import annotations

import gc
import sys
import threading

import numpy as np

__all__ = ["Recycler"]

#: below this many bytes a request is a plain np.empty (nothing to gain)
MIN_BYTES = 1 << 20
#: above this many bytes too: a whole-file run's outputs (up to GBs) are not kept after it
#: (a streamed window's are ~25 MB for densify and ~70 MB for the kinematics stage); so a
#: pool holds at most ``keep`` x 160 MB (with the headroom), mostly far less
MAX_BYTES = 1 << 27


class Recycler:
    """At most ``keep`` float64 buffers, each handed out again when it is free.

    :meth:`take` returns a 1-D float64 array of at least the bytes asked for (a
    buffer of the pool that nothing refers to and that is at most twice that size,
    or a new one with 25 % headroom, which joins the pool while it has room or
    replaces a free buffer).  The caller carves its arrays out of it with slices,
    ``reshape`` and ``view`` (which keep the buffer as their base) and drops its own
    reference.  Thread-safe.
    """

    def __init__(self, keep: int = 4):
        self._keep = int(keep)
        self._bufs: list[np.ndarray] = []
        self._lock = threading.Lock()

    def _free(self, i: int) -> bool:
        # the list's reference and getrefcount's argument: no view, no caller holds it
        return sys.getrefcount(self._bufs[i]) <= 2

    def take(self, nbytes: int) -> np.ndarray:
        """A float64 buffer of at least ``nbytes`` bytes (contents undefined)."""
        nbytes = int(nbytes)
        if not MIN_BYTES <= nbytes <= MAX_BYTES:
            return np.empty(-(-nbytes // 8))
        with self._lock:
            for attempt in range(2):
                free = [i for i in range(len(self._bufs)) if self._free(i)]
                fits = [i for i in free if nbytes <= self._bufs[i].nbytes <= 2 * nbytes]
                if fits:
                    i = min(fits, key=lambda i: self._bufs[i].nbytes)
                    return self._bufs[i]
                if attempt or len(free) == len(self._bufs):
                    break
                # a view may be held only by garbage in a reference cycle (a closure
                # that refers to itself, e.g. timing.verify's): the young generations'
                # collection (well under a millisecond) frees it
                gc.collect(1)
            buf = np.empty(-(-nbytes * 5 // 4 // 8))
            if len(self._bufs) < self._keep:
                self._bufs.append(buf)
            elif free:
                self._bufs[free[0]] = buf  # the free one that does not fit goes
            return buf

    def clear(self) -> None:
        """Forget every buffer (those still in use live on with their arrays)."""
        with self._lock:
            self._bufs.clear()
