"""slice_result and summary_of: the chunk contract (orthopost/stream.py, docs/architecture.md).

Oracles: the whole-file Result (concatenating the chunks must give it back) and
densify run on each chunk's own toolpath alone (a chunk is "a program of its own").
"""

from __future__ import annotations

import numpy as np
import pytest

from orthopost.densify import densify
from orthopost.gcode.toolpath import SegmentKind
from orthopost.pipeline import run
from orthopost.stream import MORE_SUFFIX, Span, slice_result, summary_of

from ._programs import programs

NAMES = sorted(programs())


@pytest.fixture(scope="module")
def whole():
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = run(name, text=programs()[name])
        return cache[name]
    return get


def cuts_of(m: int, every: int) -> list[tuple[int, int]]:
    edges = list(range(0, m, every)) + [m]
    return list(zip(edges[:-1], edges[1:]))


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("every", [1, 3, 17])
def test_chunks_concatenate_to_the_whole(whole, name, every):
    r = whole(name)
    m = len(r.toolpath)
    chunks = [slice_result(r, a, b) for a, b in cuts_of(m, every)]
    assert [c.span.first_segment for c in chunks] == [a for a, _ in cuts_of(m, every)]
    assert [c.span.last for c in chunks] == [False] * (len(chunks) - 1) + [True]
    # neighbouring chunks share one sample: drop it from all but the first
    def cat(get):
        parts = [get(c) for c in chunks]
        return np.concatenate([parts[0]] + [p[1:] for p in parts[1:]])
    for name_ in ("p", "s"):
        np.testing.assert_array_equal(cat(lambda c: getattr(c.samples, name_)),
                                      getattr(r.samples, name_))
    np.testing.assert_array_equal(cat(lambda c: c.joints.rho), r.joints.rho)
    np.testing.assert_array_equal(cat(lambda c: c.plan.speed), r.plan.speed)
    np.testing.assert_array_equal(cat(lambda c: c.plan.rho_ddot), r.plan.rho_ddot)
    t = np.concatenate([c.plan.t[1:] for c in chunks])
    np.testing.assert_array_equal(t, r.plan.t[1:])
    seg = np.concatenate([c.samples.segment[1:] + c.span.first_segment for c in chunks])
    np.testing.assert_array_equal(seg, r.samples.segment[1:])
    for c in chunks:
        assert c.span.first_sample + len(c.samples) - 1 <= len(r.samples) - 1
        np.testing.assert_array_equal(c.samples.p[0], r.samples.p[c.span.first_sample])
    np.testing.assert_array_equal(np.concatenate([c.plan.seg_time for c in chunks]),
                                  r.plan.seg_time)
    np.testing.assert_array_equal(np.concatenate([c.toolpath.line for c in chunks]),
                                  r.toolpath.line)
    events = [(e.segment + c.span.first_segment, e.words) for c in chunks for e in c.toolpath.events]
    assert events == [(e.segment, e.words) for e in r.toolpath.events]


@pytest.mark.parametrize("name", NAMES)
def test_a_chunk_is_a_program_of_its_own(whole, name):
    """Densify the chunk's toolpath alone: the same samples (s shifted), the same dwells."""
    r = whole(name)
    m = len(r.toolpath)
    for a, b in cuts_of(m, 5):
        c = slice_result(r, a, b)
        own = densify(c.toolpath, r.options.max_step, r.options.chord_tolerance)
        np.testing.assert_allclose(c.samples.p, own.p, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(c.samples.segment, own.segment)
        np.testing.assert_array_equal(c.samples.u, own.u)
        np.testing.assert_array_equal(c.samples.seg_first, own.seg_first)
        np.testing.assert_array_equal(c.samples.dwell, own.dwell)
        np.testing.assert_allclose(c.samples.s - c.samples.s[0], own.s, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(c.samples.tangent[1:], own.tangent[1:], atol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_times_run_on_across_chunks(whole, name):
    r = whole(name)
    chunks = [slice_result(r, a, b) for a, b in cuts_of(len(r.toolpath), 4)]
    assert chunks[0].plan.t[0] == 0.0
    for prev, nxt in zip(chunks, chunks[1:]):
        # the next chunk starts when the previous one (its own dwells included) ends
        assert nxt.plan.t[0] == pytest.approx(prev.plan.cycle_time, rel=1e-12, abs=1e-12)
        # and the sum of a chunk's segment times is its duration
        assert prev.plan.cycle_time - prev.plan.t[0] == pytest.approx(
            prev.plan.seg_time.sum(), rel=1e-9, abs=1e-9)
    assert chunks[-1].plan.cycle_time == pytest.approx(r.plan.cycle_time, rel=1e-12)
    total_dwell = sum(c.samples.dwell.sum() for c in chunks)
    assert total_dwell == pytest.approx(float(np.sum(r.toolpath.dwell)), rel=1e-12, abs=0)
    # tool runs: joined across cuts they are the whole plan's
    runs = []
    for c in chunks:
        for tt in c.plan.tool_times:
            if runs and runs[-1][0] == tt.tool and abs(runs[-1][1] + runs[-1][2] - tt.start) < 1e-9:
                runs[-1][2] += tt.duration
            else:
                runs.append([tt.tool, tt.start, tt.duration])
    want = [[tt.tool, tt.start, tt.duration] for tt in r.plan.tool_times]
    assert [x[0] for x in runs] == [x[0] for x in want]
    np.testing.assert_allclose([x[1:] for x in runs], [x[1:] for x in want], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("name", ["stroke.ngc", "conditioning.ngc", "many-warnings.ngc"])
def test_diagnostics_go_to_the_chunk_of_their_worst_sample(whole, name):
    r = whole(name)
    with_samples = [d for d in r.diagnostics if d.worst_sample is not None]
    assert with_samples  # these programs do break limits
    for every in (1, 7):
        chunks = [slice_result(r, a, b) for a, b in cuts_of(len(r.toolpath), every)]
        got = []
        for c in chunks:
            lo, hi = c.span.first_sample, c.span.first_sample + len(c.samples) - 1
            for d in c.diagnostics:
                assert lo <= d.worst_sample <= hi  # whole-program indices, inside the chunk
                seg = c.samples.segment[d.worst_sample - lo] if d.worst_sample > lo else None
                if seg is not None:
                    assert c.toolpath.line[seg] == d.line
                assert MORE_SUFFIX.search(d.message) is None
                got.append(d)
            assert not c.toolpath.diagnostics
        want = [d.with_(message=MORE_SUFFIX.sub("", d.message)) for d in with_samples]
        assert sorted(got, key=repr) == sorted(want, key=repr)


def test_slice_needs_a_chunk_of_a_whole_program(whole):
    r = whole("pocket.ngc")
    m = len(r.toolpath)
    for a, b in ((0, 0), (3, 2), (0, m + 1), (-1, 2)):
        with pytest.raises(ValueError):
            slice_result(r, a, b)
    with pytest.raises(ValueError):
        slice_result(slice_result(r, 0, m), 0, 2)


def test_summary_of_a_whole_result(whole):
    r = whole("stroke.ngc")
    s = summary_of(r)
    assert s.n_samples == len(r.samples) and s.segments == len(r.toolpath)
    assert s.cycle_time == r.plan.cycle_time and s.diagnostics == r.diagnostics
    assert not s.passed and s.passed == r.passed
    assert s.extrema["rho_max"][0] > 383.1  # stroke.ngc drives actuator 1 past its stroke
    assert r.span is None and slice_result(r, 0, len(r.toolpath)).span == Span(0, 0, True)


def test_dwell_at_a_cut_is_split_by_ownership(whole):
    r = whole("dwells-tools.ngc")
    kinds = r.toolpath.kind
    d = int(np.flatnonzero(kinds == SegmentKind.DWELL)[0])  # cut just before a dwell
    left, right = slice_result(r, 0, d), slice_result(r, d, len(kinds))
    assert left.samples.dwell[-1] == 0.0
    assert right.samples.dwell[0] == pytest.approx(r.toolpath.dwell[d], rel=1e-15)
    assert right.plan.t[1] - right.plan.t[0] >= right.samples.dwell[0]
