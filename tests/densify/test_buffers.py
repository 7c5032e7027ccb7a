"""orthopost._buffers.Recycler, through the two stages that carve their outputs from it:
a buffer comes back only when no array refers to it, so results still in use are never
overwritten, and a window that is gone lends its pages to the next."""

from __future__ import annotations

import gc

import numpy as np

from orthopost._buffers import MIN_BYTES, Recycler
from orthopost.densify import densify
from orthopost.gcode import interpret
from orthopost.kinematics import evaluate
from orthopost.machine import default_machine


def test_a_buffer_comes_back_only_when_nothing_refers_to_it():
    pool = Recycler(keep=2)
    a = pool.take(MIN_BYTES)
    view = a[10:20].reshape(2, 5)
    base = id(a)
    del a
    b = pool.take(MIN_BYTES)
    assert id(b) != base  # a view of the first is alive
    del view
    c = pool.take(MIN_BYTES)
    assert id(c) == base  # now it is free again
    assert pool.take(100).nbytes >= 100  # small: a plain array
    big = pool.take(3 * MIN_BYTES)  # none fits: a new one (the pool keeps two)
    assert big.nbytes >= 3 * MIN_BYTES and id(big) not in (id(b), id(c))


def test_a_view_held_only_by_a_reference_cycle_is_collected_first():
    pool = Recycler(keep=1)
    gc.collect()
    gc.disable()
    try:
        a = pool.take(MIN_BYTES)
        base = id(a)
        cycle = [a[:8]]
        cycle.append(cycle)  # garbage once dropped, but its view keeps a reference
        del a, cycle
        b = pool.take(MIN_BYTES)  # the young generation's collection frees the view
        assert id(b) == base
        v = b[:8]
        del b
        c = pool.take(MIN_BYTES)
        assert id(c) != base  # a plain reference is never collected away
        del v, c
        assert id(pool.take(MIN_BYTES)) == base
    finally:
        gc.enable()


def _program(n):
    lines = ["G0 X0 Y0 Z0", "G1 F1200"]
    lines += [f"G1 X{(i % 50) - 25} Y{(i * 7) % 40 - 20} Z{(i % 5) - 2}" for i in range(n)]
    lines += ["G2 X10 Y0 I5 J0", "M2"]
    return interpret("\n".join(lines) + "\n", "p.ngc")


def test_stage_outputs_in_use_are_never_overwritten():
    """Two windows in turn: the first's samples and joints, kept, equal copies made at once;
    once they are dropped the next window reuses their buffers."""
    machine = default_machine()
    tp1, tp2 = _program(900), _program(1000)
    s1 = densify(tp1, 0.05)
    j1 = evaluate(s1, machine)
    assert 12 * 8 * len(s1) > MIN_BYTES  # large enough to come from the pools
    copies = [np.array(getattr(s1, f)) for f in ("p", "tangent", "s", "segment", "dwell")]
    jcopies = [np.array(getattr(j1, f)) for f in j1.__dataclass_fields__]
    s2 = densify(tp2, 0.05)
    j2 = evaluate(s2, machine)
    for f, c in zip(("p", "tangent", "s", "segment", "dwell"), copies):
        assert np.array_equal(getattr(s1, f), c, equal_nan=True)
    for f, c in zip(j1.__dataclass_fields__, jcopies):
        assert np.array_equal(getattr(j1, f), c, equal_nan=True)
    assert not np.shares_memory(s1.p, s2.p) and not np.shares_memory(j1.rho, j2.rho)
    base_s, base_j = id(s1.p.base), id(j1.rho.base)
    del s1, j1, copies
    gc.collect()
    s3 = densify(tp1, 0.05)
    j3 = evaluate(s3, machine)
    assert id(s3.p.base) == base_s and id(j3.rho.base) == base_j  # the first window's pages again
    # and the values are those of a fresh computation
    ref = densify(tp1, 0.05)
    assert np.array_equal(s3.p, ref.p) and np.array_equal(s3.segment, ref.segment)
    assert np.array_equal(s3.dwell, ref.dwell)
