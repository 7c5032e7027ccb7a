"""The streamed run's pipeline (orthopost/_stream_run.py): its stages on threads of
their own, what they hand over, and the per-chunk work outside the stages (the report's
extrema in one compiled pass, the per-program cap passed down to the checks)."""

from __future__ import annotations

import threading
import time
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from orthopost.machine import default_machine
from orthopost.outputs.report import extrema
from orthopost.pipeline import Options, run
from orthopost.stream import Summary, run_chunks, summary_of
from orthopost._stream_exec import prefetched
from orthopost._stream_run import _extrema_of

from ._programs import programs

STAGES = ("orthopost-sample", "orthopost-chunks")


def _chunk(rng, n, mode="safe", nan_rows=0, inf=False, nan_column=None, columns=False):
    """A chunk-like object with random joints and rates (NaN rows: unreachable samples)."""
    def arr(*shape, lo=-5.0, hi=5.0):
        return rng.uniform(lo, hi, shape)

    psi = np.sort(arr(n, 3, lo=0.1, hi=3.0), axis=1)
    j = SimpleNamespace(psi=psi, kappa=psi[:, 2] / psi[:, 0], rho=arr(n, 3, lo=100, hi=300),
                        alpha=arr(n, 3, lo=-1, hi=1), stress=arr(n, 3, lo=0, hi=90))
    p = SimpleNamespace(rho_dot=arr(n, 3, lo=-400, hi=400), rho_ddot=arr(n, 3, lo=-9e3, hi=9e3),
                        mode=mode, utilisation=None)
    rows = rng.choice(n, size=nan_rows, replace=False) if nan_rows else []
    for a in (j.psi, j.kappa, j.rho, j.alpha, j.stress, p.rho_dot, p.rho_ddot):
        a[rows] = np.nan
    if inf:
        j.stress[n // 2, 1] = np.inf
        p.rho_dot[n // 3, 0] = -np.inf
    if nan_column is not None:
        j.rho[:, nan_column] = np.nan
        p.rho_ddot[:, nan_column] = np.nan
    if columns:  # the stages' layout: (n, 3) views of (3, n) storage
        for o in (j, p):
            for k, v in vars(o).items():
                if isinstance(v, np.ndarray) and v.ndim == 2:
                    setattr(o, k, np.ascontiguousarray(v.T).T)
    return SimpleNamespace(joints=j, plan=p, machine=default_machine(),
                           samples=np.zeros(n))


@pytest.mark.parametrize("case", [dict(n=1), dict(n=7), dict(n=5000, nan_rows=300),
                                  dict(n=900, inf=True), dict(n=600, nan_column=1),
                                  dict(n=50, nan_rows=50), dict(n=400, mode="constant"),
                                  dict(n=3000, nan_rows=100, columns=True)])
def test_chunk_extrema_are_the_reports(case):
    """One compiled pass gives the numpy report's extrema of a chunk (outputs.report.extrema,
    the oracle) exactly: NaN rows skipped, inf as None, all-NaN columns as None."""
    rng = np.random.default_rng(len(str(case)))
    chunk = _chunk(rng, **case)
    with np.errstate(invalid="ignore", divide="ignore"):
        want = extrema(chunk)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert _extrema_of(chunk) == want


def test_the_checks_list_only_the_room_left_and_count_the_rest():
    """run_checks(room=...): a kind lists at most its room (at least one), the last listed
    carries the count of the rest; the full listing (no room) is the oracle."""
    from orthopost.checks import run_checks

    r = run("m.ngc", options=Options(), text=programs()["many-warnings.ngc"])
    args = (r.toolpath, r.samples, r.joints, r.plan, r.machine)
    full = {c.name: c.diagnostics for c in run_checks(*args)}
    cn = [d for d in full["conditioning"] if d.code == "CN003"]
    import re

    total = len(cn) + int(re.search(r"\((\d+) more", cn[-1].message).group(1))
    assert total > len(cn) == 200
    for room in (0, 1, 7, 199):
        got = {c.name: c.diagnostics for c in run_checks(*args, room={("CN003", cn[0].unit): room})}
        mine = [d for d in got["conditioning"] if d.code == "CN003"]
        k = max(1, room)
        assert [d.with_(message="") for d in mine] == [d.with_(message="") for d in cn[:k]]
        assert [d.message for d in mine[:-1]] == [d.message for d in cn[:k - 1]]
        assert mine[-1].message == cn[k - 1].message.split(" (")[0] + \
            f" ({total - k} more such places not listed)"
        assert {k2: v for k2, v in got.items() if k2 != "conditioning"} == \
            {k2: v for k2, v in full.items() if k2 != "conditioning"}


def test_the_stages_run_on_threads_of_their_own_and_end():
    """With prefetch the chunks are made by two threads (read and sample; plan and check)
    and the items are those of the run in the caller's thread; after the run no stage is
    left."""
    text = programs()["many-warnings.ngc"]
    base = replace(Options(), chunk_samples=60)
    seen = set()
    items = []
    for item in run_chunks("p", options=replace(base, prefetch=1), text=text):
        seen |= {t.name for t in threading.enumerate()}
        items.append(item)
    one = list(run_chunks("p", options=replace(base, prefetch=0), text=text))
    assert set(STAGES) <= seen
    assert len(items) == len(one) > 5 and isinstance(items[-1], Summary)
    for x, y in zip(items[:-1], one[:-1]):
        assert x.span == y.span and x.diagnostics == y.diagnostics and x.checks == y.checks
        assert (x.plan.t == y.plan.t).all() and (x.joints.rho == y.joints.rho).all()
    x, y = items[-1], one[-1]
    assert (x.diagnostics, x.checks, x.extrema, x.cycle_time, x.n_samples, x.tool_times) == \
        (y.diagnostics, y.checks, y.extrema, y.cycle_time, y.n_samples, y.tool_times)
    assert (x.utilisation.velocity == y.utilisation.velocity).all()
    assert items[-1].diagnostics == summary_of(run("p", options=base, text=text)).diagnostics
    time.sleep(0.2)
    assert not any(t.name in STAGES and t.is_alive() for t in threading.enumerate())


def test_stopping_early_ends_every_stage():
    text = programs()["hsm-g64.ngc"]
    it = run_chunks("p", options=replace(Options(), chunk_samples=50, prefetch=1), text=text)
    next(it)
    next(it)
    it.close()
    deadline = time.monotonic() + 10
    while any(t.name in STAGES and t.is_alive() for t in threading.enumerate()):
        assert time.monotonic() < deadline, [t.name for t in threading.enumerate()]
        time.sleep(0.05)


def test_lockstep_makes_one_item_ahead_only():
    """prefetched(lockstep=True): the worker starts an item only once the caller took the
    one before (at most one made ahead, finished or in the making)."""
    made = []

    def gen():
        for i in range(100):
            made.append(i)
            yield i

    it = prefetched(gen(), 1, name="t-lockstep", lockstep=True)
    assert next(it) == 0
    time.sleep(0.3)
    assert len(made) == 2  # item 0 taken, item 1 made and waiting; nothing more
    assert next(it) == 1
    time.sleep(0.3)
    assert len(made) == 3
    assert list(it) == list(range(2, 100))
