"""The closed-form passes against the textbook sequential recurrences."""

import numpy as np
import pytest

from orthopost.timing.planner import passes


def sequential(ds, cap, acc, dec):
    """Backward then forward pass, one sample at a time (the definition)."""
    x = np.array(cap, dtype=float)
    for k in range(len(x) - 2, -1, -1):
        x[k] = min(x[k], x[k + 1] + 2 * dec[k] * ds[k])
    for k in range(1, len(x)):
        x[k] = min(x[k], x[k - 1] + 2 * acc[k - 1] * ds[k - 1])
    return x


@pytest.mark.parametrize("seed", range(5))
def test_closed_form_equals_recurrence(seed):
    rng = np.random.default_rng(seed)
    n = 2000
    ds = rng.uniform(0.01, 0.5, n - 1)
    cap = rng.uniform(0, 1e6, n) * (rng.random(n) < 0.3) + 1e6 * (rng.random(n) >= 0.3)
    cap[0] = cap[-1] = 0.0
    acc = rng.uniform(100, 20000, n - 1)
    dec = rng.uniform(100, 20000, n - 1)
    x = passes(ds, cap, acc, dec)
    ref = sequential(ds, cap, acc, dec)
    np.testing.assert_allclose(x, ref, rtol=1e-9, atol=1e-6)


def test_result_is_feasible_and_maximal():
    rng = np.random.default_rng(7)
    n = 500
    ds = rng.uniform(0.1, 0.5, n - 1)
    cap = rng.uniform(1e3, 1e6, n)
    cap[0] = cap[-1] = 0.0
    acc = np.full(n - 1, 5000.0)
    dec = np.full(n - 1, 3000.0)
    x = passes(ds, cap, acc, dec)
    u = np.diff(x) / (2 * ds)
    assert (x <= cap + 1e-9).all() and (x >= 0).all()
    assert (u <= acc * (1 + 1e-9) + 1e-9).all() and (u >= -dec * (1 + 1e-9) - 1e-9).all()
    # maximal: raising any sample breaks a cap or a bound
    k = rng.integers(1, n - 1, 50)
    for i in k:
        up = x[i] * (1 + 1e-6) + 1e-3
        assert (up > cap[i] or (up - x[i - 1]) / (2 * ds[i - 1]) > acc[i - 1]
                or (up - x[i + 1]) / (2 * ds[i]) > dec[i])
