"""glibc's allocator set up for the streamed run's churn (orthopost._stream_exec.keep_heap):
a large array comes from the heap, not from an mmap of its own, and its pages are reused."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

_CHILD = textwrap.dedent("""
    import ctypes, sys
    import numpy as np
    from orthopost._stream_exec import keep_heap

    class Info(ctypes.Structure):  # glibc's struct mallinfo2
        _fields_ = [(k, ctypes.c_size_t) for k in ("arena", "ordblks", "smblks", "hblks",
                    "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks", "keepcost")]
    libc = ctypes.CDLL("libc.so.6")
    libc.mallinfo2.restype = Info
    kept = keep_heap()
    mapped = libc.mallinfo2().hblkhd  # what the imports mmap'd before
    a = np.ones(100 << 17)  # 100 MB
    mapped = libc.mallinfo2().hblkhd - mapped
    del a
    with open("/proc/self/stat") as f:
        before = int(f.read().rsplit(")", 1)[1].split()[7])
    b = np.ones(100 << 17)  # the same size again
    with open("/proc/self/stat") as f:
        faults = int(f.read().rsplit(")", 1)[1].split()[7]) - before
    print(int(kept), mapped, faults)
""")


def _run(env_heap=None):
    import os

    env = dict(os.environ)
    env.pop("ORTHOPOST_HEAP", None)
    if env_heap is not None:
        env["ORTHOPOST_HEAP"] = env_heap
    out = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True,
                         check=True, env=env, timeout=120).stdout.split()
    return [int(x) for x in out]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")
def test_keep_heap_serves_large_arrays_from_the_heap_and_reuses_their_pages():
    kept, mapped, faults = _run()
    assert kept == 1
    assert mapped == 0  # no mmap'd chunk: the 100 MB came from the heap
    # the second array reuses the first one's pages: far fewer faults than its 25,600
    # 4 kB pages (numpy's small allocations fault a few)
    assert faults < 2_000, faults


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")
def test_orthopost_heap_system_leaves_glibc_defaults():
    kept, mapped, faults = _run("system")
    assert kept == 0
    assert mapped >= 100 << 20  # glibc's default: an mmap of its own, unmapped when freed
    assert faults > 0  # fresh pages again (huge pages, where numpy asks for them)
