"""`orthopost post` and the library API (orthopost.check / orthopost.post)."""

import shutil

import pytest

from click.testing import CliRunner

import orthopost
from orthopost.api import check, post
from orthopost.cli import main
from tests.conftest import SAMPLES


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def test_post_writes_program_only_when_checks_pass(tmp_path):
    out = tmp_path / "p.ngc"
    r = run("post", SAMPLES / "pocket.ngc", "-o", out, "--json", tmp_path / "p.json")
    assert r.exit_code == 0, r.output
    text = out.read_text()
    assert text.splitlines()[0].startswith("(orthopost")
    assert "G21 G90 G93 G61" in text and text.rstrip().endswith("M2")
    assert (tmp_path / "p.json").exists()

    out2 = tmp_path / "s.ngc"
    r = run("post", SAMPLES / "stroke.ngc", "-o", out2, "--json", tmp_path / "s.json")
    assert r.exit_code == 1 and not out2.exists()
    assert "not written" in r.stderr and (tmp_path / "s.json").exists()


def test_post_never_writes_over_its_input(tmp_path):
    prog = tmp_path / "p.ngc"
    shutil.copy(SAMPLES / "pocket.ngc", prog)
    before = prog.read_bytes()
    r = run("post", prog, "-o", prog)
    assert r.exit_code == 2 and "IO004" in r.stderr
    assert prog.read_bytes() == before
    assert not [p for p in tmp_path.iterdir() if p.name != "p.ngc"]  # no temporary left behind


def test_post_bad_input_writes_no_program(tmp_path):
    bad = tmp_path / "bad.ngc"
    bad.write_text("G21\nG1 X10 Y10 F1000\nG2 X20 Y10\nM2\n")  # arc with no centre or radius
    out = tmp_path / "o.ngc"
    r = run("post", bad, "-o", out, "--force")
    assert r.exit_code == 2 and not out.exists()
    assert f"{bad}:3:" in r.stderr


def test_api_check_and_post(tmp_path):
    rep = orthopost.api.check(SAMPLES / "stroke.ngc")
    assert rep.verdict == "fail" and not rep.passed
    assert [d.line for d in rep.diagnostics if d.code == "RC002"] == [7, 8]
    assert rep.cycle_time > 0 and rep.to_dict()["verdict"] == "fail"

    rep = check("inline.ngc", text="G21 G90\nG0 X10\nM2\n", max_step=0.25)
    assert rep.passed and rep.result.options.max_step == 0.25
    assert rep.file == "inline.ngc"

    bad_machine = tmp_path / "m.toml"
    bad_machine.write_text("[bars]\nsection_area = 0\n")
    rep = check(SAMPLES / "pocket.ngc", machine=bad_machine)
    assert rep.verdict == "invalid" and rep.result is None
    assert rep.diagnostics[0].key == "bars.section_area"

    out = tmp_path / "j.ngc"
    rep = post(SAMPLES / "pocket.ngc", out, report=tmp_path / "r.json")
    assert rep.passed and set(rep.written) == {str(out), str(tmp_path / "r.json")}
    rep = post(SAMPLES / "stroke.ngc", tmp_path / "k.ngc", force=True)
    assert rep.verdict == "fail" and str(tmp_path / "k.ngc") in rep.written


@pytest.mark.parametrize("text", ["", "(only a comment)\n", "G21 G90\nM2\n", "G4 P1\nM2\n"])
def test_programs_without_motion_post_every_output(tmp_path, text):
    from mcap.reader import make_reader

    prog = tmp_path / "p.ngc"
    prog.write_text(text)
    out = {k: tmp_path / f"o.{k}" for k in ("ngc", "mcap", "json", "npz")}
    r = run("post", prog, "-o", out["ngc"], "--trace", out["mcap"], "--json", out["json"],
            "--samples", out["npz"])
    assert r.exit_code == 0, r.output
    lines = [ln for ln in out["ngc"].read_text().splitlines() if not ln.startswith("(")]
    assert lines[0] == "G21 G90 G93 G61" and lines[-1] == "M2"
    assert ("G4 P1" in lines) == ("G4" in text)
    with open(out["mcap"], "rb") as f:
        assert make_reader(f, validate_crcs=True).get_summary() is not None


def test_spindle_words_are_carried_over_once(tmp_path):
    prog = tmp_path / "sp.ngc"
    prog.write_text("G21\nS1000 M3\nG0 X1\nS2000\nM8\nM5 M9\nM2\n")
    out = tmp_path / "sp.j.ngc"
    assert run("post", prog, "-o", out).exit_code == 0
    body = [ln for ln in out.read_text().splitlines() if not ln.startswith("(")]
    words = " ".join(body).split()
    assert words.count("S1000") == 1 and words.count("M3") == 1 and words.count("S2000") == 1
    assert body.index("M3 S1000") < body.index("S2000")
    assert "M8" in words and "M5" in words and "M9" in words and body[-1] == "M2"


@pytest.mark.parametrize("stream", ["--stream", "--no-stream"])
def test_post_transform_rate_reaches_the_trace(tmp_path, stream):
    from mcap.reader import make_reader

    def tf_count(*extra):
        path = tmp_path / f"t{len(extra)}.mcap"
        r = run("post", SAMPLES / "pocket.ngc", "-o", tmp_path / "p.ngc", "--trace", path,
                "--force", stream, *extra)
        assert r.exit_code in (0, 1), r.output
        with open(path, "rb") as f:
            reader = make_reader(f)
            meta = {m.name: m.metadata for m in reader.iter_metadata()}["orthopost"]
            n = sum(1 for _ in reader.iter_messages(topics=["/tf"]))
        return float(meta["transform_rate_hz"]), n

    default_rate, n_default = tf_count()
    slow_rate, n_slow = tf_count("--transform-rate", "2")
    assert (default_rate, slow_rate) == (25.0, 2.0)
    assert 1 < n_slow < n_default
