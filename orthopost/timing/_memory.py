"""Large working arrays of the time law: pages reused across windows, or not asked to be huge.

A streamed run plans one window of ~200 k samples at a time; its working arrays (the
iterates' (5, n) blocks, the caps, the step lengths, ~30 MB a window) were fresh memory
every window, and their page faults and the kernel's zeroing of the fresh pages were a
tenth of the law's CPU time.  Arrays of :data:`POOL_BYTES` up to :data:`MIN_BYTES` come
from :class:`orthopost._buffers.Recycler` pools (one per power-of-two size class): a
buffer is handed out again only when no array refers to it any more (a plan's outputs
that are views of it keep it), so nothing in use is ever overwritten.

numpy asks the kernel for transparent huge pages (``madvise(MADV_HUGEPAGE)``) on every
allocation of 4 MB or more. Where THP ``defrag`` is ``madvise`` (as on this project's
machine), every first touch of such an array may stall in direct memory compaction: the law's
full-length arrays cost more system time than its arithmetic (docs/time-law.md §7).
:func:`empty` maps arrays of at least :data:`MIN_BYTES` (a whole-file run's) anonymously
(``mmap``, no advice: ordinary pages, or huge ones if the system gives them to every
mapping) and frees them with the array, like numpy's own.
"""

from __future__ import annotations

import mmap
import threading

import numpy as np

#: Arrays at least this large are mapped by :func:`empty` (smaller ones: pooled or ``np.empty``).
MIN_BYTES = 16 << 20

#: Arrays at least this large (and below MIN_BYTES) come from the pools.
POOL_BYTES = 1 << 20

#: Buffers each size class keeps (a window's arrays of one class, times the windows alive
#: at once in a streamed run: the one planned, the chunks still checked or written).
POOL_KEEP = 16

#: False: always ``np.empty`` (for comparisons in the bench).
ENABLED = True

_POOLS: dict = {}
_LOCK = threading.Lock()


def _pool(size: int):
    from .._buffers import Recycler

    cls = int(size).bit_length()
    with _LOCK:
        pool = _POOLS.get(cls)
        if pool is None:
            pool = _POOLS[cls] = Recycler(keep=POOL_KEEP)
    return pool


def empty(shape, dtype=np.float64) -> np.ndarray:
    """An uninitialised, writable, C-contiguous array, as ``np.empty(shape, dtype)``."""
    dtype = np.dtype(dtype)
    shape = (shape,) if np.isscalar(shape) else tuple(shape)
    size = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if not ENABLED or size < POOL_BYTES:
        return np.empty(shape, dtype)
    if size < MIN_BYTES:
        buf = _pool(size).take(size)
        return buf.view(np.uint8)[:size].view(dtype).reshape(shape)
    return np.frombuffer(mmap.mmap(-1, size), dtype=dtype).reshape(shape)
