"""The trace's vectorized JSON formatter against Python's own json parser (the oracle)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from orthopost.outputs._trace_json import FLOAT_WIDTH, Hole, Template

SPECIAL = [0.0, -0.0, 1.0, -1.0, 0.1, 0.5, 9.9999999996, 9.99999999949, 99999.99999999, 1e-5,
           123.456, 1e23, 1e300, -1.7e308, 2.2250738585072014e-308, 5e-300, 1e-301, 5e-324,
           float("nan"), float("inf"), float("-inf")]


def _render(values, kind="f", width=0):
    tpl = Template(['{"v":', Hole(kind, width), "}"])
    rows = tpl.render([np.asarray(values)])
    return [json.loads(r.tobytes()) for r in rows], rows


def test_floats_parse_back_within_ten_significant_digits():
    rng = np.random.default_rng(1)
    x = np.concatenate([SPECIAL, rng.standard_normal(20000) * 10.0 ** rng.integers(-30, 30, 20000)])
    got, rows = _render(x)
    assert rows.shape == (len(x), len('{"v":}') + FLOAT_WIDTH)
    for v, g in zip(x, got):
        v = float(v)
        if not math.isfinite(v):
            assert g["v"] is None
        elif abs(v) < 1e-300:
            assert g["v"] == 0.0
        else:
            assert abs(g["v"] - v) <= 5.000001e-10 * abs(v), (v, g)


def test_integers_and_booleans_round_trip():
    ints = np.array([0, 1, -1, 9, 10, 99999, 100000, -100000, 10**10, 10**14, -(10**13), 123456789])
    got, _ = _render(ints, "i", 16)
    assert [g["v"] for g in got] == ints.tolist()
    got, _ = _render(np.array([3, 42]), "i", 2)
    assert [g["v"] for g in got] == [3, 42]
    with pytest.raises(ValueError):
        _render(np.array([123]), "i", 2)
    got, _ = _render(np.array([True, False, True]), "b")
    assert [g["v"] for g in got] == [True, False, True]


def test_template_with_many_holes_of_mixed_kinds():
    rng = np.random.default_rng(2)
    n = 500
    a, b, c = rng.standard_normal(n), rng.integers(0, 10**6, n), rng.random(n) > 0.5
    tpl = Template(['{"a":', Hole("f"), ',"b":', Hole("i", 8), ',"c":', Hole("b"), ',"d":', Hole("f"),
                    ',"nested":{"e":', Hole("i", 8), "}}"])
    rows = tpl.render([a, b, c, -a, b + 1])
    for k, r in enumerate(rows):
        d = json.loads(r.tobytes())
        assert d["b"] == b[k] and d["c"] == bool(c[k]) and d["nested"]["e"] == b[k] + 1
        assert abs(d["a"] - a[k]) <= 1e-9 * abs(a[k]) and d["d"] == -d["a"]
    with pytest.raises(ValueError):
        tpl.render([a, b])


def test_omittable_members_vanish_where_there_is_no_value():
    tpl = Template(['{"a":', Hole("i", 4), ',"b":', Hole("f", omit_nonfinite=True), ',"c":',
                    Hole("f", omit_nonfinite=True), "}"])
    rows = tpl.render([np.array([1, 2, 3, 4]), np.array([1.5, np.nan, 2.5, np.inf]),
                       np.array([np.nan, 7.0, -1.0, np.nan])])
    got = [json.loads(r.tobytes()) for r in rows]
    assert got == [{"a": 1, "b": 1.5}, {"a": 2, "c": 7.0}, {"a": 3, "b": 2.5, "c": -1.0}, {"a": 4}]
    with pytest.raises(ValueError):
        Template(['{"b":', Hole("f", omit_nonfinite=True), "}"])  # first member: no comma to drop


def _numpy_reference(v):
    """The numpy formatter the compiled kernel replaced (commit 5125a1f), kept here as the
    reference the kernel's bytes must equal: (n,) float64 -> (n, 17) bytes."""
    v = np.asarray(v, dtype=np.float64)
    finite = np.isfinite(v)
    a = np.abs(v)
    a[~finite | (a < 1e-300)] = 0.0
    _, e2 = np.frexp(a)
    e = np.clip(np.floor((e2 - 1) * np.log10(2.0)).astype(np.int64), -300, 308)
    m = a / np.array([float(f"1e{k}") for k in range(-300, 309)])[e + 300]
    big = m >= 10.0
    m *= np.where(big, 0.1, 1.0)
    e += big
    q = np.rint(m * 1e9).astype(np.int64)
    carry = q >= 10**10
    q[carry] //= 10
    e[carry] += 1
    e[a == 0.0] = 0
    neg = np.signbit(v) & (a != 0.0)
    out = []
    for k in range(len(v)):
        if not finite[k]:
            out.append(b" " * 13 + b"null")
            continue
        d = b"%010d" % q[k]
        out.append((b"-" if neg[k] else b" ") + d[:1] + b"." + d[1:] + b"e%+04d" % e[k])
    return out


def test_floats_are_the_numpy_formatters_bytes_and_python_rounding():
    # byte for byte the formatter the trace had before the kernel (so traces keep their
    # text); and, independently, Python's correctly rounded "%.9e" in all but the cases
    # where the quotient a / 10**e rounds across a last-digit boundary (off by one unit)
    rng = np.random.default_rng(7)
    x = np.concatenate([SPECIAL, [1e-300, 9.999999999e-301, 1.7976931348623157e308, 0.5e-9, 2.5e-9],
                        rng.standard_normal(30000) * 10.0 ** rng.integers(-300, 300, 30000),
                        rng.integers(-10**6, 10**6, 5000) / 8.0])
    _, rows = _render(x)
    got = [bytes(r[5:5 + FLOAT_WIDTH]) for r in rows]
    assert got == _numpy_reference(x)
    off_by_one = 0
    for v, g in zip(x.tolist(), got):
        if not math.isfinite(v) or abs(v) < 1e-300:
            continue
        py = ("%.9e" % abs(v)).encode()
        mant, exp = py.split(b"e")
        want = (b"-" if v < 0 else b" ") + mant + b"e%+04d" % int(exp)
        if g != want:
            off_by_one += 1
            assert abs(float(g) - float(want)) <= 1.0000001e-9 * 10.0 ** int(exp) * 1.0000001, (v, g, want)
    assert off_by_one <= len(x) // 1000, off_by_one
