"""The streamed run equals the whole-file run cut at the same places (issue #6).

For every program and several chunk sizes (down to a few samples, i.e. a cut every
move or two), each chunk ``run_chunks`` yields must equal ``slice_result`` of the
whole-file ``run`` for the same segments, and the Summary must equal
``summary_of(run(...))``: arrays within 1e-9 relative, integer arrays, diagnostics,
checks, per-block results and cycle time equal.  The whole-file run is the oracle:
it plans the program in one piece, so its look-ahead sees everything.
"""

from __future__ import annotations

import math
from dataclasses import fields, is_dataclass, replace

import numpy as np
import pytest

from orthopost.machine import default_machine
from orthopost.pipeline import Options, run
from orthopost.stream import Summary, run_chunks, slice_result, summary_of

from ._programs import programs

RTOL = 1e-9

#: the jerk-limited law filters s(t) on a time grid that starts at its plan's t = 0, so a
#: window planned from another origin rounds that grid differently: agreement to 1e-6
#: (measured 1.2e-8, then 1.5e-7 after the law's "v from a first plan") instead of 1e-9
JERK_RTOL = 1e-6


def slow_machine():
    """Actuators at 300 mm/s: the safe law holds F60000 moves down (AV004 runs)."""
    m = default_machine()
    return replace(m, joints=replace(m.joints, velocity_max=(300.0, 300.0, 300.0)))


def same(x, y, where="", rtol=None):
    """Assert x == y: floats (and float arrays, scaled by their largest value) within rtol."""
    if rtol is not None:
        global RTOL
        saved, RTOL = RTOL, rtol
        try:
            return same(x, y, where)
        finally:
            RTOL = saved
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        x, y = np.asarray(x), np.asarray(y)
        assert x.shape == y.shape and x.dtype == y.dtype, where
        if x.dtype.kind == "f":
            scale = np.nanmax(np.abs(y)) if y.size and not np.all(np.isnan(y)) else 1.0
            np.testing.assert_allclose(x, y, rtol=0, atol=RTOL * max(scale, 1e-300),
                                       err_msg=where)
        else:
            np.testing.assert_array_equal(x, y, err_msg=where)
    elif isinstance(x, float) or isinstance(y, float):
        assert (x is None) == (y is None), where
        if x is not None and not (math.isnan(x) and math.isnan(y)):
            assert x == pytest.approx(y, rel=RTOL, abs=RTOL), where
    elif is_dataclass(x) and not isinstance(x, type):
        assert type(x) is type(y), where
        names = [f.name for f in fields(x)]
        for n in names:
            if n in ("machine", "options", "source"):
                assert getattr(x, n) is getattr(y, n) or getattr(x, n) == getattr(y, n), where + n
                continue
            same(getattr(x, n), getattr(y, n), f"{where}.{n}")
    elif isinstance(x, (tuple, list)):
        assert len(x) == len(y), f"{where}: {len(x)} != {len(y)}"
        for i, (u, v) in enumerate(zip(x, y)):
            same(u, v, f"{where}[{i}]")
    elif isinstance(x, dict):
        assert x.keys() == y.keys(), where
        for k in x:
            same(x[k], y[k], f"{where}[{k}]")
    else:
        assert x == y, f"{where}: {x!r} != {y!r}"


def ties_like(c, ref):
    """Chunk ``c`` with each rho_ddot that is ``ref``'s negated (within RTOL) given ``ref``'s
    sign: at an exact stop between two moves at the acceleration limit the arriving step
    decelerates and the leaving one accelerates by the same amount, and the law reports
    whichever rounds larger (-16999.983000000022 against 16999.982999999993 in a window
    that starts elsewhere); every other value keeps its sign."""
    x, y = c.plan.rho_ddot, ref.plan.rho_ddot
    if x.shape != y.shape:
        return c
    scale = max(float(np.nanmax(np.abs(y))) if y.size else 1.0, 1e-300)
    tie = (np.sign(x) == -np.sign(y)) & (np.abs(np.abs(x) - np.abs(y)) <= RTOL * scale)
    if not tie.any():
        return c
    return replace(c, plan=replace(c.plan, rho_ddot=np.where(tie, y, x)))


CASES = [(name, None, False, chunk) for name in sorted(programs()) for chunk in (3, 40, 250)]
CASES += [("fast-feeds.ngc", "slow", False, chunk) for chunk in (3, 40)]
# the workspace margin (WS001: one per program, the smallest over the chunks) costs a ray
# cast per chunk: one chunk size each
CASES += [("pocket.ngc", None, True, 60), ("stroke.ngc", None, True, 20),
          ("hsm-g64.ngc", "slow", True, 300)]


def _run(name, machine, margin, chunk):
    m = slow_machine() if machine == "slow" else default_machine()
    opts = replace(Options(), workspace_margin=margin, chunk_samples=chunk)
    text = programs()[name]
    return run(name, m, opts, text=text), list(run_chunks(name, m, opts, text=text))


@pytest.mark.parametrize("name,machine,margin,chunk", CASES)
def test_chunks_equal_slices_of_the_whole_run(name, machine, margin, chunk):
    whole, out = _run(name, machine, margin, chunk)
    chunks, summary = out[:-1], out[-1]
    assert isinstance(summary, Summary)
    n = len(whole.samples)
    if n > chunk:  # really streamed
        assert len(chunks) >= min(n // chunk // 2, len(whole.toolpath) // 2, 2)
    edges = [c.span.first_segment for c in chunks] + [len(whole.toolpath)]
    assert edges[0] == 0 and all(a < b for a, b in zip(edges, edges[1:]))
    for c, (a, b) in zip(chunks, zip(edges, edges[1:])):
        want = slice_result(whole, a, b)
        same(ties_like(c, want), want, f"{name} chunk [{a}, {b})")
    same(summary, summary_of(whole), f"{name} summary")


@pytest.mark.parametrize("law,jerk,name", [("programmed", False, "hsm-g64.ngc"),
                                            ("constant", False, "hsm-g64.ngc"),
                                            ("safe", True, "dwells-tools.ngc"),
                                            ("safe", True, "zigzag-g64.ngc"),
                                            ("programmed", True, "zigzag-g61.1.ngc")])
def test_other_time_laws_stream_too(law, jerk, name):
    text = programs()[name]
    opts = replace(Options(), feed_mode=law, jerk=jerk, chunk_samples=50)
    whole = run("p", options=opts, text=text)
    out = list(run_chunks("p", options=opts, text=text))
    assert len(out) > 5
    tol = JERK_RTOL if jerk else RTOL

    def sign_free(r):
        # where the arriving and leaving steps' accelerations are equal and opposite, the
        # law reports whichever rounds larger: under jerk, with 1e-8 differences, either
        return replace(r, plan=replace(r.plan, rho_ddot=np.abs(r.plan.rho_ddot))) if jerk else r

    for c in out[:-1]:
        a = c.span.first_segment
        same(sign_free(c), sign_free(slice_result(whole, a, a + len(c.toolpath))),
             f"{law} chunk {a}", rtol=tol)
    same(out[-1], summary_of(whole), f"{law} summary", rtol=tol)


def test_a_small_program_is_one_chunk_identical_to_the_whole_run():
    text = programs()["pocket.ngc"]
    whole = run("p", text=text)
    out = list(run_chunks("p", text=text))
    assert len(out) == 2 and out[0].span.last and out[0].span.first_sample == 0
    same(out[0], slice_result(whole, 0, len(whole.toolpath)))
    for k in ("velocity", "acceleration", "jerk"):  # bit for bit: the very same plan
        np.testing.assert_array_equal(getattr(out[1].utilisation, k),
                                      getattr(whole.plan.utilisation, k))
    assert out[1].diagnostics == whole.diagnostics and out[1].cycle_time == whole.plan.cycle_time


def test_an_empty_or_bad_program_streams_its_diagnostics():
    out = list(run_chunks("e", text="G1 X10 (no feed)\nM30\n"))
    whole = run("e", text="G1 X10 (no feed)\nM30\n")
    assert out[-1].diagnostics == whole.diagnostics and not out[-1].passed
    out = list(run_chunks("e", text=""))
    assert out[-1].n_samples == 0


def test_the_streamed_sample_limit_is_per_move_and_per_program():
    text = programs()["pocket.ngc"]
    small = replace(Options(), max_samples=100, max_streamed_samples=10**9, chunk_samples=200)
    codes = {d.code for d in list(run_chunks("p", options=small, text=text))[-1].diagnostics}
    assert "GC023" in codes  # the full circle alone needs more than 100 samples
    ok = replace(Options(), max_samples=400, max_streamed_samples=10**9, chunk_samples=200)
    summary = list(run_chunks("p", options=ok, text=text))[-1]
    assert "GC023" not in {d.code for d in summary.diagnostics}
    assert summary.n_samples > 400  # more than the whole-file limit: streaming takes it
    tight = replace(ok, max_streamed_samples=1000)
    assert "GC023" in {d.code for d in list(run_chunks("p", options=tight, text=text))[-1].diagnostics}


def test_fixture_collisions_stream_too():
    """The collision check (CL codes: runs of samples where a body meets a fixture mesh)."""
    trimesh = pytest.importorskip("trimesh")
    from orthopost.geometry.fixture import fixture_from_triangles

    box = trimesh.creation.box(bounds=[[-40, -40, -70], [40, 40, -8]])
    fx = fixture_from_triangles(box.triangles, "box.stl")
    text = programs()["pocket.ngc"]  # cuts down to Z-15: into the box
    opts = replace(Options(), fixtures=(fx,), chunk_samples=60)
    whole = run("p", options=opts, text=text)
    assert any(d.code.startswith("CL") for d in whole.diagnostics)
    out = list(run_chunks("p", options=opts, text=text))
    cuts = [c.span.first_sample for c in out[1:-1]]
    crossing = [d for d in whole.diagnostics if d.code == "CL001"
                and any(d.first_sample <= f < d.last_sample for f in cuts)]
    assert crossing  # a contact run that the cuts split: the Summary joins it again
    for c in out[:-1]:
        a = c.span.first_segment
        same(c, slice_result(whole, a, a + len(c.toolpath)), f"chunk {a}")
    same(out[-1], summary_of(whole), "summary")


def test_the_margin_ray_casts_only_chunks_that_can_hold_the_worst(monkeypatch):
    """WS001 streamed: each chunk's ray casting (the exact margin, ~0.1-0.5 s) runs only if
    its first-order worst could beat the smallest margin of the chunks before it; the
    program's margin is still the whole-file run's."""
    from orthopost.geometry import workspace as ws

    calls = []
    real = ws.refine_margin

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(ws, "refine_margin", counting)
    whole, out = _run("pocket.ngc", None, True, 60)  # the whole-file run, then the streamed one
    chunks, summary = out[:-1], out[-1]
    streamed_calls = len(calls) - 1
    assert len(chunks) >= 10
    assert 1 <= streamed_calls < len(chunks)  # (14 chunks, 8 ray casts here)
    ws1 = [d for d in summary.diagnostics if d.code == "WS001"]
    ref = [d for d in whole.diagnostics if d.code == "WS001"]
    assert len(ws1) == len(ref) == 1
    assert (ws1[0].value, ws1[0].line, ws1[0].worst_sample) == (ref[0].value, ref[0].line,
                                                                  ref[0].worst_sample)
