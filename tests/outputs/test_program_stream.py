"""The joint-space program written chunk by chunk (JointProgramWriter, the chunk contract).

Oracle: the chunk contract itself -- any cut of a program into chunks
(``orthopost.stream.slice_result``) gives the same bytes as the one-shot writer
on the whole Result, whose content the other program tests check against
independent kinematics and rs274.  A chunked program is also read by rs274.
"""

from __future__ import annotations

import dataclasses
import itertools
import os

import numpy as np
import pytest

from orthopost.outputs.atomic import OutputRefused
from orthopost.outputs.program import JointProgramWriter, write_joint_program
from orthopost.pipeline import Options, run
from orthopost.stream import slice_result, summary_of
from tests.conftest import gen_hsm

generate = gen_hsm().generate


def _dwells_events() -> str:
    """Dwells (two in a row, one at the very end), tool changes, spindle and coolant
    words, comments and a message, rapids between cuts, arcs: every item the program
    carries sits at some segment end, so some cut falls on each."""
    out = ["G21 G90 G17 G94 G61", "(setup)", "T1 M6", "S9000 M3 M8", "G0 X0 Y0 Z10"]
    for k in range(5):
        x0 = -30 + 12 * k
        out += [f"G0 X{x0} Y-10", "G1 Z-1 F600", "G4 P0.5", f"(pass {k})"]
        if k % 2:
            out += ["G4 P0.25", "(MSG, halfway)"]
        out += [f"G1 X{x0 + 5} Y-5 F2000", f"G2 X{x0 + 5} Y5 I0 J5", f"G1 X{x0} Y10", "G0 Z10"]
        if k == 2:
            out += ["M5", "T2 M6", "S12000 M3"]
    out += ["G4 P1", "M5 M9", "M30"]
    return "\n".join(out) + "\n"


def _small_arcs() -> str:
    """Small arcs (refined on the analytic path) and a helix, cut between them."""
    out = ["G21 G90 G17 G94", "G0 X5 Y0 Z0", "G1 X6 F900"]
    for k in range(6):
        out.append(f"G3 X{6 + 0.5 * (k + 1):.3f} Y0 I0.25 J0 F{300 + 50 * k}")
    out += ["G2 X6 Y0 Z-2 I-1.5 J0 F500", "G0 Z10", "M30"]
    return "\n".join(out) + "\n"


@pytest.fixture(scope="module")
def programs(tmp_path_factory):
    d = tmp_path_factory.mktemp("progs")
    texts = {"dwells-events.ngc": _dwells_events(), "small-arcs.ngc": _small_arcs(),
             "hsm.ngc": generate(300, seed=5)}
    out = {}
    for name, text in texts.items():
        res = run(str(d / name), text=text, options=Options(max_step=0.25))
        assert np.isfinite(res.joints.rho).all()
        out[name] = res
    return out


def _chunked(path, res, bounds, **kw):
    w = JointProgramWriter(path, **kw)
    for a, b in itertools.pairwise(bounds):
        w.add(slice_result(res, a, b))
    return w.close(summary_of(res))


def _first_difference(a: bytes, b: bytes) -> str:
    x, y = a.decode().splitlines(), b.decode().splitlines()
    for i, (p, q) in enumerate(zip(x, y), 1):
        if p != q:
            return f"line {i}: {p!r} != {q!r}"
    return f"lengths {len(x)} != {len(y)} lines"


def _splits(m: int, rng) -> list[list[int]]:
    """Every single cut for short programs, else a sample of them, plus multi-cut splits."""
    singles = range(1, m) if m <= 80 else sorted(set(rng.integers(1, m, 40).tolist()))
    out = [[0, a, m] for a in singles]
    for k in (2, 5, 12):
        cuts = sorted(set(rng.integers(1, m, min(k, m - 1)).tolist()))
        out.append([0, *cuts, m])
    out.append(list(range(m + 1)))  # one segment per chunk
    return out


@pytest.mark.parametrize("name", ["dwells-events.ngc", "small-arcs.ngc", "hsm.ngc"])
def test_any_cut_gives_the_one_shot_bytes(tmp_path, programs, name):
    res = programs[name]
    m = len(res.toolpath)
    ref = write_joint_program(tmp_path / "one.ngc", res)
    assert ref.written
    want = (tmp_path / "one.ngc").read_bytes()
    rng = np.random.default_rng(7)
    splits = _splits(m, rng)
    if name == "hsm.ngc":
        splits = splits[::4] + splits[-4:]  # keep it fast: the long program gets fewer
    for bounds in splits:
        got = _chunked(tmp_path / "many.ngc", res, bounds)
        data = (tmp_path / "many.ngc").read_bytes()
        assert data == want, f"cut {bounds[:8]}: {_first_difference(want, data)}"
        assert got.written and got.n_blocks == ref.n_blocks and got.n_points == ref.n_points
        assert got.n_samples == ref.n_samples == len(res.samples)
        assert sorted(d.format() for d in got.diagnostics) == sorted(
            d.format() for d in ref.diagnostics)
        # the replay ran chunk by chunk over every block, as the one-shot's did
        assert got.replay.passed and got.replay.n_checked >= ref.replay.n_checked - 3 * len(bounds)
        assert got.max_deviation <= res.machine.post.chord_tolerance


def test_options_carry_across_chunks(tmp_path, programs):
    """N numbers, letters, offsets, preamble/postamble, comments and timed rapids."""
    res = programs["dwells-events.ngc"]
    m = res.machine
    post = dataclasses.replace(m.post, axis_letters=("A", "B", "C"), precision=5,
                               line_numbers=True, line_number_start=7, line_number_step=3,
                               preamble="G17\n(warm up)", postamble="G0 A300 B300 C300")
    joints = dataclasses.replace(m.joints, encoder_offset=(1.5, -2.25, 100.0))
    res = dataclasses.replace(res, machine=dataclasses.replace(m, post=post, joints=joints))
    mseg = len(res.toolpath)
    for kw in ({"comments": True}, {"rapids": "G1"}, {"comments": True, "rapids": "G1"}):
        write_joint_program(tmp_path / "one.ngc", res, **kw)
        want = (tmp_path / "one.ngc").read_bytes()
        assert b"N7 G21 G90 G93 G61" in want
        for bounds in ([0, 3, mseg], [0, 1, 2, 9, 17, mseg], list(range(0, mseg, 2)) + [mseg]):
            _chunked(tmp_path / "many.ngc", res, bounds, **kw)
            data = (tmp_path / "many.ngc").read_bytes()
            assert data == want, f"{kw} cut {bounds[:8]}: {_first_difference(want, data)}"


def test_header_has_the_whole_programs_figures(tmp_path, programs):
    res = programs["hsm.ngc"]
    m = len(res.toolpath)
    got = _chunked(tmp_path / "p.ngc", res, [0, m // 3, 2 * m // 3, m])
    head = (tmp_path / "p.ngc").read_text().splitlines()[:10]
    text = "\n".join(head)
    # figures of the whole program, not of the last chunk: the plan's cycle time and
    # sample count, the number of G0/G1 blocks written
    body = (tmp_path / "p.ngc").read_text().splitlines()[10:]
    n_motion = sum(1 for x in body if x.startswith(("G0 ", "G1 ")))
    assert f"{res.plan.cycle_time:.6g} s" in text
    assert f"points: {n_motion} of {len(res.samples)} samples" in text
    assert got.n_blocks == n_motion


def test_abort_and_failures_leave_no_file(tmp_path, programs):
    res = programs["small-arcs.ngc"]
    m = len(res.toolpath)
    target = tmp_path / "out.ngc"
    target.write_text("old\n")
    w = JointProgramWriter(target)
    w.add(slice_result(res, 0, m // 2))
    w.abort()
    assert target.read_text() == "old\n"
    assert sorted(os.listdir(tmp_path)) == ["out.ngc"]  # the spool is gone too
    with pytest.raises(ValueError):
        w.add(slice_result(res, m // 2, m))
    # a chunk that cannot be written (unreachable samples): nothing written, PT005
    bad_rho = res.joints.rho.copy()
    bad_rho[len(bad_rho) // 2 + 3] = np.nan
    bad = dataclasses.replace(res, joints=dataclasses.replace(res.joints, rho=bad_rho))
    w = JointProgramWriter(target)
    for a, b in ((0, m // 2), (m // 2, m)):
        w.add(slice_result(bad, a, b))
    s = w.close(summary_of(bad))
    assert not s.written and [d.code for d in s.diagnostics] == ["PT005"]
    assert target.read_text() == "old\n" and sorted(os.listdir(tmp_path)) == ["out.ngc"]
    src = tmp_path / "in.ngc"
    src.write_text("G0 X0\n")
    with pytest.raises(OutputRefused):
        JointProgramWriter(src, inputs=(str(src),))


@pytest.mark.rs274
def test_rs274_reads_a_chunked_program_and_its_replay_passes(tmp_path, programs):
    from orthopost.outputs.replay import replay

    from .test_program_rs274 import rs274_moves

    res = programs["dwells-events.ngc"]
    m = len(res.toolpath)
    s = _chunked(tmp_path / "p.ngc", res, [0, 5, 11, m])
    assert s.written
    moves = rs274_moves((tmp_path / "p.ngc").read_text())
    assert int(np.sum(moves.kind == 2)) == int(np.sum(res.toolpath.kind == 3))  # the dwells
    rep = replay(moves, res)  # rs274's reading against the whole program's path
    assert rep.passed, [d.format() for d in rep.diagnostics]
    assert rep.max_deviation <= res.machine.post.chord_tolerance
