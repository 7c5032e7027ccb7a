"""The streamed run's trim budget (orthopost._stream_exec.TrimBudget): the heap is handed
back only when the resident size creeps past the peak of the pipeline's first chunks."""

from __future__ import annotations

from orthopost import _stream_exec
from orthopost._stream_exec import TRIM_SLACK, TRIM_WARMUP, TrimBudget


class _Fake(TrimBudget):
    """A budget whose resident sizes are a given sequence (bytes)."""

    def __init__(self, chunk_samples, sizes):
        super().__init__(chunk_samples)
        self.sizes = iter(sizes)

    def resident(self) -> int:
        return next(self.sizes)


def test_no_trim_while_the_pipeline_fills_nor_below_peak_plus_slack():
    mb = 1 << 20
    chunk = 10_000
    slack = TRIM_SLACK * chunk
    warm = [100 * mb, 300 * mb, 250 * mb, 280 * mb][:TRIM_WARMUP]
    peak = max(warm)
    # after the warm-up: at the limit (no), one byte past it (yes), back under it (no)
    later = [peak, peak + slack, peak + slack + 1, peak + slack // 2]
    b = _Fake(chunk, warm + later)
    got = [b.exceeded() for _ in warm + later]
    assert got == [False] * len(warm) + [False, False, True, False]
    assert b.limit == peak + slack


def test_a_trim_that_leaves_more_than_the_limit_moves_it():
    mb = 1 << 20
    chunk = 10_000
    slack = TRIM_SLACK * chunk
    peak = 200 * mb
    held = peak + 3 * slack  # what the run holds has grown: a trim cannot go below it
    # per chunk: the resident size checked, then (if trimmed) read again after the trim
    sizes = [peak] * TRIM_WARMUP + [held + 1, held,  # trim: the limit becomes held + slack
                                    held + slack,  # at the new limit: no trim
                                    held + slack + 1, held]  # past it: trim again
    b = _Fake(chunk, sizes)
    got = []
    for _ in range(TRIM_WARMUP + 3):
        got.append(b.exceeded())
        if got[-1]:
            b.trimmed()
    assert got == [False] * TRIM_WARMUP + [True, False, True]
    assert b.limit == held + slack


def test_release_memory_trims_only_when_the_budget_says(monkeypatch):
    calls = []
    monkeypatch.setattr(_stream_exec, "_TRIM", lambda pad: calls.append(pad) or 1)
    _stream_exec.release_memory()  # no budget: at once
    assert calls == [0]
    b = _Fake(1, [5] * TRIM_WARMUP + [5, 5 + TRIM_SLACK + 1, 5])
    for _ in range(TRIM_WARMUP + 1):
        _stream_exec.release_memory(b)
    assert calls == [0]  # warm-up, then within the budget
    _stream_exec.release_memory(b)
    assert calls == [0, 0]
