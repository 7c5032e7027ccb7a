"""OutputSet hands every chunk to its writers at the same time, each on a thread of its own.

Fake writers record what they see; the properties: each writer sees every chunk in order on
one thread of its own (the last on the caller's), ``add`` returns only when every writer is
done, a failing writer is dropped with a diagnostic while the others go on, and the real
writers give the same bytes as one after the other (tests/stream compares posts whole).
"""

from __future__ import annotations

import threading
import time

from orthopost.outputs import OutputSet


class _Fake:
    def __init__(self, delay=0.0, fail_at=None):
        self.seen = []
        self.threads = set()
        self.delay = delay
        self.fail_at = fail_at
        self.busy = False
        self.aborted = False

    def add(self, chunk):
        self.busy = True
        self.threads.add(threading.get_ident())
        time.sleep(self.delay)
        if chunk == self.fail_at:
            self.busy = False
            raise OSError(28, "No space left on device")
        self.seen.append(chunk)
        self.busy = False

    def abort(self):
        self.aborted = True


def _set(writers):
    s = OutputSet()
    s.writers = dict(writers)
    s.order = list(writers)
    return s


def test_writers_see_chunks_in_order_each_on_one_thread_and_add_waits():
    a, b, c = _Fake(0.01), _Fake(0.002), _Fake()
    s = _set({"a.ngc": a, "b.mcap": b, "c.npz": c})
    for k in range(12):
        s.add(k)
        assert not (a.busy or b.busy or c.busy)  # add returned with every writer done
    for w in (a, b, c):
        assert w.seen == list(range(12))
        assert len(w.threads) == 1
    assert c.threads == {threading.get_ident()}  # the last on the caller's thread
    assert len(a.threads | b.threads | c.threads) == 3
    s.abort()
    assert not s._pools


def test_a_failing_writer_is_dropped_the_others_go_on():
    a, b = _Fake(fail_at=3), _Fake()
    s = _set({"a.ngc": a, "b.mcap": b})
    for k in range(6):
        s.add(k)
    assert a.seen == [0, 1, 2] and a.aborted
    assert "a.ngc" not in s.writers
    assert b.seen == list(range(6))
    assert [d.code for d in s.found["a.ngc"]] == ["IO005"]
    s.abort()


def test_writers_run_at_the_same_time():
    # each writer waits, inside add, for the other to be inside add too: one after the
    # other, the barrier would break (after its timeout) instead
    barrier = threading.Barrier(2, timeout=20)

    class Meeting(_Fake):
        def add(self, chunk):
            barrier.wait()
            super().add(chunk)

    a, b = Meeting(), Meeting()
    s = _set({"a.ngc": a, "b.mcap": b})
    for k in range(3):
        s.add(k)
    s.abort()
    assert a.seen == b.seen == [0, 1, 2]
    assert not s.found.get("a.ngc") and not s.found.get("b.mcap")


def test_a_writer_thread_has_its_name_in_the_system_too():
    import sys

    import pytest

    if not sys.platform.startswith("linux"):
        pytest.skip("prctl(PR_SET_NAME)")

    class Named(_Fake):
        def add(self, chunk):
            with open(f"/proc/self/task/{threading.get_native_id()}/comm") as f:
                self.seen.append(f.read().strip())

    a, b = Named(), _Fake()
    s = _set({"a.ngc": a, "b.mcap": b})
    s.add(0)
    s.abort()
    assert a.seen == ["writer_0"]  # "orthopost-writer_0" without its prefix
