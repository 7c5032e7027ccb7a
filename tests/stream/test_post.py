"""Streamed post (api.post(stream=True), the CLI's post): the same files as the
whole-file post, for a one-chunk program byte for byte, and when cut into many chunks."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import orthopost
from orthopost.outputs.trajectory import read_trajectory

from ._programs import programs


def approx_tree(x):
    """``x`` with every float replaced by pytest.approx (1e-9 relative; 1e-9 absolute for
    the rounding residues of quantities that should be 0, in mm, s, mm/s, mm/s²)."""
    if isinstance(x, dict):
        return {k: approx_tree(v) for k, v in x.items()}
    if isinstance(x, list):
        return [approx_tree(v) for v in x]
    if isinstance(x, (float, int)) and not isinstance(x, bool):
        # an int too: the trace writes an exact 0 as "0", where a cut elsewhere leaves a
        # 1e-12 residue written as a float
        return pytest.approx(x, rel=1e-9, abs=1e-9)
    return x


def _post(tmp: Path, tag: str, name: str, stream: bool, **kw):
    out = tmp / tag
    out.mkdir()
    files = {"program": out / "j.ngc", "trace": out / "t.mcap", "report": out / "r.json",
             "samples": out / "s.csv"}
    rep = orthopost.post(name, files["program"], text=programs()[name], trace=files["trace"],
                         report=files["report"], samples=files["samples"], stream=stream, **kw)
    return rep, files


@pytest.mark.parametrize("name,chunk,force", [("pocket.ngc", None, False),
                                              ("dwells-tools.ngc", 300, False),
                                              ("hsm-g64.ngc", 200, False),
                                              ("stroke.ngc", 150, True)])
def test_streamed_post_writes_the_whole_file_outputs(tmp_path, name, chunk, force):
    kw = {"force": force} if chunk is None else {"force": force, "chunk_samples": chunk}
    rep_w, whole = _post(tmp_path, "whole", name, False, force=force)
    rep_s, streamed = _post(tmp_path, "streamed", name, True, **kw)
    assert rep_s.result is None and rep_s.summary.n_samples == rep_w.summary.n_samples
    assert rep_s.verdict == rep_w.verdict
    assert [Path(p).name for p in rep_s.written] == [Path(p).name for p in rep_w.written]
    assert [d.code for d in rep_s.diagnostics] == [d.code for d in rep_w.diagnostics]
    # the program prints fixed decimals: the same text; the JSON report (shortest repr) and
    # the trajectory (%.9g, e.g. a 1e-12 residue where an axis stands still) show the
    # rounding of a cut, so many chunks are compared by value
    for key in ("program", "samples", "report") if chunk is None else ("program",):
        if whole[key].exists():
            assert streamed[key].read_bytes() == whole[key].read_bytes(), key
        else:
            assert not streamed[key].exists(), key
    assert json.loads(streamed["report"].read_text()) == approx_tree(
        json.loads(whole["report"].read_text()))
    x, y = read_trajectory(streamed["samples"]), read_trajectory(whole["samples"])
    np.testing.assert_array_equal(x.t, y.t)
    np.testing.assert_array_equal(x.line, y.line)
    for f in ("rho", "rho_dot", "rho_ddot"):
        a, b = getattr(x, f), getattr(y, f)
        # printed with 9 significant digits: a unit of the last digit of the largest value
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-8 * np.abs(b).max(), err_msg=f)
    from mcap.reader import make_reader

    from orthopost.outputs._trace_read import decode_message  # JSON or protobuf (the default)

    def messages(path):
        with open(path, "rb") as f:
            return [(c.topic, m.log_time, m.data, s, c) for s, c, m in make_reader(f).iter_messages()]
    if chunk is None:  # one chunk: the very same bytes as before streaming
        assert streamed["trace"].read_bytes() == whole["trace"].read_bytes()
    else:  # many: the same messages at the same times, numbers within 1e-9
        got, want = messages(streamed["trace"]), messages(whole["trace"])
        assert [(t, ns) for t, ns, *_ in got] == [(t, ns) for t, ns, *_ in want]
        for (topic, ns, a, s, c), (_, _, b, _, _) in zip(got, want):
            if a != b:
                assert decode_message(s, c, a) == approx_tree(decode_message(s, c, b)), (topic, ns)


def test_streamed_post_keeps_the_program_back_when_a_check_fails(tmp_path):
    rep, files = _post(tmp_path, "s", "stroke.ngc", True, chunk_samples=100)
    assert rep.verdict == "fail" and not files["program"].exists()
    assert files["report"].exists() and files["trace"].exists()
    assert str(files["program"]) not in rep.written
    assert not [p for p in (tmp_path / "s").iterdir() if p.name.startswith(".")]  # no temporaries


def test_streamed_post_refuses_to_write_over_its_input(tmp_path):
    src = tmp_path / "in.ngc"
    src.write_text(programs()["pocket.ngc"])
    rep = orthopost.post(src, src, samples=tmp_path / "s.csv", stream=True, chunk_samples=200)
    assert "IO004" in {d.code for d in rep.diagnostics}
    assert src.read_text() == programs()["pocket.ngc"] and (tmp_path / "s.csv").exists()


def test_cli_post_stream_writes_the_same_program(tmp_path):
    from click.testing import CliRunner

    from orthopost.cli import main

    src = tmp_path / "p.ngc"
    src.write_text(programs()["hsm-g64.ngc"])
    outs = []
    for flag in ("--no-stream", "--stream"):
        out = tmp_path / f"j{flag}.ngc"
        res = CliRunner().invoke(main, ["post", str(src), "-o", str(out), flag, "-q"])
        assert res.exit_code == 0, res.output
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]
