"""densify's compiled per-segment pass against the numpy one it replaced
(tests/densify/_densify_reference.py, commit 27d1f2c): every PathSamples array bit for
bit, on mixed paths (rapids, lines, arcs in three planes, helices, spirals, dwells,
zero-length moves) and on CAM output; the segment lengths are ``Toolpath.length``'s."""

from __future__ import annotations

import numpy as np
import pytest

from orthopost import densify as D

from . import _densify_reference as ref
from .test_densify import mixed_toolpath

FIELDS = ("p", "tangent", "curvature", "s", "u", "segment", "dwell", "seg_first", "seg_count",
          "tangent_in", "tangent_out")


def _same(a, b):
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        np.testing.assert_array_equal(x, y, err_msg=name)


def _lengths_are_toolpaths(samples, t):
    """``PathSamples.seg_length`` (what the time law reads instead of ``Toolpath.length``)
    is ``Toolpath.length`` bit for bit."""
    got, want = np.asarray(samples.seg_length), np.asarray(t.length, dtype=np.float64)
    assert got.shape == want.shape
    assert np.array_equal(got.view(np.int64), want.view(np.int64))


@pytest.mark.parametrize("max_step", [0.05, 0.5, 7.0])
def test_mixed_path_is_the_numpy_bits(max_step):
    t = mixed_toolpath()
    _same(D.densify(t, max_step), ref.densify(t, max_step))
    _same(D.densify(t, max_step, 1e-2), ref.densify(t, max_step, 1e-2))
    _lengths_are_toolpaths(D.densify(t, max_step), t)


def test_cam_output_is_the_numpy_bits():
    from orthopost.gcode import interpret
    from tests.conftest import gen_hsm

    t = interpret(gen_hsm().generate(4000, seed=11), "hsm.ngc")
    got = D.densify(t, 0.1)
    from orthopost.gcode.toolpath import SegmentKind

    assert (t.kind == SegmentKind.ARC).any() and (t.kind == SegmentKind.RAPID).any()
    _same(got, ref.densify(t, 0.1))
    length = D._segment_terms(t, 0.1, 1e-3)[0]
    np.testing.assert_array_equal(length, t.length)
    _lengths_are_toolpaths(got, t)


def test_empty_and_dwell_only_paths():
    from orthopost.gcode.toolpath import SegmentKind, Source, toolpath_from_records

    src = Source("t.ngc", "0" * 64, 2)
    for recs in ([], [{"kind": SegmentKind.DWELL, "start": (0, 0, 0), "end": (0, 0, 0),
                       "line": 1, "dwell": 1.0}]):
        t = toolpath_from_records(recs, src)
        _same(D.densify(t, 0.1), ref.densify(t, 0.1))
        _lengths_are_toolpaths(D.densify(t, 0.1), t)


def test_counts_alone_are_densifys():
    """``_counts`` (the sample limit's and the streamed run's) equals the compiled pass's."""
    t = mixed_toolpath()
    for max_step in (0.05, 0.5):
        length, count = D._segment_terms(t, max_step, 1e-3)[:2]
        np.testing.assert_array_equal(D._counts(t, t.length, max_step, 1e-3), count)
        np.testing.assert_array_equal(length, t.length)
