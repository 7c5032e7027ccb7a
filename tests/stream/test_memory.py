"""Bounded memory: a streamed ``check`` of a program 4x as long peaks at nearly the same
resident memory (issue #6), while the whole-file run (the control) does not."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from tests.conftest import ROOT

_CHILD = textwrap.dedent("""
    import sys
    sys.path.insert(0, {bench!r})
    from gen_hsm import generate
    import orthopost
    lines, stream = int(sys.argv[1]), sys.argv[2] == "stream"
    text = generate(lines, seed=5)
    rep = orthopost.check("hsm.ngc", text=text, stream=stream, max_step=0.02,
                          chunk_samples=20_000)
    n = rep.summary.n_samples
    del rep, text
    with open("/proc/self/status") as f:
        hwm = next(int(l.split()[1]) for l in f if l.startswith("VmHWM:"))
    print(n, hwm)
""")


def peak(lines: int, mode: str) -> tuple[int, float]:
    """(samples, peak resident memory in MB) of one check in a fresh interpreter."""
    code = _CHILD.format(bench=str(ROOT / "bench"))
    out = subprocess.run([sys.executable, "-c", code, str(lines), mode], capture_output=True,
                         text=True, check=True, cwd=ROOT, timeout=600).stdout.split()
    return int(out[0]), int(out[1]) / 1024.0


@pytest.mark.slow
def test_streamed_check_peak_memory_does_not_grow_with_the_program():
    n1, whole1 = peak(3_000, "whole")
    n4, whole4 = peak(12_000, "whole")
    assert n4 > 3.5 * n1 > 100_000  # the programs really are N and ~4N samples
    # the control: the whole-file run holds every stage's arrays, so it does grow
    assert whole4 > 1.25 * whole1, (whole1, whole4)
    _, stream1 = peak(3_000, "stream")
    _, stream4 = peak(12_000, "stream")
    assert stream4 < 1.25 * stream1, (stream1, stream4, whole1, whole4)
    assert stream4 < whole4
