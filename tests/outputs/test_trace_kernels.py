"""The trace's compiled kernels (orthopost/outputs/_trace_kernels.py) against references
written without them: the numpy code they replaced (kept here, bit for bit), numpy's own
rint / floor, Python's integers, and ``trace._sample_columns`` (the numpy definition of
every per-sample field)."""

from __future__ import annotations

import numpy as np

from orthopost.outputs import _trace_kernels as K
from orthopost.outputs import _trace_scene as scene
from orthopost.outputs.trace import ScenePoints, _Rows, _sample_columns

from .test_trace import result  # noqa: F401  (module fixture)


def _numpy_leg_frames(p_k, rho, revolute_axes):
    """The numpy leg frames the kernels replaced (commit 5125a1f), as the reference."""
    def quaternion(R):
        m00, m11, m22 = R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]
        tr = m00 + m11 + m22
        k = np.argmax(np.stack([tr, m00, m11, m22], axis=1), axis=1)
        q = np.empty((len(R), 4))
        s = np.sqrt(np.maximum(1.0 + tr, 1e-300)) * 2
        qw = np.stack([(R[:, 2, 1] - R[:, 1, 2]) / s, (R[:, 0, 2] - R[:, 2, 0]) / s,
                       (R[:, 1, 0] - R[:, 0, 1]) / s, 0.25 * s], axis=1)
        s = np.sqrt(np.maximum(1.0 + m00 - m11 - m22, 1e-300)) * 2
        qx = np.stack([0.25 * s, (R[:, 0, 1] + R[:, 1, 0]) / s, (R[:, 0, 2] + R[:, 2, 0]) / s,
                       (R[:, 2, 1] - R[:, 1, 2]) / s], axis=1)
        s = np.sqrt(np.maximum(1.0 - m00 + m11 - m22, 1e-300)) * 2
        qy = np.stack([(R[:, 0, 1] + R[:, 1, 0]) / s, 0.25 * s, (R[:, 1, 2] + R[:, 2, 1]) / s,
                       (R[:, 0, 2] - R[:, 2, 0]) / s], axis=1)
        s = np.sqrt(np.maximum(1.0 - m00 - m11 + m22, 1e-300)) * 2
        qz = np.stack([(R[:, 0, 2] + R[:, 2, 0]) / s, (R[:, 1, 2] + R[:, 2, 1]) / s, 0.25 * s,
                       (R[:, 1, 0] - R[:, 0, 1]) / s], axis=1)
        for case, val in enumerate((qw, qx, qy, qz)):
            q[k == case] = val[k == case]
        return q / np.linalg.norm(q, axis=1, keepdims=True), k

    out, cases = np.empty((len(p_k), 3, 4)), []
    eye = np.eye(3)
    for i in range(3):
        v = p_k - rho[:, i:i + 1] * eye[i]
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        u = revolute_axes[i]
        y = u - (v @ u)[:, None] * v
        y /= np.linalg.norm(y, axis=1, keepdims=True)
        R = np.stack([v, y, np.cross(v, y)], axis=2)
        ok = np.isfinite(R).all(axis=(1, 2))
        out[:, i] = np.nan
        out[ok, i], k = quaternion(R[ok])
        cases.append(k)
    return out, np.concatenate(cases)


def test_leg_frames_are_the_numpy_versions_bits_in_every_branch():
    rng = np.random.default_rng(11)
    n = 20000
    p = rng.standard_normal((n, 3)) * 300.0  # far and wide: every Shepperd branch
    rho = 250.0 + 100.0 * rng.random((n, 3))
    p[::97] = np.nan  # unreachable samples: NaN quaternions
    axes_sets = [np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]),  # the Orthoglide's
                 np.linalg.qr(rng.standard_normal((3, 3)))[0]]  # general axes: matmul rounding
    for axes in axes_sets:
        want, cases = _numpy_leg_frames(p, rho, axes)
        got = scene.leg_frames(p, rho, axes)
        assert set(cases.tolist()) == {0, 1, 2, 3}
        assert np.array_equal(got, want, equal_nan=True)
        assert np.isnan(got[::97]).all()
        np.testing.assert_allclose(np.linalg.norm(got[1::97], axis=2), 1.0, rtol=1e-15)


def test_gathered_fields_are_the_numpy_columns_bit_for_bit(result):  # noqa: F811
    idx = np.array([0, 1, 5, 17, len(result.samples) - 1])
    t = np.asarray(result.plan.t)[idx] + 0.25  # the writer's own times are taken as given
    ns = np.array([3, 4, 5, 9, 12])
    rows = _Rows.of(result, idx, t, ns, 1000, 70)
    want = _sample_columns(result, idx, 1000, 70)
    for j, name in enumerate(K.SAMPLE_FLOATS):
        assert np.array_equal(rows.F[:, j], t if name == "t" else want[name], equal_nan=True), name
    for j, name in enumerate(K.SAMPLE_INTS):
        assert np.array_equal(rows.I[:, j], ns if name == "ns" else want[name].astype(np.int64)), name
    assert np.array_equal(rows.p_k, result.joints.p_k[idx]) and np.array_equal(rows.rho, result.joints.rho[idx])


def test_times_and_interval_starts_match_numpy():
    rng = np.random.default_rng(5)
    t = np.sort(np.concatenate([rng.random(5000) * 30.0, np.arange(40) * 0.5e-9,  # rint's ties
                                [0.0, 0.0, 0.01, 0.01, -1e-12]]))
    t[:3] = -1e-9, -1e-12, 0.0  # a negative time is logged at 0
    for rate, prev, floor in ((100.0, None, 0), (7.0, np.floor(t[0] * 7.0), 0), (1000.0, -5.0, 10**10)):
        ns = np.empty(len(t), dtype=np.int64)
        first = np.empty(len(t), dtype=bool)
        K.times_and_firsts(t, rate, 0.0 if prev is None else prev, prev is not None, floor, ns, first)
        want = np.maximum.accumulate(np.maximum(np.rint(np.maximum(t, 0.0) * 1e9).astype(np.int64), floor))
        assert np.array_equal(ns, want)
        b = np.floor(t * rate)
        assert np.array_equal(first, np.concatenate([[prev is None or b[0] != prev], b[1:] != b[:-1]]))


def test_scene_priorities_by_trailing_zero_bits():
    rng = np.random.default_rng(3)
    corner = rng.random(3000) < 0.05
    for g0, before, level in ((0, 0, 0), (12345, 17, 3), (1 << 20, 5, 66)):
        keep = np.empty(len(corner), dtype=np.int64)
        prio = np.empty(len(corner), dtype=np.int64)
        k, seen = K.scene_select(g0, corner, before, level, ScenePoints._ALWAYS, ScenePoints._CORNER, keep, prio)
        want, c = [], before
        for j, is_corner in enumerate(corner.tolist()):
            g = g0 + j
            c += is_corner
            x = max(c if is_corner else g, 1)
            p = (ScenePoints._ALWAYS if g == 0 else
                 (ScenePoints._CORNER if is_corner else 0) + (x & -x).bit_length() - 1)
            if p >= level:
                want.append((j, p))
        assert seen == before + int(corner.sum())
        assert [(int(a), int(b)) for a, b in zip(keep[:k], prio[:k])] == want
