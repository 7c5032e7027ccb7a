"""The compiled time law (timing/_kernels.py) against the numpy law it replaced.

The oracle is the numpy implementation of orthopost/timing as of commit
``bench._timing_baseline.NUMPY_LAW``, read from this repository's history with ``git show``
(bench/_timing_baseline.py) and run beside today's package: every plan array must be the
same to the last bit (NaN where NaN), in both laws, with and without jerk, on programs large
enough that the per-sample kernels run on two threads.  The verification kernel is also
checked against ``verify.finite_differences`` (numpy, kept in the package) on random data.
"""

import importlib.util
import subprocess

import numpy as np
import pytest

from orthopost.densify import densify
from orthopost.gcode import interpret
from orthopost.kinematics import evaluate
from orthopost.machine import default_machine
from orthopost.timing import plan
from orthopost.timing.verify import finite_differences, scan_rates
from tests.conftest import ROOT, SAMPLES, gen_hsm

FIELDS = ("t", "speed", "rho_dot", "rho_ddot", "seg_time", "limiting", "feed_planned")


def _numpy_law():
    spec = importlib.util.spec_from_file_location("_timing_baseline",
                                                  ROOT / "bench" / "_timing_baseline.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    known = subprocess.run(["git", "cat-file", "-e", f"{mod.NUMPY_LAW}^{{commit}}"], cwd=ROOT,
                           capture_output=True).returncode == 0
    if not known:  # a shallow clone: this oracle needs the history; the closed forms remain
        pytest.skip(f"commit {mod.NUMPY_LAW} (the numpy law) is not in this clone's history")
    return mod.load(mod.NUMPY_LAW)


@pytest.fixture(scope="module")
def numpy_law():
    return _numpy_law()


def _inputs(text, step):
    m = default_machine()
    tp = interpret(text, file="k.ngc")
    smp = densify(tp, max_step=step)
    return tp, smp, evaluate(smp, m), m


def _same(p, q):
    for f in FIELDS:
        a, b = np.asarray(getattr(p, f)), np.asarray(getattr(q, f))
        assert a.shape == b.shape, f
        assert np.array_equal(a, b, equal_nan=True), (
            f"{f}: {np.count_nonzero(~((a == b) | (np.isnan(a) & np.isnan(b))))} entries differ")
    assert p.cycle_time == q.cycle_time
    assert [d.format() for d in p.diagnostics] == [d.format() for d in q.diagnostics]
    for f in ("velocity", "acceleration", "jerk"):
        assert np.array_equal(getattr(p.utilisation, f), getattr(q.utilisation, f)), f
    as_tuple = lambda tt: [(t.tool, t.line, t.start, t.duration) for t in tt]  # noqa: E731
    assert as_tuple(p.tool_times) == as_tuple(q.tool_times)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["safe", "programmed"])
@pytest.mark.parametrize("seed,blend", [(0, "G64 P0.01"), (3, "G61"), (5, "G64"), (7, "")])
def test_plans_bit_identical_to_the_numpy_law(numpy_law, mode, seed, blend):
    # ~150 k samples: above two kernel grains, so the per-sample kernels split on threads
    text = gen_hsm().generate(2500, seed=seed).replace("G90 G94 G17 G21",
                                                        f"G90 G94 G17 G21 {blend}")
    tp, smp, j, m = _inputs(text, 0.015)
    assert len(smp) > 140_000
    _same(plan(tp, smp, j, m, mode=mode), numpy_law.plan(tp, smp, j, m, mode=mode))


@pytest.mark.parametrize("name", ["arcs.ngc", "pocket.ngc", "conditioning.ngc"])
@pytest.mark.parametrize("mode", ["safe", "programmed"])
def test_sample_programs_bit_identical(numpy_law, name, mode):
    path = SAMPLES / name
    if not path.exists():  # the sample set is the project's own: every name must be there
        pytest.fail(f"{path} missing")
    tp, smp, j, m = _inputs(path.read_text(), 0.5)
    _same(plan(tp, smp, j, m, mode=mode), numpy_law.plan(tp, smp, j, m, mode=mode))


@pytest.mark.parametrize("mode", ["safe", "programmed"])
def test_jerk_law_bit_identical(numpy_law, mode):
    tp, smp, j, m = _inputs(gen_hsm().generate(400, seed=1), 0.2)
    _same(plan(tp, smp, j, m, mode=mode, jerk=True),
          numpy_law.plan(tp, smp, j, m, mode=mode, jerk=True))


@pytest.mark.parametrize("seed", range(3))
def test_scan_equals_finite_differences(seed):
    rng = np.random.default_rng(seed)
    n = 150_001  # split on two threads
    rho = np.cumsum(rng.normal(0, 0.05, (3, n)), axis=1)
    rho[1, 777] = np.nan  # unreachable: no violation, ignored by the peaks
    dt = rng.uniform(1e-4, 2e-3, n - 1)
    lims = (np.array([40.0, 50.0, 60.0]), np.array([4e4, 5e4, 6e4]), np.array([1e8, 2e8, 3e8]))
    got = scan_rates(rho, dt, lims, 1.005)
    with np.errstate(invalid="ignore"):
        rates = finite_differences(rho, dt)
    for (peak, idx, axis, util, value), rate, lim in zip(got, rates, lims):
        r = np.abs(rate)
        with np.errstate(invalid="ignore"):
            np.testing.assert_array_equal(peak, np.fmax.reduce(r, axis=1) / lim)
            bad = np.flatnonzero((r > lim[:, None] * 1.005).any(axis=0))
        assert len(bad) > 0
        np.testing.assert_array_equal(idx, bad)
        u = np.where(np.isfinite(r[:, bad] / lim[:, None]), r[:, bad] / lim[:, None], -np.inf)
        np.testing.assert_array_equal(axis, np.argmax(u, axis=0))
        np.testing.assert_array_equal(value, r[axis, bad])
        np.testing.assert_array_equal(util, r[axis, bad] / lim[axis])


def test_plans_leave_no_arrays_behind():
    # the kernels' thread helper once kept every closure it ran (and the arrays they hold)
    import gc
    import tracemalloc

    tp, smp, j, m = _inputs(gen_hsm().generate(300, seed=4), 0.2)
    for mode in ("safe", "programmed"):
        plan(tp, smp, j, m, mode=mode)
    gc.collect()
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for _ in range(3):
            for mode in ("safe", "programmed"):
                plan(tp, smp, j, m, mode=mode)
        gc.collect()
        grown = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    one_plan = len(smp) * 8 * 10  # about what one plan's arrays take
    assert grown < one_plan / 10, f"{grown} bytes kept after 6 plans ({len(smp)} samples)"
