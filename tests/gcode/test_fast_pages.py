"""The fast path's arrays in their own mappings (orthopost/gcode/_pages.py).

Programs of the tests are small, below ``_pages.MIN_BYTES``, so the other tests run on
numpy's own arrays; here every array of the fast path goes through the mapped one (the
threshold set to 0) under each page policy, and the Toolpath must still be the general
interpreter's (the oracle of test_fast.assert_same) - and the pieces' the whole read's.
"""

from __future__ import annotations

import numpy as np
import pytest

from orthopost.gcode import GcodeOptions, _pages
from orthopost.gcode.fast import read_piece, try_fast
from tests.conftest import gen_hsm as load_gen_hsm

from .test_fast import FIELDS, assert_same, strict_fast_path  # noqa: F401 (autouse fixture)

gen_hsm = load_gen_hsm()


@pytest.fixture(params=["plain", "huge", "numpy"])
def every_array_mapped(monkeypatch, request):
    monkeypatch.setattr(_pages, "MIN_BYTES", 0)
    monkeypatch.setattr(_pages, "POLICY", request.param)
    return request.param


@pytest.mark.parametrize("dtype", [np.float64, np.int32, np.int8, bool])
@pytest.mark.parametrize("shape", [0, 7, (5, 3), (0, 3)])
def test_arrays_are_numpys(every_array_mapped, dtype, shape):
    a = _pages.empty(shape, dtype)
    z = _pages.zeros(shape, dtype)
    want = np.zeros(shape, dtype)
    for x in (a, z):
        assert x.shape == want.shape and x.dtype == want.dtype
        assert x.flags.c_contiguous and x.flags.writeable
    assert np.array_equal(z, want)
    a[...] = 1
    assert (a == 1).all()
    if every_array_mapped != "numpy" and a.size:
        assert not a.flags.owndata  # its own mapping (numpy's arrays own their data)


@pytest.mark.parametrize("seed,inch,header", [(0, False, False), (1, True, False),
                                               (2, False, True)])
def test_toolpath_in_mapped_arrays_is_the_general_interpreters(every_array_mapped, tmp_path,
                                                               seed, inch, header):
    text = gen_hsm.generate(1500, seed=seed, inch=inch, header=header)
    opts = GcodeOptions()
    if header:
        tbl = tmp_path / "t.tbl"
        tbl.write_text(gen_hsm.tool_table())
        opts = GcodeOptions(tool_table=str(tbl))
    tp = assert_same(text, options=opts)
    assert (tp.kind == 2).sum() > 50  # arcs: the centre, normal and sweep arrays written
    for f in FIELDS:
        assert not getattr(tp, f).flags.writeable


def test_pieces_in_mapped_arrays_are_the_whole_read(every_array_mapped):
    text = gen_hsm.generate(1200, seed=5)
    whole = try_fast(text)
    lines = text.splitlines(keepends=True)
    cuts = [0, 300, 301, 777, len(lines)]
    state, parts = None, []
    for a, b in zip(cuts[:-1], cuts[1:]):
        out = read_piece("".join(lines[a:b]), state, last=b == len(lines))
        assert out is not None
        tp, state = out
        parts.append(tp)
    for f in FIELDS:
        assert np.array_equal(np.concatenate([getattr(p, f) for p in parts]), getattr(whole, f),
                              equal_nan=np.dtype(getattr(whole, f).dtype).kind == "f"), f
