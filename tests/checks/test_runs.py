"""Grouping of violating samples into runs."""

import numpy as np

from orthopost._runs import runs


def test_runs_split_at_gaps_and_segment_changes():
    mask = np.array([0, 1, 1, 1, 0, 1, 1, 1, 1, 0], bool)
    seg = np.array([0, 0, 0, 0, 0, 0, 0, 1, 1, 1])
    bad = np.array([0, 1, 5, 2, 0, 3, 4, 9, 1, 0], float)
    first, last, worst = runs(mask, seg, bad)
    assert first.tolist() == [1, 5, 7]
    assert last.tolist() == [3, 6, 8]
    assert worst.tolist() == [2, 6, 7]


def test_no_runs():
    f, l, w = runs(np.zeros(5, bool), np.zeros(5, int), np.zeros(5))
    assert f.size == l.size == w.size == 0


def test_nan_badness_counts_as_worst():
    f, l, w = runs(np.array([1, 1, 1], bool), np.zeros(3, int), np.array([1.0, np.nan, 2.0]))
    assert w.tolist() == [1]
