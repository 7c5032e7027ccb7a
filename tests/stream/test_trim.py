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


def test_release_memory_trims_only_when_the_budget_says(monkeypatch):
    calls = []
    monkeypatch.setattr(_stream_exec, "_TRIM", lambda pad: calls.append(pad) or 1)
    _stream_exec.release_memory()  # no budget: at once
    assert calls == [0]
    b = _Fake(1, [5] * TRIM_WARMUP + [5, 5 + TRIM_SLACK + 1])
    for _ in range(TRIM_WARMUP + 1):
        _stream_exec.release_memory(b)
    assert calls == [0]  # warm-up, then within the budget
    _stream_exec.release_memory(b)
    assert calls == [0, 0]
