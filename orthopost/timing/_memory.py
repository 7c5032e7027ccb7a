"""Large working arrays of the time law, in pages that are not asked to be huge.

numpy asks the kernel for transparent huge pages (``madvise(MADV_HUGEPAGE)``) on every
allocation of 4 MB or more. Where THP ``defrag`` is ``madvise`` (as on this project's
machine), every first touch of such an array may stall in direct memory compaction: the law's
full-length arrays cost more system time than its arithmetic (docs/time-law.md §7).
:func:`empty` maps arrays of at least :data:`MIN_BYTES` anonymously (``mmap``, no advice:
ordinary pages, or huge ones if the system gives them to every mapping) and frees them with
the array, like numpy's own.
"""

from __future__ import annotations

import mmap

import numpy as np

#: Arrays at least this large are mapped by :func:`empty` (smaller ones: ``np.empty``).
MIN_BYTES = 16 << 20

#: False: always ``np.empty`` (for comparisons in the bench).
ENABLED = True


def empty(shape, dtype=np.float64) -> np.ndarray:
    """An uninitialised, writable, C-contiguous array, as ``np.empty(shape, dtype)``."""
    dtype = np.dtype(dtype)
    shape = (shape,) if np.isscalar(shape) else tuple(shape)
    size = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if not ENABLED or size < MIN_BYTES:
        return np.empty(shape, dtype)
    return np.frombuffer(mmap.mmap(-1, size), dtype=dtype).reshape(shape)
