"""Densify: spacing, chord tolerance, traceability, derivatives (checked by finite differences)."""

import math

import numpy as np
import pytest

from orthopost.densify import densify
from orthopost.gcode.toolpath import SegmentKind, Source, toolpath_from_records

SRC = Source("t.ngc", "0" * 64, 10)


def tp(*records):
    return toolpath_from_records(list(records), SRC)


def line(a, b, ln, kind=SegmentKind.LINE, feed=1000.0):
    return {"kind": kind, "start": a, "end": b, "line": ln, "feed": feed}


def arc(start, end, center, normal, sweep, ln):
    return {"kind": SegmentKind.ARC, "start": start, "end": end, "center": center,
            "normal": normal, "sweep": sweep, "line": ln, "feed": 1000.0}


def test_lines_spacing_and_traceability():
    t = tp(line((0, 0, 0), (10, 0, 0), 3, SegmentKind.RAPID), line((10, 0, 0), (10, 1.2, 0), 4))
    s = densify(t, max_step=0.5)
    # 10 mm in 20 steps, 1.2 mm in 3 steps, plus the start point
    assert len(s) == 1 + 20 + 3
    np.testing.assert_allclose(s.p[0], (0, 0, 0))
    np.testing.assert_allclose(s.p[-1], (10, 1.2, 0))
    assert np.all(np.diff(s.s) <= 0.5 + 1e-12)
    assert s.s[-1] == pytest.approx(11.2)
    assert list(t.line[s.segment[[0, 20, 21, 23]]]) == [3, 3, 4, 4]
    np.testing.assert_allclose(s.tangent[5], (1, 0, 0))
    np.testing.assert_allclose(s.tangent[22], (0, 1, 0))
    # no repeated points
    assert np.all(np.linalg.norm(np.diff(s.p, axis=0), axis=1) > 0)


def test_arc_points_on_circle_within_chord_tolerance():
    r = 20.0
    # G2-like quarter turn, clockwise about +z (negative sweep), centre at origin
    t = tp(arc((r, 0, 0), (0, -r, 0), (0, 0, 0), (0, 0, 1), -math.pi / 2, 7))
    s = densify(t, max_step=5.0, chord_tolerance=1e-3)
    rad = np.linalg.norm(s.p[:, :2], axis=1)
    np.testing.assert_allclose(rad, r, atol=1e-9)
    # every chord's midpoint within 1 um of the circle
    mid = 0.5 * (s.p[1:] + s.p[:-1])
    assert np.max(r - np.linalg.norm(mid[:, :2], axis=1)) <= 1e-3 + 1e-12
    np.testing.assert_allclose(s.p[-1], (0, -r, 0), atol=1e-12)
    assert s.s[-1] == pytest.approx(r * math.pi / 2)
    # clockwise: y decreases from the start
    assert s.p[1, 1] < 0


def test_helix_length_and_derivatives_by_finite_differences():
    r, h, sweep = 10.0, 4.0, 2 * math.pi * 1.5
    t = tp(arc((r, 0, 0), (r * math.cos(sweep), r * math.sin(sweep), h), (0, 0, 0), (0, 0, 1), sweep, 2))
    s = densify(t, max_step=0.05, chord_tolerance=1e-4)
    assert s.s[-1] == pytest.approx(math.hypot(r * sweep, h))
    np.testing.assert_allclose(s.p[-1, 2], h)
    # tangent = dp/ds and curvature = d2p/ds2, by central differences of the samples
    ds = np.diff(s.s)
    fd_t = (s.p[2:] - s.p[:-2]) / (ds[1:] + ds[:-1])[:, None]
    np.testing.assert_allclose(s.tangent[1:-1], fd_t, atol=1e-4)
    fd_c = (s.p[2:] - 2 * s.p[1:-1] + s.p[:-2]) / (ds[1:, None] ** 2)
    np.testing.assert_allclose(s.curvature[1:-1], fd_c, atol=1e-4)
    # a helix's curvature magnitude is r / (r^2 + c^2), c = h / sweep
    c = h / sweep
    np.testing.assert_allclose(np.linalg.norm(s.curvature, axis=1), r / (r * r + c * c), rtol=1e-9)


def test_dwell_attaches_to_standing_point_and_zero_length_skipped():
    t = tp(line((0, 0, 0), (1, 0, 0), 1),
           {"kind": SegmentKind.DWELL, "start": (1, 0, 0), "end": (1, 0, 0), "line": 2, "dwell": 1.5},
           line((1, 0, 0), (1, 0, 0), 3),
           line((1, 0, 0), (2, 0, 0), 4))
    s = densify(t, max_step=0.5)
    assert len(s) == 5
    assert list(s.seg_count) == [2, 0, 0, 2]
    np.testing.assert_allclose(s.dwell, [0, 0, 1.5, 0, 0])
    np.testing.assert_allclose(s.p[2], (1, 0, 0))


def test_end_tangents_for_corner_model():
    t = tp(line((0, 0, 0), (1, 0, 0), 1),
           arc((1, 0, 0), (1, 2, 0), (1, 1, 0), (0, 0, 1), math.pi, 2))
    s = densify(t)
    np.testing.assert_allclose(s.tangent_out[0], (1, 0, 0))
    # CCW half circle starting below the centre moves in +x first, ends moving in -x
    np.testing.assert_allclose(s.tangent_in[1], (1, 0, 0), atol=1e-12)
    np.testing.assert_allclose(s.tangent_out[1], (-1, 0, 0), atol=1e-12)


def test_bad_step_is_misuse():
    with pytest.raises(ValueError):
        densify(tp(line((0, 0, 0), (1, 0, 0), 1)), max_step=0)


def test_arc_with_slightly_different_end_radius_ends_at_its_end_point():
    # end radius 10.002 vs start radius 10 (within rs274's tolerance): a gentle spiral
    r0, r1 = 10.0, 10.002
    end = (0.0, r1, 0.0)
    t = tp(arc((r0, 0, 0), end, (0, 0, 0), (0, 0, 1), math.pi / 2, 1),
           line(end, (-5.0, r1, 0.0), 2))
    s = densify(t, max_step=0.1)
    last = s.seg_first[0] + s.seg_count[0] - 1
    np.testing.assert_allclose(s.p[last], end, atol=1e-12)
    rad = np.linalg.norm(s.p[: last + 1, :2], axis=1)
    assert np.all(np.diff(rad) >= -1e-12) and rad[0] == pytest.approx(r0)
    # derivatives still match finite differences
    ds = np.diff(s.s[: last + 1])
    fd_t = (s.p[2:last + 1] - s.p[: last - 1]) / (ds[1:] + ds[:-1])[:, None]
    np.testing.assert_allclose(s.tangent[1:last], fd_t, atol=1e-4)


def mixed_toolpath():
    """Rapids, lines, arcs in three planes, a helix, a spiral, a dwell and a zero-length move."""
    recs, p = [], np.zeros(3)
    rng = np.random.default_rng(5)
    for i in range(60):
        kind = i % 5
        if kind in (0, 1, 2):
            q = p + rng.normal(size=3) * 3
            recs.append(line(tuple(p), tuple(q), i + 1,
                             SegmentKind.RAPID if kind == 0 else SegmentKind.LINE))
        elif kind == 3:
            normal = np.eye(3)[i % 3]
            center = p + np.cross(normal, rng.normal(size=3))
            v = p - center
            sweep = rng.uniform(-2 * np.pi, 2 * np.pi)
            w = np.cross(normal, v)
            grow = 1.0 + 1e-4 * (i % 2)  # every other arc a gentle spiral
            q = center + grow * (v * math.cos(sweep) + w * math.sin(sweep)) + normal * (i % 3)
            recs.append(arc(tuple(p), tuple(q), tuple(center), tuple(normal), sweep, i + 1))
        else:
            recs.append({"kind": SegmentKind.DWELL, "start": tuple(p), "end": tuple(p),
                         "line": i + 1, "dwell": 0.5})
            q = p
            recs.append(line(tuple(p), tuple(p), i + 1))
        p = np.asarray(q, dtype=float)
    return tp(*recs)


def test_chunking_changes_no_bit():
    # small chunks hold lines only (the line formula) or both kinds (the arc
    # formula, which must give lines the same bits); one chunk holds all
    t = mixed_toolpath()
    ref = densify(t, max_step=0.05, chunk=10**7)
    assert len(ref) > 2000
    for chunk in (1, 3, 64, 1000):
        got = densify(t, max_step=0.05, chunk=chunk)
        for name in ("p", "tangent", "curvature", "s", "u", "segment", "dwell", "seg_first",
                     "seg_count", "tangent_in", "tangent_out"):
            np.testing.assert_array_equal(getattr(got, name), getattr(ref, name),
                                          err_msg=f"{name}, chunk {chunk}")
    # line samples are start + (k / K) (end - start) at k = 1..K, tangent (end - start) / length
    for i in np.flatnonzero((t.kind != SegmentKind.ARC) & (ref.seg_count > 0)):
        K, f = ref.seg_count[i], ref.seg_first[i]
        d = t.end[i] - t.start[i]
        want = t.start[i] + (np.arange(1, K + 1) / K)[:, None] * d
        np.testing.assert_array_equal(ref.p[f:f + K], want)
        np.testing.assert_allclose(ref.tangent[f:f + K], np.broadcast_to(
            d / np.linalg.norm(d), (K, 3)), rtol=0, atol=1e-15)
        assert not ref.curvature[f:f + K].any()
    # s is the running sum of length / K over the samples
    steps = np.repeat(t.length / np.maximum(ref.seg_count, 1), ref.seg_count)
    np.testing.assert_allclose(ref.s[1:], np.cumsum(steps), rtol=1e-13)


def test_bad_chunk_is_misuse():
    with pytest.raises(ValueError, match="chunk"):
        densify(tp(line((0, 0, 0), (1, 0, 0), 1)), chunk=0)
