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
    got = _peaks(rho, dt, M)
    for g, w in zip(got, numpy_peaks(rho, dt)):
        np.testing.assert_array_equal(g, w)
    if kind == "plain" and n >= 4:
        assert all(np.all(g > 0) for g in got)
