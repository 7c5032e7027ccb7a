"""Resource limits: huge lines and files, NUL bytes, invalid UTF-8, endless loops, runaway
recursion, absurd coordinates, pipes, empty and comment-only files.

Each case runs the CLI in a subprocess (exit code, diagnostic, peak RSS from wait4) or the
library; a subprocess timeout is the hang guard (no timed assertions).  Where LinuxCNC's
rs274 applies (ORACLES.md §1) its verdict (accept / reject, and the rejected line) is compared.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

import orthopost
from orthopost._runs import MAX_RUNS
from orthopost.gcode import GcodeOptions
from orthopost.pipeline import Options
from tests.conftest import SAMPLES
from tests.reliability._util import ORTHOPOST, run_orthopost

#: peak RSS of `orthopost check` on a small program is ~40-110 MB (numpy, the pipeline);
#: a case that stays under this bound did not grow with its input
SMALL_RSS_MB = 250


def diag_lines(stderr: str, code: str) -> list[tuple[str, int | None]]:
    """(file, line) of every ``code`` diagnostic in the CLI's stderr."""
    out = []
    for m in re.finditer(rf"^(?P<file>[^:\n]+)(?::(?P<line>\d+))?(?::\d+)?: \w+ {code}:", stderr, re.M):
        out.append((m["file"], int(m["line"]) if m["line"] else None))
    return out


# -- rs274, the reference verdict ------------------------------------------------------------

def rs274_verdict(program: Path) -> tuple[bool, str | None]:
    """(accepted, text of the rejected line) from LinuxCNC's rs274 on a copy of ``program``."""
    work = program.parent / "rs274"
    work.mkdir(exist_ok=True)
    (work / "tool.tbl").write_text("")
    (work / "p.var").write_text("")
    shutil.copy(program, work / "p.ngc")
    r = subprocess.run(["rs274", "-g", "-t", "tool.tbl", "-v", "p.var", "p.ngc", "trace.txt"],
                       cwd=work, stdin=subprocess.DEVNULL, capture_output=True, timeout=60)
    if r.returncode == 0:
        return True, None
    # on an error rs274 prints the message, then the offending block's text
    err = r.stderr.decode("latin-1").strip().splitlines()
    return False, err[-1] if len(err) >= 2 else ""


def assert_same_line(program: Path, line: int, rs274_text: str) -> None:
    """rs274's rejected block text is the text of our line ``line`` (blanks and case aside)."""
    ours = program.read_bytes().split(b"\n")[line - 1].decode("latin-1")
    norm = lambda s: re.sub(r"\s+", "", s).lower()  # noqa: E731
    assert norm(rs274_text)[:200] == norm(ours)[:200], (rs274_text[:80], ours[:80])


# -- huge input --------------------------------------------------------------------------------

@pytest.mark.rs274
def test_a_one_megabyte_line_is_gc010_at_its_line_like_rs274(tmp_path):
    p = tmp_path / "long.ngc"
    p.write_text("G21 G90\nG1 X1 F100\nG1 X2 (" + "x" * 1_000_000 + ")\nM2\n")
    r = run_orthopost("check", p, timeout=120)
    assert r.returncode == 2, r.stderr
    assert diag_lines(r.stderr, "GC010") == [(str(p), 3)]
    assert "Traceback" not in r.stderr
    assert r.max_rss_mb < SMALL_RSS_MB, r.max_rss_mb
    accepted, text = rs274_verdict(p)
    assert not accepted
    assert text.startswith("G1 X2 (xxx")


def test_a_10_megabyte_comment_is_one_diagnostic_in_linear_memory(tmp_path):
    """One comment line of 10 MB: GC010 once, memory linear in the file.

    The bound is loose on purpose: today the fast path's tokenizer builds arrays of ~24 bytes
    per character before it notices the long line (a 100 MB line peaks at 2.4 GB RSS; reported
    to the interpreter's owner, docs/reliability.md).  Tighten it when that is fixed.
    """
    p = tmp_path / "huge.ngc"
    mb = 10
    with open(p, "wb") as f:
        f.write(b"(")
        for _ in range(mb):
            f.write(b"c" * 2**20)
        f.write(b")\nM2\n")
    r = run_orthopost("check", p, timeout=300)
    assert r.returncode == 2, r.stderr[:2000]
    assert diag_lines(r.stderr, "GC010") == [(str(p), 1)]
    assert len(r.stderr) < 5000  # one diagnostic, not an echo of the line
    assert r.max_rss_mb < SMALL_RSS_MB + 30 * mb, r.max_rss_mb


# -- bytes that are not text ---------------------------------------------------------------------

def test_nul_bytes_are_io003_at_their_line_and_column(tmp_path):
    p = tmp_path / "nul.ngc"
    p.write_bytes(b"G21\nG1 X1 F100\nG1 X2\x00 F100\nM2\n")
    r = run_orthopost("check", p)
    assert r.returncode == 2
    assert re.search(rf"^{re.escape(str(p))}:3:6: error IO003:", r.stderr, re.M), r.stderr
    # rs274 reads a NUL as the end of its C string and accepts the file: we refuse binary data


def test_a_binary_file_is_one_io003(tmp_path):
    p = tmp_path / "bin.ngc"
    p.write_bytes(bytes(range(256)) * 64)
    r = run_orthopost("check", p)
    assert r.returncode == 2 and len(diag_lines(r.stderr, "IO003")) == 1, r.stderr


@pytest.mark.rs274
def test_invalid_utf8_is_io002_at_the_bad_byte_like_rs274(tmp_path):
    p = tmp_path / "bad.ngc"
    p.write_bytes(b"G21\nG1 X1 F100\nG1 X2 \xff F100\nM2\n")
    r = run_orthopost("check", p)
    assert r.returncode == 2
    assert re.search(rf"^{re.escape(str(p))}:3:7: error IO002:.*0xff", r.stderr, re.M), r.stderr
    accepted, text = rs274_verdict(p)
    assert not accepted
    assert_same_line(p, 3, text)


def test_invalid_utf8_inside_a_comment_is_refused_too(tmp_path):
    """rs274 accepts any byte in a comment; we refuse a file that is not UTF-8 anywhere
    (docs/reliability.md): the comment would be garbled in every output that carries it."""
    p = tmp_path / "latin1.ngc"
    p.write_bytes("G21\nG1 X1 F100 (café)\nM2\n".encode("latin-1"))
    r = run_orthopost("check", p)
    assert r.returncode == 2 and diag_lines(r.stderr, "IO002") == [(str(p), 2)]


# -- control flow ----------------------------------------------------------------------------

@pytest.mark.slow
def test_an_endless_loop_stops_at_the_default_limit_with_gc016(tmp_path):
    p = tmp_path / "loop.ngc"
    p.write_text("G21\n#1=0\no100 while [1]\n#1=[#1+1]\no100 endwhile\nM2\n")
    r = run_orthopost("check", p, timeout=600)
    assert r.returncode == 2, r.stderr
    assert diag_lines(r.stderr, "GC016") == [(str(p), 3)]
    assert str(GcodeOptions().max_loop_iterations) in r.stderr
    assert r.max_rss_mb < SMALL_RSS_MB, r.max_rss_mb


def test_an_endless_loop_that_moves_stops_at_a_lowered_limit():
    text = "G21 F1000\n#1=0\no100 while [1]\nG1 X[#1 MOD 50]\n#1=[#1+1]\no100 endwhile\nM2\n"
    opts = Options(gcode=GcodeOptions(max_loop_iterations=3000))
    rep = orthopost.check("moving-loop.ngc", text=text, options=opts)
    assert rep.verdict == "invalid"
    gc016 = [d for d in rep.diagnostics if d.code == "GC016"]
    assert [d.line for d in gc016] == [3] and "3000" in gc016[0].message
    # the moves made before the stop are still checked: one per iteration, after the first
    assert len(rep.result.toolpath) == pytest.approx(3000, abs=2)


def test_the_block_budget_stops_runaway_control_flow():
    text = ("G21 F1000\n#1=0\no100 while [#1 LT 100]\n#2=0\no101 while [1]\n#2=[#2+1]\n"
            "o101 endwhile\n#1=[#1+1]\no100 endwhile\nM2\n")
    opts = Options(gcode=GcodeOptions(max_loop_iterations=10**9, max_blocks=20_000))
    rep = orthopost.check("budget.ngc", text=text, options=opts)
    hit = [d for d in rep.diagnostics if d.code == "GC016"]
    assert hit and rep.verdict == "invalid" and all(d.line >= 1 for d in hit)


@pytest.mark.rs274
@pytest.mark.parametrize("call", ["o100", "o<self>"])
def test_runaway_recursion_is_gc016_at_the_call_like_rs274(tmp_path, call):
    name = call[2:-1] if call.startswith("o<") else None
    p = tmp_path / ((name or "rec") + ".ngc")
    p.write_text(f"G21\n{call} sub\nG1 X1 F100\n{call} call\n{call} endsub\n{call} call\nM2\n")
    r = run_orthopost("check", p)
    assert r.returncode == 2, r.stderr
    hits = diag_lines(r.stderr, "GC016")
    assert hits and {line for _, line in hits} <= {4, 6}
    assert str(GcodeOptions().max_call_depth) in r.stderr
    accepted, text = rs274_verdict(p)
    assert not accepted and text.strip().lower() == f"{call} call"


def test_a_subroutine_file_outside_the_search_path_is_refused(tmp_path):
    (tmp_path / "lib").mkdir()
    (tmp_path / "secret.ngc").write_text("o<secret> sub\nG1 X1 F100\no<secret> endsub\n")
    text = "G21\no<../secret> call\no<secret> call\nM2\n"
    opts = Options(gcode=GcodeOptions(search_path=(str(tmp_path / "lib"),)))
    rep = orthopost.check("main.ngc", text=text, options=opts)
    assert rep.verdict == "invalid"
    by_line = {d.line: d.code for d in rep.diagnostics if d.severity >= 2}
    assert by_line.get(2) == "GC017"  # a path in the name: refused outright
    assert by_line.get(3) == "GC015"  # a plain name not in the search path: not found
    # and /etc/passwd is never opened as a program
    rep = orthopost.check("main.ngc", text="o<../../../../etc/passwd> call\nM2\n", options=opts)
    assert [d.code for d in rep.diagnostics if d.severity >= 2] == ["GC017"]


# -- absurd sizes of path -------------------------------------------------------------------------

@pytest.mark.parametrize("text, worst_line", [
    ("G21 F1000\nG1 X10\nG1 X99999999\nM2\n", 3),
    ("G21 F1000\nG2 X0 Y0 I100000 J0 P1000000\nM2\n", 2),
])
def test_a_path_needing_too_many_samples_is_gc023_in_bounded_memory(tmp_path, text, worst_line):
    p = tmp_path / "far.ngc"
    p.write_text(text)
    r = run_orthopost("check", p, timeout=120)
    assert r.returncode == 2, r.stderr
    assert diag_lines(r.stderr, "GC023") == [(str(p), worst_line)]
    assert r.max_rss_mb < SMALL_RSS_MB, r.max_rss_mb


def test_the_sample_limit_counts_as_densify_does():
    # a 100 mm line at the 0.5 mm step is 200 samples (+1 start): at the limit it runs
    text = "G21 F1000\nG1 X-50\nG1 X50\nM2\n"
    n = len(orthopost.check("x.ngc", text=text).result.samples)
    ok = orthopost.check("x.ngc", text=text, max_samples=n)
    assert not any(d.code == "GC023" for d in ok.diagnostics)
    over = orthopost.check("x.ngc", text=text, max_samples=n // 2)
    assert [d.code for d in over.diagnostics if d.severity >= 2] == ["GC023"]
    assert over.verdict == "invalid" and len(over.result.samples) <= 1


# -- pipes, empty files, comments only -----------------------------------------------------------

@pytest.mark.parametrize("program", ["pocket.ngc", "stroke.ngc"])
def test_a_program_read_from_a_pipe_gives_the_files_verdict(tmp_path, program):
    src = SAMPLES / program
    direct = run_orthopost("check", src, "-q")
    piped = subprocess.run(f"cat '{src}' | {' '.join(ORTHOPOST)} check - -q", shell=True,
                           capture_output=True, text=True, timeout=120)
    assert piped.returncode == direct.returncode
    assert piped.stderr.replace("<stdin>", str(src)) == direct.stderr


def test_a_large_program_through_a_pipe(tmp_path):
    from tests.reliability._util import hsm_program

    data = hsm_program(3000, seed=5).encode()
    r = run_orthopost("check", "-", "-q", stdin=data, timeout=300)
    f = tmp_path / "p.ngc"
    f.write_bytes(data)
    r2 = run_orthopost("check", f, "-q", timeout=300)
    assert r.returncode == r2.returncode
    assert r.stderr.replace("<stdin>", str(f)) == r2.stderr


@pytest.mark.rs274
@pytest.mark.parametrize("content", [b"", b"\n\n", b"(a comment)\n; another\n(and one more)\n"])
def test_empty_and_comment_only_files_pass_with_warnings(tmp_path, content):
    p = tmp_path / "nothing.ngc"
    p.write_bytes(content)
    r = run_orthopost("check", p)
    assert r.returncode == 0, r.stderr
    assert re.search(r"warning GC011: program has no motion", r.stderr)
    assert not re.search(r": error [A-Z]{2}\d{3}:", r.stderr), r.stderr
    # rs274 rejects these ("File ended with no percent sign"): we warn instead (GC022), since
    # a file with no motion cannot hurt the machine (docs/reliability.md)
    accepted, _ = rs274_verdict(p)
    assert not accepted


def test_an_empty_program_still_writes_its_reports(tmp_path):
    p = tmp_path / "empty.ngc"
    p.write_bytes(b"")
    r = run_orthopost("post", p, "-o", tmp_path / "j.ngc", "--json", tmp_path / "r.json",
                      "--trace", tmp_path / "t.mcap")
    assert r.returncode == 0, r.stderr
    import json

    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["files"][0]["verdict"] == "pass" and rep["files"][0]["samples"] <= 1
    assert (tmp_path / "t.mcap").stat().st_size > 0


# -- diagnostics per check are capped ---------------------------------------------------------

def test_one_check_reports_at_most_max_runs_places():
    trips = MAX_RUNS + 50
    text = "G21 G90 F2000\nG0 X0 Y0 Z0\n" + "G1 X110\nG1 X60\n" * trips + "M2\n"
    rep = orthopost.check("trips.ngc", text=text)
    rc = [d for d in rep.diagnostics if d.code == "RC002"]
    # every trip leaves the stroke twice (out and back: two segments): 2 * trips runs
    assert len(rc) == MAX_RUNS
    assert f"({2 * trips - MAX_RUNS} more such places not listed)" in rc[-1].message
    assert sorted({d.line for d in rc}) == list(range(3, 3 + MAX_RUNS))
