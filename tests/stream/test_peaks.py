"""The streamed Summary's peak rates (_stream_run._peaks, a compiled pass) against
orthopost.timing.verify.finite_differences (numpy) reduced with np.fmax: the same values,
on random paths with unreachable (NaN) samples and zero-length steps."""

import numpy as np
import pytest

from orthopost.machine import default_machine
from orthopost.stream import Summary  # noqa: F401 - imports the streamed run first
from orthopost._stream_run import _peaks
from orthopost.timing.verify import finite_differences

M = default_machine()
RNG = np.random.default_rng(4)


def numpy_peaks(rho, dt):
    with np.errstate(invalid="ignore", divide="ignore"):
        rates = finite_differences(rho.T, dt)
        out = []
        for rate, lim in zip(rates, (M.velocity_max, M.acceleration_max, M.jerk_max)):
            pk = np.fmax.reduce(np.abs(rate), axis=1) / np.asarray(lim)
            out.append(np.where(np.isfinite(pk), pk, 0.0))
    return out


@pytest.mark.parametrize("n", [2, 3, 4, 7, 5000])
@pytest.mark.parametrize("kind", ["plain", "nan", "zero-steps"])
def test_peaks_equal_finite_differences(n, kind):
    rho = 300.0 + 0.01 * np.cumsum(RNG.normal(size=(n, 3)), axis=0)
    dt = RNG.uniform(1e-5, 1e-3, n - 1)
    if kind == "nan":
        rho[RNG.random(n) < 0.3] = np.nan
    elif kind == "zero-steps":
        dt[::3] = 0.0
    rho = np.ascontiguousarray(rho.T).T  # the stage's layout: a view of (3, n) storage
    got = _peaks([(rho, dt)], M)
    for g, w in zip(got, numpy_peaks(rho, dt)):
        np.testing.assert_array_equal(g, w)
    if kind == "plain" and n >= 4:
        assert all(np.all(g > 0) for g in got)


@pytest.mark.parametrize("n,cut", [(9, 1), (9, 2), (9, 4), (12, 6), (5000, 2500), (6, 5)])
@pytest.mark.parametrize("kind", ["plain", "nan"])
def test_peaks_across_a_cut_equal_the_whole(n, cut, kind):
    """Two chunks sharing sample ``cut``: the first's peaks, then the second's over its own
    samples and the stencils across the cut (the carried samples, as the streamed run
    carries them), give the whole path's peaks (numpy's finite differences, the oracle)."""
    rho = 300.0 + 0.01 * np.cumsum(RNG.normal(size=(n, 3)), axis=0)
    dt = RNG.uniform(1e-5, 1e-3, n - 1)
    if kind == "nan":
        rho[RNG.random(n) < 0.2] = np.nan
    one, two = rho[:cut + 1], rho[cut:]
    dt1, dt2 = dt[:cut], dt[cut:]
    carry, tail = one[-4:], dt1[-3:]
    first = _peaks([(one, dt1)], M)
    second = _peaks([(two, dt2), (np.concatenate((carry[:-1], two[:4])),
                                  np.concatenate((tail, dt2[:3])))], M)
    for a, b, w in zip(first, second, numpy_peaks(rho, dt)):
        np.testing.assert_array_equal(np.fmax(a, b), w)
