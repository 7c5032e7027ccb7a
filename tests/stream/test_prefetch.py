"""The streamed run's worker thread (orthopost._stream_exec.prefetched): order, bounded
look-ahead, errors raised in the caller, early stops that close the producer."""

from __future__ import annotations

import threading
import time
from dataclasses import replace

import pytest

from orthopost.pipeline import Options
from orthopost.stream import Summary, run_chunks
from orthopost._stream_exec import prefetched

from ._programs import programs


def counting(n, made, closed, fail_at=None):
    """A generator of 0..n-1 that records what it made and whether its finally ran."""
    try:
        for i in range(n):
            if i == fail_at:
                raise ValueError(f"item {i} is bad")
            made.append((i, threading.current_thread().name))
            yield i
    finally:
        closed.set()


def test_items_come_in_order_from_a_worker_thread():
    made, closed = [], threading.Event()
    got = list(prefetched(counting(50, made, closed), depth=2))
    assert got == list(range(50))
    assert closed.is_set()
    assert {name for _, name in made} == {"orthopost-chunks"}  # not the caller's thread


def test_the_worker_stays_at_most_depth_items_ahead():
    made, closed = [], threading.Event()
    it = prefetched(counting(100, made, closed), depth=2)
    assert next(it) == 0
    time.sleep(0.3)  # let the worker run as far as it may
    # taken: 1; waiting in the queue: 2; made and blocked handing over: 1
    assert len(made) <= 1 + 2 + 1, len(made)
    assert len(made) >= 3  # it did work ahead
    it.close()


def test_an_error_is_raised_in_the_caller_after_the_items_before_it():
    made, closed = [], threading.Event()
    got = []
    with pytest.raises(ValueError, match="item 7 is bad"):
        for i in prefetched(counting(20, made, closed, fail_at=7)):
            got.append(i)
    assert got == list(range(7))
    assert closed.is_set()


def test_stopping_early_closes_the_producer_and_ends_the_worker():
    made, closed = [], threading.Event()
    it = prefetched(counting(10**6, made, closed), depth=1)
    for i in it:
        if i == 3:
            break
    it.close()
    assert closed.wait(5.0), "the producer's finally did not run"
    time.sleep(0.2)
    n = len(made)
    time.sleep(0.2)
    assert len(made) == n < 10  # nothing made after the stop
    assert not any(t.name == "orthopost-chunks" and t.is_alive() for t in threading.enumerate())


def test_an_exception_in_the_caller_stops_the_worker():
    made, closed = [], threading.Event()
    with pytest.raises(KeyError):
        for i in prefetched(counting(10**6, made, closed)):
            if i == 2:
                raise KeyError("consumer failed")  # like a writer's error, or a Ctrl-C
    assert closed.wait(5.0)


def test_streamed_run_with_and_without_the_worker_gives_the_same_items():
    text = programs()["hsm-g64.ngc"]
    base = replace(Options(), chunk_samples=300)
    one = list(run_chunks("p", options=replace(base, prefetch=0), text=text))
    two = list(run_chunks("p", options=replace(base, prefetch=2), text=text))
    assert len(one) == len(two) > 3 and isinstance(two[-1], Summary)
    for x, y in zip(one[:-1], two[:-1]):
        assert x.span == y.span and x.diagnostics == y.diagnostics
        assert (x.joints.rho == y.joints.rho).all() and (x.plan.t == y.plan.t).all()
    assert one[-1].diagnostics == two[-1].diagnostics
    assert one[-1].cycle_time == two[-1].cycle_time


def test_the_worker_thread_has_its_name_in_the_system_too():
    import sys
    import threading

    import pytest

    if not sys.platform.startswith("linux"):
        pytest.skip("prctl(PR_SET_NAME)")

    def items():
        with open(f"/proc/self/task/{threading.get_native_id()}/comm") as f:
            yield f.read().strip()

    assert list(prefetched(items(), name="orthopost-sample")) == ["sample"]
    assert list(prefetched(items(), name="x" * 20)) == ["x" * 15]
