"""Large arrays of the fast path in fresh anonymous mappings, with a stated page policy.

numpy advises the kernel to back every allocation of 4 MB or more with transparent huge pages
(``madvise(MADV_HUGEPAGE)``).  Where THP ``defrag`` is ``madvise`` (this project's VMs), the
first touch of each 2 MB of such an array may stall in direct memory compaction; on a busy
host that measured 2-5 ms of system time per MB first touched, against 0.3-0.7 ms for
ordinary 4 kB pages (``bench/bench_gcode.py`` prints the comparison).  Reading a 1 M-line
program first-touches ~200 MB of arrays, so the advice alone could cost more than the
reading.

:func:`empty` and :func:`zeros` give arrays of :data:`MIN_BYTES` or more their own anonymous
mapping (freed with the array, as numpy's are) under :data:`POLICY`:

``"plain"`` (default)
    no advice: ordinary pages (huge ones only where THP is ``always``);
``"huge"``
    ``MADV_HUGEPAGE``, what numpy does (kept to measure against);
``"numpy"``
    ``np.empty`` / ``np.zeros`` themselves.

Smaller arrays are numpy's (below its threshold it gives no advice either).
"""

from __future__ import annotations

import mmap

import numpy as np

__all__ = ["empty", "zeros", "POLICY", "MIN_BYTES"]

#: Arrays of at least this many bytes get a mapping of their own (numpy's huge-page threshold).
MIN_BYTES = 1 << 22

#: Page policy of :func:`empty` / :func:`zeros`: "plain", "huge" or "numpy".  (Faulting the
#: pages in at once with ``MAP_POPULATE`` measured no faster than "plain" on this VM.)
POLICY = "plain"

_FLAGS = mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS


def _mapped(shape, dtype):
    dtype = np.dtype(dtype)
    shape = (int(shape),) if np.ndim(shape) == 0 else tuple(int(s) for s in shape)
    size = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if POLICY == "numpy" or size < MIN_BYTES or size == 0:
        return None, shape, dtype
    buf = mmap.mmap(-1, size, flags=_FLAGS)
    if POLICY == "huge":
        buf.madvise(mmap.MADV_HUGEPAGE)
    return np.frombuffer(buf, dtype).reshape(shape), shape, dtype


def empty(shape, dtype=np.float64) -> np.ndarray:
    """An uninitialised, writable, C-contiguous array, as ``np.empty(shape, dtype)``."""
    out, shape, dtype = _mapped(shape, dtype)
    return np.empty(shape, dtype) if out is None else out


def zeros(shape, dtype=np.float64) -> np.ndarray:
    """A zero-filled array, as ``np.zeros(shape, dtype)``; pages never written stay unmapped."""
    out, shape, dtype = _mapped(shape, dtype)
    return np.zeros(shape, dtype) if out is None else out
