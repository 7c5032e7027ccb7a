"""Group flagged samples into runs: one diagnostic per run, not one per sample.

A run is a maximal stretch of consecutive flagged samples of one segment.
Shared by the checks and the time law's verification (both sit downstream of
densify, whose sample/segment layout this relies on).
"""

from __future__ import annotations

import numpy as np

__all__ = ["runs", "MAX_RUNS"]

#: Diagnostics one check reports at most per file; the rest are counted in a
#: summary line of the last one (a broken file must not produce a million lines).
MAX_RUNS = 200


def runs(mask: np.ndarray, segment: np.ndarray, badness: np.ndarray):
    """Find runs of ``mask`` within segments.

    Parameters
    ----------
    mask : (n,) bool, True where a sample violates the check
    segment : (n,) int, segment index of each sample
    badness : (n,) float, larger = worse (only read where ``mask``)

    Returns
    -------
    first, last, worst : (r,) int64 sample indices of each run
    """
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        e = np.zeros(0, dtype=np.int64)
        return e, e, e
    brk = np.ones(idx.size, dtype=bool)
    brk[1:] = (np.diff(idx) != 1) | (segment[idx[1:]] != segment[idx[:-1]])
    starts = np.flatnonzero(brk)
    first = idx[starts]
    last = idx[np.append(starts[1:], idx.size) - 1]
    b = np.where(np.isfinite(badness[idx]), badness[idx], np.inf)
    # worst sample of each run: argmax of badness within [start, next start)
    run_id = np.cumsum(brk) - 1
    order = np.lexsort((-b, run_id))
    worst = idx[order[starts]]
    return first, last, worst
