"""A real client reads the joint-space program: LinuxCNC's rs274 (ORACLES.md §1).

rs274 interprets every emitted program without error; its STRAIGHT_FEED /
STRAIGHT_TRAVERSE endpoints equal the selected joint points; and the replay
check, fed with rs274's own reading of the program (positions, inverse-time
feeds already turned into rates, dwells), passes.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from orthopost.outputs.program import build_joint_program, select_points
from orthopost.outputs.replay import DWELL, FEED, RAPID, Moves, replay

from ..gcode.rs274 import machine_moves, run_rs274
from ._synthetic import arc, line, mixed_result, result_from_records

pytestmark = pytest.mark.rs274

TOOLS = "T1 P1 Z0 ;\nT2 P2 Z0 ;\n"


def rs274_moves(text, offsets=(0.0, 0.0, 0.0)):
    """Run rs274 and turn its trace into replay Moves (durations from its feed rates)."""
    res = run_rs274(text, tool_table=TOOLS)
    assert res.ok, (res.message, res.error_line)
    kinds, rho, dur, lines = [], [], [], []
    for mv in machine_moves(res.calls):
        end = np.array(mv.end)
        if mv.kind == "dwell":
            kinds.append(DWELL)
            dur.append(mv.seconds)
        elif mv.kind == "rapid":
            kinds.append(RAPID)
            dur.append(np.nan)
        else:
            assert mv.kind == "line", mv.kind
            kinds.append(FEED)
            dur.append(np.linalg.norm(end - np.array(mv.start)) * 60.0 / mv.feed)
        rho.append(end)
        lines.append(mv.n or 0)
    return Moves.from_lists(kinds, np.array(rho) + np.asarray(offsets), dur, lines)


@pytest.fixture(scope="module")
def mixed():
    return mixed_result()


def test_rs274_reads_the_program_and_its_endpoints_are_our_points(mixed):
    prog = build_joint_program(mixed)
    moves = rs274_moves(prog.text)
    motion = moves.rho[moves.kind != DWELL]
    assert len(motion) == len(prog.selection)
    np.testing.assert_allclose(motion, prog.selection.rho, atol=1e-4)
    # the dwell and the rapids come through as such
    assert (moves.kind == DWELL).sum() == 1
    assert moves.duration[moves.kind == DWELL][0] == pytest.approx(0.5)
    kinds = moves.kind[moves.kind != DWELL][1:]
    assert (kinds == RAPID).sum() == np.count_nonzero(
        mixed.toolpath.kind[prog.selection.segment] == 0)


def test_rs274_block_times_are_the_planned_ones(mixed):
    prog = build_joint_program(mixed)
    sel = prog.selection
    moves = rs274_moves(prog.text)
    feed = moves.kind[moves.kind != DWELL][1:] == FEED
    d = moves.duration[moves.kind != DWELL][1:][feed]
    planned = sel.duration[feed]
    # rs274 prints the rate to 4 decimals (mm/min): that bounds the comparison
    length = np.linalg.norm(np.diff(sel.rho, axis=0), axis=1)[feed]
    rate = length * 60 / planned
    np.testing.assert_allclose(d, planned, rtol=1e-6 + 6e-5 / rate.min())


def test_replay_of_rs274s_reading_passes(mixed):
    prog = build_joint_program(mixed)
    rep = replay(rs274_moves(prog.text), mixed)
    assert rep.passed, [d.format() for d in rep.diagnostics]
    assert 0.5 * 1e-3 < rep.max_deviation <= 1e-3
    # feed blocks only (G0 is the controller's): every feed segment's actuator rates are
    # d rho/du / length * feed, d rho/du by finite differences of IK along the analytic path
    from .test_program import ik
    tp, m = mixed.toolpath, mixed.machine
    expect = np.zeros(3)
    u = np.linspace(0, 1, 4001)
    for k in np.flatnonzero((tp.kind == 1) | (tp.kind == 2)):
        a, b = tp.start[k], tp.end[k]
        if tp.kind[k] == 1:
            p = a + u[:, None] * (b - a)
        else:
            c, n, sw = tp.center[k], tp.normal[k], tp.sweep[k]
            v0 = a - c
            th = u * sw
            p = (c + np.outer(np.cos(th), v0) + np.outer(np.sin(th), np.cross(n, v0))
                 + np.outer(u * ((b - a) @ n), n))
        length = np.linalg.norm(np.diff(p, axis=0), axis=1).sum()
        drho = np.diff(ik(m.machine_to_kinematic(p)), axis=0) / (u[1] * length)
        expect = np.maximum(expect, np.abs(drho).max(axis=0) * tp.feed[k] / 60.0)
    np.testing.assert_allclose(rep.velocity_utilisation, expect / m.velocity_max, rtol=0.01)
    g1 = replay(rs274_moves(build_joint_program(mixed, rapids="G1").text), mixed)
    assert g1.passed and g1.velocity_utilisation.max() > rep.velocity_utilisation.max()


def test_offsets_letters_and_line_numbers_through_rs274(mixed):
    m = mixed.machine
    off = (10.0, -5.0, 2.5)
    m2 = dataclasses.replace(
        m, joints=dataclasses.replace(m.joints, encoder_offset=off),
        post=dataclasses.replace(m.post, axis_letters=("A", "B", "C"), line_numbers=True))
    res = type(mixed)(**{**vars(mixed), "machine": m2})
    prog = build_joint_program(res, selection=select_points(mixed))
    out = run_rs274(prog.text, tool_table=TOOLS, number=False)
    assert out.ok, out.message
    feeds = [c for c in out.calls if c.name == "STRAIGHT_FEED"]
    abc = np.array([c.floats()[3:6] for c in feeds])
    assert np.allclose(np.array([c.floats()[:3] for c in feeds]), 0.0)
    kinds = mixed.toolpath.kind[prog.selection.segment]
    np.testing.assert_allclose(abc, prog.selection.rho[1:][kinds != 0] - off, atol=1e-4)
    assert all(c.n is not None for c in feeds)  # every block carries its N word


def test_small_arcs_and_short_blocks_through_rs274():
    recs = [line((0, 0, 0), (5, 0, 0), feed=900),
            arc((5, 0, 0), (4, 0, 0), (0, 0, 1), 2 * np.pi, feed=300),
            line((5, 0, 0), (5.002, 0, 0), feed=300),
            arc((5.002, 0, 0), (5.002, 0, 1.5), (0, 1, 0), -np.pi, feed=500)]
    res = result_from_records(recs)
    prog = build_joint_program(res)
    assert any(d.code == "PT001" for d in prog.diagnostics)
    rep = replay(rs274_moves(prog.text), res)
    assert rep.passed, [d.format() for d in rep.diagnostics]


def test_post_command_writes_a_program_rs274_reads(tmp_path):
    """End to end through the CLI: ``orthopost post FILE -o OUT --samples OUT.npz``."""
    import os

    from click.testing import CliRunner

    from orthopost.cli import main
    from orthopost.outputs.trajectory import read_trajectory

    src = os.path.join(os.path.dirname(__file__), "..", "..", "samples", "programs", "arcs.ngc")
    out, smp = tmp_path / "arcs-j.ngc", tmp_path / "arcs.npz"
    r = CliRunner().invoke(main, ["post", src, "-o", str(out), "--samples", str(smp)])
    assert r.exit_code == 0, r.output
    text = out.read_text()
    res = run_rs274(text, tool_table=TOOLS)
    assert res.ok, res.message
    feeds = [c for c in res.calls if c.name == "STRAIGHT_FEED"]
    assert len(feeds) == text.count("\nG1 ")
    tr = read_trajectory(smp)
    assert len(tr) > 1000 and np.allclose(np.diff(tr.t), 1e-3)
