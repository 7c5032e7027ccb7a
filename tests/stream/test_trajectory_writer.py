"""TrajectoryWriter: the joint trajectory chunk by chunk equals write_trajectory's on the
whole program (CSV byte for byte, NPZ array for array), for any cut."""

from __future__ import annotations

import numpy as np
import pytest

from orthopost.outputs.atomic import OutputRefused
from orthopost.outputs.trajectory import TrajectoryWriter, read_trajectory, write_trajectory
from orthopost.pipeline import run
from orthopost.stream import slice_result, summary_of

from ._programs import programs


def splits(m: int):
    """Several ways to cut m segments: single cuts, every segment, an uneven pattern."""
    yield [0, m]
    yield [0, m // 2, m]
    yield list(range(0, m, 1)) + [m]
    yield sorted({0, 1, 2, m // 3, m // 3 + 1, m - 1, m})


@pytest.mark.parametrize("name", ["dwells-tools.ngc", "pocket.ngc", "hsm-g64.ngc"])
@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_any_cut_writes_the_one_shot_file(tmp_path, name, suffix):
    r = run(name, text=programs()[name])
    ref = tmp_path / f"ref{suffix}"
    assert write_trajectory(ref, r).written
    for k, edges in enumerate(splits(len(r.toolpath))):
        out = tmp_path / f"cut{k}{suffix}"
        w = TrajectoryWriter(out)
        for a, b in zip(edges, edges[1:]):
            if a < b:
                w.add(slice_result(r, a, b))
        done = w.close(summary_of(r))
        assert done.written
        if suffix == ".csv":
            assert out.read_bytes() == ref.read_bytes(), edges
        else:
            x, y = read_trajectory(out), read_trajectory(ref)
            for f in ("t", "rho", "rho_dot", "rho_ddot", "line"):
                np.testing.assert_array_equal(getattr(x, f), getattr(y, f))
            assert x.period == y.period
            with np.load(out) as zx, np.load(ref) as zy:
                assert sorted(zx.files) == sorted(zy.files)
                assert str(zx["source_sha256"]) == r.source.sha256


def test_the_whole_result_is_its_own_chunk(tmp_path):
    r = run("p", text=programs()["dwells-tools.ngc"])
    write_trajectory(tmp_path / "a.csv", r)
    w = TrajectoryWriter(tmp_path / "b.csv")
    w.add(r)
    w.close(summary_of(r))
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    # while the tool dwells, the ticks carry the line of the (last) dwell at that point
    tr = read_trajectory(tmp_path / "b.csv")
    kind = r.toolpath.kind
    last_dwells = [i for i in range(len(kind)) if kind[i] == 3 and (i + 1 == len(kind)
                                                                    or kind[i + 1] != 3)]
    assert {int(r.toolpath.line[i]) for i in last_dwells} <= set(tr.line.tolist())


def test_abort_and_refusals_leave_no_file(tmp_path):
    r = run("p", text=programs()["pocket.ngc"])
    out = tmp_path / "t.csv"
    out.write_bytes(b"old")
    w = TrajectoryWriter(out)
    w.add(slice_result(r, 0, 3))
    w.abort()
    assert out.read_bytes() == b"old" and len(list(tmp_path.iterdir())) == 1
    bad = TrajectoryWriter(tmp_path / "t.txt")
    bad.add(r)
    done = bad.close(summary_of(r))
    assert not done.written and done.diagnostics[0].code == "IO005"
    assert not (tmp_path / "t.txt").exists()
    src = tmp_path / "in.ngc"
    src.write_text("M30\n")
    with pytest.raises(OutputRefused):
        TrajectoryWriter(src, inputs=(str(src),))
    far = run("s", text=programs()["stroke.ngc"])  # drives an actuator past its stroke
    if not np.isfinite(far.joints.rho).all():
        w = TrajectoryWriter(tmp_path / "u.csv")
        w.add(far)
        assert w.close().diagnostics[0].code == "PT005"
