"""Golden bad-input files: each states its expected code and line in its first comment.

Where rs274 is installed, each file must also be rejected by rs274 at the same
line (rs274 has no codes; its line is enough), except the ones that only
orthopost refuses (unsupported by orthopost, supported by LinuxCNC).
"""

import re
from pathlib import Path

import pytest

from orthopost.gcode import GcodeOptions, read_program

BAD = sorted((Path(__file__).parent / "bad").glob("*.ngc"))
_EXPECT = re.compile(r"\(expect (GC\d{3}) line (\d+)\)")
#: LinuxCNC accepts these (orthopost does not support them; endless_loop just runs on).
RS274_ACCEPTS = {"cutter_comp.ngc", "spline.ngc", "probe.ngc", "feed_per_rev.ngc",
                 "endless_loop.ngc"}
#: files whose error is in the N word itself: the N<line> numbering of the differential
#: harness would replace it, so rs274 reads them as they are (see test below)
N_WORD_ERRORS = {"bad_line_number.ngc", "unicode_digit_line_number.ngc",
                 "line_number_without_digits.ngc"}
#: refused by rs274 with no block to point at (it reaches the end of the file looking for
#: the subroutine, whose path it strips to a bare name): only the refusal is compared
RS274_NO_LINE = {"call_outside_search_path.ngc"}


def expected(path):
    m = _EXPECT.match(path.read_text())
    assert m, f"{path.name}: first comment must be '(expect GCnnn line N)'"
    return m.group(1), int(m.group(2))


@pytest.mark.parametrize("path", BAD, ids=[p.name for p in BAD])
def test_bad_file(path):
    code, line = expected(path)
    tp = read_program(str(path), GcodeOptions(max_loop_iterations=1000))
    got = [(d.code, d.line) for d in tp.diagnostics if d.severity >= 2]
    assert got and got[0] == (code, line), got
    assert all(d.column is not None for d in tp.diagnostics if d.severity >= 2)


@pytest.mark.rs274
@pytest.mark.parametrize("path", [p for p in BAD if p.name not in RS274_ACCEPTS | N_WORD_ERRORS | RS274_NO_LINE],
                         ids=[p.name for p in BAD if p.name not in RS274_ACCEPTS | N_WORD_ERRORS | RS274_NO_LINE])
def test_rs274_rejects_at_the_same_line(path):
    from .rs274 import run_rs274
    _, line = expected(path)
    res = run_rs274(path.read_text())
    assert not res.ok and res.error_line == line, (res.error_line, res.message)


@pytest.mark.rs274
@pytest.mark.parametrize("path", [p for p in BAD if p.name in N_WORD_ERRORS],
                         ids=[p.name for p in BAD if p.name in N_WORD_ERRORS])
def test_rs274_rejects_bad_line_numbers_on_the_same_line(path):
    from .rs274 import run_rs274
    _, line = expected(path)
    res = run_rs274(path.read_text(encoding="utf-8"), number=False)
    assert not res.ok
    # unnumbered, rs274 names the line by its text: the last line it prints on stderr
    printed = [ln for ln in res.stderr.splitlines() if ln.strip()][-1].strip()
    assert printed == path.read_text(encoding="utf-8").split("\n")[line - 1].strip()


@pytest.mark.rs274
@pytest.mark.parametrize("path", [p for p in BAD if p.name in RS274_NO_LINE],
                         ids=[p.name for p in BAD if p.name in RS274_NO_LINE])
def test_rs274_refuses_too(path):
    from .rs274 import run_rs274
    res = run_rs274(path.read_text(encoding="utf-8"))
    assert not res.ok
